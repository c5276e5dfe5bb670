"""Scoped discovery and DDS-Security: the settings resolved, bad values named, security honest."""

from __future__ import annotations

from pathlib import Path

import pytest

from archimede_bringup import discovery, security
from archimede_bringup.stack import PROFILES


def test_defaults_scope_the_stack_to_this_host_on_its_own_domain():
    s = discovery.resolve({})
    assert (s.domain, s.range, s.peers) == (discovery.DEFAULT_DOMAIN, "LOCALHOST", ())
    assert "ROS_STATIC_PEERS" not in s.environment()


def test_the_users_environment_and_options_win():
    env = {"ROS_DOMAIN_ID": "7", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
           "ROS_STATIC_PEERS": "10.0.0.2;rover"}
    s = discovery.resolve(env)
    assert (s.domain, s.range, s.peers) == (7, "SUBNET", ("10.0.0.2", "rover"))
    s = discovery.resolve(env, domain="9", peers=["fe80::1"])
    assert s.domain == 9 and s.peers == ("fe80::1",)
    assert s.environment()["ROS_STATIC_PEERS"] == "fe80::1"


@pytest.mark.parametrize("env, kw, named", [
    ({"ROS_DOMAIN_ID": "x"}, {}, "ROS_DOMAIN_ID"),
    ({"ROS_DOMAIN_ID": "9" * 400}, {}, "ROS_DOMAIN_ID"),
    ({}, {"domain": "233"}, "--domain"),
    ({}, {"domain": "-1"}, "--domain"),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "EVERYWHERE"}, {}, "ROS_AUTOMATIC_DISCOVERY_RANGE"),
    ({"ROS_STATIC_PEERS": "10.0.0.1;bad host"}, {}, "ROS_STATIC_PEERS"),
    ({}, {"peers": ["1.2.3.999"]}, "--peer"),
    ({}, {"peers": ["\udcff\udcfe"]}, "--peer"),
])
def test_bad_settings_are_named(env, kw, named):
    with pytest.raises(discovery.DiscoveryError, match=named):
        discovery.resolve(env, **kw)


def test_this_fast_dds_is_seen_to_lack_security(tmp_path):
    support = security.detect()
    assert not support.available and "without the DDS security libraries" in support.reason
    with pytest.raises(security.SecurityError, match="nothing started"):
        security.secure(PROFILES["rover"], tmp_path, support)
    with pytest.raises(security.SecurityError, match="ROS_SECURITY_ENABLE=true"):
        security.refuse_insecure_request({"ROS_SECURITY_ENABLE": "true"}, support)
    security.refuse_insecure_request({}, support)  # not asked for: nothing to say


def test_a_library_with_the_plugins_is_seen_to_have_them(tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "libfastrtps.so").write_bytes(b"\x7fELF..." + security.SECURITY_MARKER + b"...")
    support = security.detect({"AMENT_PREFIX_PATH": str(tmp_path), "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"})
    assert support.available and support.library.endswith("libfastrtps.so")


def _keystore(root: Path, names) -> Path:
    for name in names:
        folder = root / "enclaves" / "archimede" / name
        folder.mkdir(parents=True)
        (folder / "cert.pem").write_text("-----BEGIN CERTIFICATE-----\n")
    return root


def test_with_security_every_node_gets_its_enclave_and_enforce(tmp_path):
    specs = PROFILES["rover"]
    keystore = _keystore(tmp_path / "ks", [s.name for s in specs])
    have = security.Support(True, "libfastrtps.so", "ok")
    secured, env = security.secure(specs, keystore, have)
    from archimede_bringup.launcher import command_line

    for spec in secured:
        assert spec.ros_arguments[-2:] == ("--enclave", f"/archimede/{spec.name}")
        cmd = command_line(spec, Path("exe"))
        assert cmd[cmd.index("--ros-args"):][3:5] == ["--enclave", f"/archimede/{spec.name}"]
    assert env["ROS_SECURITY_STRATEGY"] == "Enforce" and env["ROS_SECURITY_ENABLE"] == "true"


def test_a_missing_enclave_is_named_with_the_command_that_makes_it(tmp_path):
    keystore = _keystore(tmp_path / "ks", ["driver"])
    with pytest.raises(security.SecurityError, match="create_enclave .* /archimede/kinematics"):
        security.secure(PROFILES["rover"], keystore, security.Support(True, "", "ok"))
    with pytest.raises(security.SecurityError, match="not a directory"):
        security.secure(PROFILES["rover"], tmp_path / "nowhere", security.Support(True, "", "ok"))
