"""The driver node in its own process, on the fake bus in another, over real DDS and a real pty."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.dds


def _stop(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
    return proc.stdout.read() if proc.stdout else ""


@pytest.fixture(scope="module")
def stack(ros_env, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("drv")
    link, control = tmp / "opencr", tmp / "control.sock"
    bus = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "archimede_driver.fakebus_cli",
            "--link",
            str(link),
            "--control",
            str(control),
        ],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    end = time.monotonic() + 20
    while not (link.exists() and control.exists()) and time.monotonic() < end:
        time.sleep(0.05)
    assert link.exists(), _stop(bus)
    node = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "archimede_driver.node",
            "--ros-args",
            "-p",
            f"port:={link}",  # everything else as the driver ships it
        ],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    yield {"bus": bus, "node": node, "link": link, "control": control}
    _stop(node)
    _stop(bus)


@pytest.fixture(scope="module")
def peer(stack, spin_until):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    from archimede_msgs.msg import WheelCommands

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("drv_test_peer", context=ctx)
    got = {"joints": [], "diag": []}
    node.create_subscription(JointState, "/joint_states", got["joints"].append, 50)
    node.create_subscription(DiagnosticArray, "/diagnostics", got["diag"].append, 50)
    pub = node.create_publisher(WheelCommands, "/wheel_commands", 10)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)

    class Peer:
        def spin_until(self, predicate, timeout, every=None):
            return spin_until(executor, predicate, timeout, every, stack["node"])

        def command(self, steer, rate):
            msg = WheelCommands()
            msg.steer_angle, msg.wheel_rate = list(steer), list(rate)
            pub.publish(msg)

        def fault(self, **order):
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            sock.sendto(json.dumps(order).encode(), str(stack["control"]))
            sock.close()

    p = Peer()
    p.got = got
    assert p.spin_until(lambda: len(got["joints"]) > 3, 30), "no /joint_states from the driver"
    yield p
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def test_joint_states_follow_wheel_commands_in_si(peer):
    from archimede_description import JOINT_NAMES

    steer, rate = [0.2, 0.2, -0.2, -0.2], [1.5, 1.5, 1.5, 1.5]

    def arrived():
        m = peer.got["joints"][-1]
        return all(abs(a - b) < 0.03 for a, b in zip(m.position[:4], steer, strict=True)) and all(
            abs(v - 1.5) < 0.1 for v in m.velocity[4:]
        )

    assert peer.spin_until(arrived, 10, every=lambda: peer.command(steer, rate))
    assert tuple(peer.got["joints"][-1].name) == JOINT_NAMES


def test_diagnostics_report_every_motor_and_the_bus(peer):
    assert peer.spin_until(lambda: len(peer.got["diag"]) >= 2, 5)
    statuses = {s.name: s for s in peer.got["diag"][-1].status}
    assert "driver: bus" in statuses
    fl = statuses["driver: steer_fl"]
    values = {kv.key: kv.value for kv in fl.values}
    assert values["voltage_V"] == "12.0" and "temperature_degC" in values and "timeouts" in values


def test_unplugged_port_is_reported_and_recovered(peer):
    from diagnostic_msgs.msg import DiagnosticStatus

    peer.fault(fault="unplug")

    def bus_level(level):
        def check():
            d = peer.got["diag"][-1] if peer.got["diag"] else None
            return d is not None and any(s.name == "driver: bus" and s.level == level for s in d.status)

        return check

    assert peer.spin_until(bus_level(DiagnosticStatus.ERROR), 5)
    peer.fault(fault="replug")
    assert peer.spin_until(bus_level(DiagnosticStatus.OK), 10)
    n = len(peer.got["joints"])
    assert peer.spin_until(lambda: len(peer.got["joints"]) > n + 5, 5)


def test_a_hardware_error_is_reported_and_the_motor_rebooted(peer):
    peer.fault(fault="hardware_error", id=2, bits=32)  # overload on wheel_fr's drive motor

    def rebooted():
        for d in peer.got["diag"]:
            for s in d.status:
                if s.name == "driver: wheel_fr" and {kv.key: kv.value for kv in s.values}["reboots"] == "1":
                    return True
        return False

    assert peer.spin_until(rebooted, 10)


def _fifo_granted_here() -> bool:
    """Whether this machine grants SCHED_FIFO to a process like ours (asked in a throwaway child)."""
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


def _threads_at(pid: int) -> list[tuple[int, int]]:
    """(policy, priority) of every thread of process `pid`, as the kernel has them."""
    import os
    from pathlib import Path

    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        tid = int(task.name)
        out.append((os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority))
    return out


def _children(pid: int) -> list[int]:
    from pathlib import Path

    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # gone meanwhile
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def test_the_bus_cycle_and_the_responder_run_at_their_shipped_priorities(stack, peer):
    """As shipped, the driver's cycle (its executor's thread) and the fake bus's answering thread run
    under SCHED_FIFO where the machine grants it, the responder above the driver; where it refuses,
    the diagnostics say so and the rest of this module shows the stack drives anyway."""
    import os

    from archimede_description import load_rover
    from archimede_driver.parameters import driver_parameters
    from archimede_driver.scheduling import RESPONDER_PRIORITY

    shipped = driver_parameters(load_rover()).defaults()["thread_priority"]
    assert peer.spin_until(lambda: len(peer.got["diag"]) >= 1, 5)
    bus_status = next(s for s in peer.got["diag"][-1].status if s.name == "driver: bus")
    said = {kv.key: kv.value for kv in bus_status.values}["scheduling"]
    responders = _children(stack["bus"].pid)  # the responder process the fake bus started
    assert len(responders) == 1
    if not _fifo_granted_here():
        assert "refused" in said
        assert all(policy == os.SCHED_OTHER for policy, _ in _threads_at(stack["node"].pid))
        return
    assert said == f"SCHED_FIFO priority {shipped}"
    assert (os.SCHED_FIFO, shipped) in _threads_at(stack["node"].pid)
    main_thread = stack["node"].pid  # the one the executor spins in
    assert os.sched_getscheduler(main_thread) == os.SCHED_FIFO
    assert os.sched_getparam(main_thread).sched_priority == shipped
    assert (os.SCHED_FIFO, RESPONDER_PRIORITY) in _threads_at(responders[0])
    assert RESPONDER_PRIORITY > shipped


def test_stopping_the_node_turns_torque_off(stack, peer):
    node = stack["node"]
    node.terminate()
    node.wait(timeout=10)
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "archimede_driver.cli",
            "--port",
            str(stack["link"]),
            "read",
            "4",
            "torque_enable",
        ],
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert out.stdout.strip() == "torque_enable = 0", out.stdout + out.stderr
