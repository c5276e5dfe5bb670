"""The ros2 launch files are generated from the launcher's description (archimede_bringup.stack)
and say the same: regenerated they equal the committed files, and executed (against recording
stand-ins: launch / launch_ros are not installable here) they start the same command lines as
`archimede up`, in the same order, the bus first and the rest once it says its link is ready.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

from archimede_bringup.launch_files import LAUNCH_DIR, launch_file
from archimede_bringup.launcher import command_line, resolve_link
from archimede_bringup.stack import BUS_READY, PROFILES


class _Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _stub_modules() -> dict[str, types.ModuleType]:
    mods = {name: types.ModuleType(name) for name in (
        "launch", "launch.actions", "launch.event_handlers", "launch.substitutions", "launch_ros",
        "launch_ros.actions", "launch_ros.substitutions")}
    for mod, names in (("launch", ["LaunchDescription"]),
                       ("launch.actions", ["ExecuteProcess", "RegisterEventHandler"]),
                       ("launch.event_handlers", ["OnProcessIO"]),
                       ("launch.substitutions", ["PathJoinSubstitution"]),
                       ("launch_ros.actions", ["Node"]),
                       ("launch_ros.substitutions", ["FindPackagePrefix"])):
        for n in names:
            setattr(mods[mod], n, type(n, (_Recorded,), {}))
    return mods


class _Event:
    def __init__(self, text: str):
        self.text = text.encode()


def _command(action) -> list[str]:
    """The command line a recorded Node or ExecuteProcess would run (executables by package path)."""
    kind = type(action).__name__
    kw = action.kwargs
    if kind == "Node":
        cmd = [f"{kw['package']}/{kw['executable']}", "--ros-args", "-r", f"__node:={kw['name']}"]
        for params in kw.get("parameters", []):
            for key, value in params.items():
                cmd += ["-p", f"{key}:={_ros(value)}"]
        return cmd
    assert kind == "ExecuteProcess", kind
    join = kw["cmd"][0].args[0]
    package = join[0].args[0]
    assert join[1:3] == ["lib", package]
    return [f"{package}/{join[3]}", *kw["cmd"][1:]]


def _ros(value) -> str:
    from archimede_bringup.launcher import ros_value

    return ros_value(value)


def _started(path: Path, monkeypatch) -> tuple[list[list[str]], str]:
    """Command lines in start order (gates opened by their ready line), and the file's LINK."""
    for name, mod in _stub_modules().items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location(f"launchfile_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    started: list[list[str]] = []

    def visit(action) -> None:
        kind = type(action).__name__
        if kind == "RegisterEventHandler":
            handler = action.args[0].kwargs
            assert handler["on_stdout"](_Event("still settling")) is None
            for a in handler["on_stdout"](_Event(f"bus: 8 motors on x{BUS_READY}pts/3")):
                visit(a)
        else:
            started.append(_command(action))

    for action in module.generate_launch_description().args[0]:
        visit(action)
    return started, getattr(module, "LINK", "")


@pytest.mark.parametrize("profile", sorted(PROFILES))
def test_launch_file_is_generated_from_the_profile(profile):
    path = LAUNCH_DIR / f"{profile}.launch.py"
    assert path.is_file(), f"{profile!r} has no launch file (python -m archimede_bringup.launch_files)"
    assert path.read_text() == launch_file(profile), f"{path.name} is stale: regenerate it"


@pytest.mark.parametrize("profile", sorted(PROFILES))
def test_launch_file_starts_what_archimede_up_starts(profile, monkeypatch):
    started, link = _started(LAUNCH_DIR / f"{profile}.launch.py", monkeypatch)
    specs = resolve_link(PROFILES[profile], link)
    expected = [command_line(s, Path(f"{s.package}/{s.executable}")) for s in specs]
    assert started == expected


def test_every_launch_file_is_a_profile():
    names = {p.name.removesuffix(".launch.py") for p in LAUNCH_DIR.glob("*.launch.py")}
    assert names == set(PROFILES)
