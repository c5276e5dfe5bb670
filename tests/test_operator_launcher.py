"""`archimede up` scopes discovery for every process it starts, refuses security it cannot have."""

from __future__ import annotations

import subprocess
import sys

from archimede_bringup.discovery import DEFAULT_DOMAIN


def _up(env, *argv):
    return subprocess.run([sys.executable, "-m", "archimede_bringup.cli", "up", *argv], env=env,
                          capture_output=True, text=True, timeout=60)


def test_without_settings_up_uses_the_stacks_domain_on_this_host_only(ros_env):
    env = {k: v for k, v in ros_env.items() if not k.startswith("ROS_")}
    done = _up(env, "kinematics", "--dry-run")
    assert done.returncode == 0, done.stderr
    assert f"DDS domain {DEFAULT_DOMAIN}, discovery range LOCALHOST, static peers: none" in done.stdout


def test_a_host_profile_asks_for_its_peer_and_takes_it(ros_env):
    alone = _up(ros_env, "operator", "--dry-run")
    assert "name the rover machine with --peer" in alone.stdout
    paired = _up(ros_env, "operator", "--dry-run", "--peer", "10.0.0.1", "--domain", "12")
    assert "DDS domain 12" in paired.stdout and "static peers: 10.0.0.1" in paired.stdout
    assert "--peer" not in paired.stdout.split("static peers")[1]


def test_view_flag_adds_the_view_processes(ros_env):
    done = _up(ros_env, "fake", "--dry-run", "--view")
    assert "/robot_state --ros-args -r __node:=robot_state" in done.stdout
    assert "/view --ros-args -r __node:=view" in done.stdout


def test_security_that_this_dds_lacks_is_refused_before_anything_starts(ros_env, tmp_path):
    done = _up(ros_env, "kinematics", "--secure", str(tmp_path))
    assert done.returncode == 2
    assert "built without the DDS security libraries" in done.stderr and "nothing started" in done.stderr
    asked = _up(dict(ros_env, ROS_SECURITY_ENABLE="true", ROS_SECURITY_STRATEGY="Enforce"), "kinematics",
                "--dry-run")
    assert asked.returncode == 2 and "with Enforce no node would start" in asked.stderr


def test_bad_discovery_settings_are_named(ros_env):
    done = _up(dict(ros_env, ROS_DOMAIN_ID="1e308"), "kinematics", "--dry-run")
    assert done.returncode == 2 and "ROS_DOMAIN_ID: '1e308' is not a DDS domain" in done.stderr
    done = _up(ros_env, "kinematics", "--dry-run", "--peer", "not a host")
    assert done.returncode == 2 and "--peer: 'not a host'" in done.stderr
