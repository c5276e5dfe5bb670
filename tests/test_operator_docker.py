"""The Docker images and compose file start the same nodes as the launcher's host profiles.

There is no Docker engine here, so this reads the files: each compose service builds a target of
docker/Dockerfile.ros on the official ros:jazzy image, that target launches its profile's launch
file, and that launch file declares exactly the launcher's profile; the rover gets the serial
device its driver opens; discovery is scoped as the launcher scopes it; pins match the lock.
"""

from __future__ import annotations

import importlib.util
import re

import pytest
import yaml

from archimede_bringup.discovery import DEFAULT_DOMAIN, DEFAULT_RANGE
from archimede_bringup.stack import PROFILES


@pytest.fixture(scope="module")
def files(repo_root):
    docker = repo_root / "docker"
    return (yaml.safe_load((docker / "compose.yaml").read_text()), (docker / "Dockerfile.ros").read_text(),
            repo_root)


def _targets(dockerfile: str) -> dict[str, str]:
    """target -> its CMD line."""
    out, current = {}, None
    for line in dockerfile.splitlines():
        found = re.match(r"FROM\s+(\S+)(?:\s+AS\s+(\S+))?", line)
        if found:
            current = found.group(2)
            out[current] = ""
        elif line.startswith("CMD") and current:
            out[current] = line
    return out


def _launch_file_commands(repo_root, profile, monkeypatch):
    """What the profile's launch file starts, and what `archimede up` would start with its link."""
    from pathlib import Path

    from archimede_bringup.launcher import command_line, resolve_link

    path = repo_root / "tests" / "test_bringup_launch_files.py"
    spec = importlib.util.spec_from_file_location("launch_file_reader", path)
    reader = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(reader)
    started, link = reader._started(reader.LAUNCH_DIR / f"{profile}.launch.py", monkeypatch)
    expected = [command_line(s, Path(f"{s.package}/{s.executable}"))
                for s in resolve_link(PROFILES[profile], link)]
    return started, expected


def test_images_are_on_the_official_ros_jazzy_base(files):
    _, dockerfile, _ = files
    bases = re.findall(r"^FROM\s+(\S+)", dockerfile, re.M)
    assert bases[0].startswith("ros:jazzy")
    assert all(b == "base" for b in bases[1:])


@pytest.mark.parametrize("service", ["rover", "operator"])
def test_each_service_starts_its_profiles_nodes(files, service, monkeypatch):
    compose, dockerfile, repo_root = files
    svc = compose["services"][service]
    target = svc["build"]["target"]
    cmd = _targets(dockerfile)[target]
    launched = re.search(r'"archimede_bringup",\s*"(\w+)\.launch\.py"', cmd)
    assert launched, f"target {target} launches no profile: {cmd!r}"
    assert launched.group(1) == service
    started, expected = _launch_file_commands(repo_root, service, monkeypatch)
    assert started == expected


def test_the_rover_gets_the_serial_device_its_driver_opens(files):
    compose, _, _ = files
    driver = next(s for s in PROFILES["rover"] if s.name == "driver")
    devices = [d.split(":")[1] for d in compose["services"]["rover"]["devices"]]
    assert driver.parameters["port"] in devices


@pytest.mark.parametrize("service, peer", [("rover", "OPERATOR_IP"), ("operator", "ROVER_IP")])
def test_discovery_is_scoped_as_the_launcher_scopes_it(files, service, peer):
    compose, _, _ = files
    env = compose["services"][service]["environment"]
    assert env["ROS_DOMAIN_ID"] == str(DEFAULT_DOMAIN)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == DEFAULT_RANGE
    assert peer in env["ROS_STATIC_PEERS"]
    assert compose["services"][service]["network_mode"] == "host"


def test_pip_pins_in_the_image_are_the_locks(files):
    _, dockerfile, repo_root = files
    lock = dict(line.split("==", 1) for line in (repo_root / "requirements.lock").read_text().splitlines()
                if "==" in line and not line.startswith("#"))
    pins = re.findall(r"([A-Za-z0-9_.-]+)==([0-9][^\s]*)", dockerfile)
    assert pins
    for name, version in pins:
        assert lock.get(name) == version, name
