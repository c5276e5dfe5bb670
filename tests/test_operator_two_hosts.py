"""Two machines: the rover profile and the operator in two network namespaces over a veth pair.

Namespace `rover` runs a fake OpenCR bus and `archimede up rover` on it; namespace `operator`
runs `archimede drive --report` (the operator's commands and the odometry coming back). Both
use the launcher's scoped discovery: this session's domain, range LOCALHOST. Without
ROS_STATIC_PEERS the operator hears nobody (nothing leaves a host by itself); with each naming the
other, /cmd_vel goes over and /joint_states and /odom come back. Needs root and `ip netns`; the
test says why it skips where it cannot.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys

import pytest

pytestmark = pytest.mark.dds
ROVER_IP, OPERATOR_IP = "10.231.77.1", "10.231.77.2"  # inside namespaces this test creates


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)


@pytest.fixture(scope="module")
def namespaces():
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root (ip netns add)")
    if shutil.which("ip") is None:
        pytest.skip("no `ip` command (iproute2) on this machine")
    tag = f"{os.getpid() % 100000}"
    rover, operator = f"arch-rover-{tag}", f"arch-op-{tag}"
    veth_r, veth_o = f"vr{tag}", f"vo{tag}"
    made = _ip("netns", "add", rover)
    if made.returncode != 0:
        pytest.skip(f"this machine does not let us create a network namespace: {made.stderr.strip()}")
    try:
        _ip("netns", "add", operator).check_returncode()
        steps = [("link", "add", veth_r, "type", "veth", "peer", "name", veth_o),
                 ("link", "set", veth_r, "netns", rover), ("link", "set", veth_o, "netns", operator)]
        for ns, dev, addr in ((rover, veth_r, ROVER_IP), (operator, veth_o, OPERATOR_IP)):
            steps += [("-n", ns, "addr", "add", f"{addr}/30", "dev", dev),
                      ("-n", ns, "link", "set", dev, "up"), ("-n", ns, "link", "set", "lo", "up")]
        for step in steps:
            done = _ip(*step)
            if done.returncode != 0:
                pytest.skip(f"cannot set up the veth pair (ip {' '.join(step)}): {done.stderr.strip()}")
        ping = subprocess.run(["ip", "netns", "exec", operator, "ping", "-c", "1", "-W", "2", ROVER_IP],
                              capture_output=True, text=True, timeout=30)
        if ping.returncode != 0 and shutil.which("ping"):
            pytest.skip(f"the veth pair does not carry packets here: {ping.stdout.strip()} "
                        f"{ping.stderr.strip()}")
        yield rover, operator
    finally:
        _ip("netns", "del", operator)
        _ip("netns", "del", rover)


def _in(ns: str, env: dict, *argv: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(["ip", "netns", "exec", ns, sys.executable, "-m", "archimede_bringup.cli", *argv],
                            env=env, start_new_session=True, **kw)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_rover_and_operator_talk_only_through_their_static_peers(namespaces, ros_env, tmp_path):
    rover_ns, operator_ns = namespaces
    link = str(tmp_path / "opencr")
    env = {k: v for k, v in ros_env.items() if k != "ROS_STATIC_PEERS"}
    bus = _in(rover_ns, env, "fakebus", "--link", link, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)

    def rover(*peer: str):
        log = open(tmp_path / f"rover{len(peer)}.log", "w")
        return _in(rover_ns, env, "up", "rover", "--set", f"driver.port={link}", *peer,
                   stdout=log, stderr=subprocess.STDOUT), log

    stack, log = rover()
    try:
        # Scoped discovery, no peer named on either side: the operator's machine hears nothing.
        alone = _in(operator_ns, env, "drive", "--vx", "0.1", "--duration", "1", "--wait", "8",
                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _, err = alone.communicate(timeout=90)
        assert alone.returncode == 1 and "nothing subscribes to /cmd_vel" in err, err
        _stop(stack)
        log.close()
        assert "name the operator machine with --peer" in (tmp_path / "rover0.log").read_text()
        # Each names the other: the operator drives the rover and reads its odometry back.
        stack, log = rover("--peer", OPERATOR_IP)
        paired = dict(env, ROS_STATIC_PEERS=ROVER_IP)
        drive = _in(operator_ns, paired, "drive", "--vx", "0.1", "--duration", "2", "--wait", "40",
                    "--report", stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        out, err = drive.communicate(timeout=180)
        assert drive.returncode == 0, f"{err}\n--- rover:\n{(tmp_path / 'rover2.log').read_text()[-3000:]}"
        summary = json.loads(out[out.index("{"):])
        assert summary["odom"]["dx"] > 0.01  # the wheels turned and odometry came back
    finally:
        _stop(stack)
        _stop(bus)
        log.close()
    assert f"static peers: {OPERATOR_IP}" in (tmp_path / "rover2.log").read_text()
