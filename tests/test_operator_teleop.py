"""`archimede teleop` as an operator uses it: real keys into a real terminal, a Joy stream over DDS.

The kinematics node runs as its own process; teleop runs with a pseudo-terminal as its keyboard
(keys written to the pty master arrive as typed keys, autorepeat included) or subscribed to /joy
fed by this test. What reaches /cmd_vel, /drive_command and the kinematics' /wheel_commands and
/kinematics/status is read back over DDS.
"""

from __future__ import annotations

import os
import pty
import select
import signal
import subprocess
import sys
import time

import pytest

from archimede_bringup.teleop.cli import DEFAULT_HOLD_S
from archimede_bringup.teleop.core import JoyMap
from archimede_kinematics.modes import Mode

pytestmark = pytest.mark.dds
# Margin over the hold window for the zero to come through a loaded machine (20 Hz ticks, DDS).
MARGIN_S = 0.6


def _stop(proc) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture(scope="module")
def kinematics(ros_env):
    proc = subprocess.Popen([sys.executable, "-m", "archimede_kinematics.node", "--ros-args", "-p",
                             "cmd_timeout:=0.5", "-p", "mode:=GENERAL_ACKERMANN"],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    yield proc
    _stop(proc)


class Peer:
    """This test's node: what teleop and the kinematics publish, and a Joy publisher."""

    def __init__(self):
        import rclpy
        from geometry_msgs.msg import Twist
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import Joy

        from archimede_msgs.msg import DriveCommand, KinematicsStatus, WheelCommands

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("teleop_test_peer", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.twists, self.drive, self.wheels, self.status = [], [], [], []
        n = self.node
        n.create_subscription(Twist, "/cmd_vel", lambda m: self.twists.append(
            (time.monotonic(), m.linear.x, m.linear.y, m.angular.z)), 100)
        n.create_subscription(DriveCommand, "/drive_command", lambda m: self.drive.append(m.mode), 100)
        n.create_subscription(WheelCommands, "/wheel_commands", lambda m: self.wheels.append(
            (time.monotonic(), max(abs(r) for r in m.wheel_rate))), 100)
        n.create_subscription(KinematicsStatus, "/kinematics/status",
                              lambda m: self.status.append(m.mode), 100)
        self.joy_pub = n.create_publisher(Joy, "/joy", 10)
        self.Joy = Joy

    def spin(self, seconds: float, also=None) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)
            if also is not None:
                also()

    def joy(self, axes, buttons) -> None:
        msg = self.Joy()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.axes, msg.buttons = [float(a) for a in axes], [int(b) for b in buttons]
        self.joy_pub.publish(msg)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.ctx.try_shutdown()


@pytest.fixture
def peer(kinematics):
    p = Peer()
    yield p
    p.close()


class Keyboard:
    """teleop on a pseudo-terminal; `type()` writes keys as a keyboard would."""

    def __init__(self, ros_env, *argv):
        self.master, slave = pty.openpty()
        self.proc = subprocess.Popen([sys.executable, "-m", "archimede_bringup.cli", "teleop", *argv],
                                     stdin=slave, stdout=slave, stderr=slave, env=ros_env)
        os.close(slave)
        self.screen = b""

    def read(self) -> None:
        while select.select([self.master], [], [], 0)[0]:
            try:
                chunk = os.read(self.master, 4096)
            except OSError:
                return
            if not chunk:
                return
            self.screen += chunk

    def type(self, keys: bytes) -> None:
        os.write(self.master, keys)

    def ready(self, peer, spin_until) -> None:
        """Until teleop's /cmd_vel publisher is seen (the process started and joined the graph)."""
        assert spin_until(peer.executor, lambda: peer.node.count_publishers("/cmd_vel") > 0, 30.0,
                          every=self.read, process=None), self.screen
        peer.spin(0.5, self.read)

    def close(self) -> int:
        _stop(self.proc)
        self.read()
        os.close(self.master)
        return self.proc.returncode


def _moving(samples, after: float) -> list:
    return [s for s in samples if s[0] > after and any(abs(v) > 1e-9 for v in s[1:])]


def test_keyboard_drives_while_held_and_stops_when_let_go(ros_env, peer, spin_until):
    kb = Keyboard(ros_env)
    try:
        assert spin_until(peer.executor, lambda: peer.wheels, 30.0), "no kinematics output"
        kb.ready(peer, spin_until)
        start = time.monotonic()
        for _ in range(30):  # 'i' held: first press, then autorepeat at 25 Hz
            kb.type(b"i")
            peer.spin(0.04, kb.read)
        released = time.monotonic()
        peer.spin(DEFAULT_HOLD_S + MARGIN_S + 1.0, kb.read)
        forward = _moving(peer.twists, start)
        assert forward and all(s[1] > 0 and s[2] == 0 and s[3] == 0 for s in forward)
        assert max(w for t, w in peer.wheels if start < t < released) > 0.1  # the wheels turned
        # Let go: zero twists follow within the hold window, and nothing moves after them.
        zeros = [s for s in peer.twists if s[0] > released and not any(s[1:])]
        assert zeros, "no zero twist after the key was let go"
        assert zeros[0][0] - released < DEFAULT_HOLD_S + MARGIN_S
        assert not _moving(peer.twists, zeros[0][0])
        assert all(w == 0.0 for t, w in peer.wheels if t > zeros[0][0] + 0.2)
    finally:
        kb.close()


def test_mode_key_changes_the_mode_and_junk_keys_do_nothing(ros_env, peer, spin_until):
    kb = Keyboard(ros_env)
    try:
        kb.ready(peer, spin_until)
        mark = time.monotonic()
        kb.type(b"\xff\xfe\x1b[15~\x00")  # bytes no key sends, F5, NUL
        peer.spin(1.0, kb.read)
        assert not _moving(peer.twists, mark)
        key = str(Mode.SYMMETRIC_ACKERMANN.value + 1).encode()
        kb.type(key)
        assert spin_until(peer.executor, lambda: peer.status and peer.status[-1] == Mode.SYMMETRIC_ACKERMANN,
                          10.0, every=kb.read)
        assert Mode.SYMMETRIC_ACKERMANN in peer.drive
        peer.spin(0.5, kb.read)
        assert b"SYMMETRIC_ACKERMANN in force" in kb.screen
        kb.type(str(Mode.GENERAL_ACKERMANN.value + 1).encode())
        assert spin_until(peer.executor, lambda: peer.status[-1] == Mode.GENERAL_ACKERMANN, 10.0,
                          every=kb.read)
    finally:
        code = kb.close()
    assert code == 0
    assert b"byte(s) that are no key were ignored" in kb.screen


def test_ctrl_c_stops_the_rover_before_quitting(ros_env, peer, spin_until):
    kb = Keyboard(ros_env)
    kb.ready(peer, spin_until)
    for _ in range(10):
        kb.type(b"j")
        peer.spin(0.04, kb.read)
    turning = time.monotonic()
    kb.proc.send_signal(signal.SIGINT)  # what Ctrl-C on the terminal does
    code = kb.proc.wait(timeout=15)
    kb.read()
    assert code == 0, kb.screen.decode(errors="replace")
    peer.spin(0.5)
    kb.close()
    assert _moving(peer.twists, 0.0)[-1][3] > 0
    assert any(not any(s[1:]) for s in peer.twists if s[0] > turning)


def test_without_a_terminal_it_says_so(ros_env):
    proc = subprocess.run([sys.executable, "-m", "archimede_bringup.cli", "teleop"], env=ros_env,
                          stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "not a terminal" in proc.stderr


def test_joystick_needs_its_deadman_and_a_live_stream(ros_env, peer, spin_until):
    m = JoyMap()
    proc = subprocess.Popen([sys.executable, "-m", "archimede_bringup.cli", "teleop", "--joy",
                             "--no-keyboard", "--speed", "0.2"], env=ros_env, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert spin_until(peer.executor, lambda: peer.node.count_subscribers("/joy") > 0, 30.0, process=proc)
        axes = [0.0] * 6
        axes[m.axis_vx] = 0.5
        buttons = [0] * 12

        def stream(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                peer.joy(axes, buttons)
                peer.spin(0.05)

        mark = time.monotonic()
        stream(1.0)  # stick pushed, dead-man not held
        assert not _moving(peer.twists, mark)
        buttons[m.deadman] = 1
        held = time.monotonic()
        stream(1.0)
        forward = _moving(peer.twists, held)
        assert forward and all(s[1] == pytest.approx(0.1) for s in forward)  # half stick of 0.2 m/s
        # The stream stops with the dead-man held (a joy node that died): the timer stops the rover.
        silent = time.monotonic()
        peer.spin(m.timeout + MARGIN_S + 0.5)
        zeros = [s for s in peer.twists if s[0] > silent and not any(s[1:])]
        assert zeros and not _moving(peer.twists, zeros[0][0])
        # A mode button (the dead-man still held) asks for its mode.
        mode_button = next(b for b, mode in m.modes.items() if mode == Mode.LATERAL)
        buttons[mode_button] = 1
        stream(0.5)
        assert spin_until(peer.executor, lambda: peer.status and peer.status[-1] == Mode.LATERAL, 10.0,
                          every=lambda: peer.joy(axes, buttons))
    finally:
        _stop(proc)
    out = proc.stdout.read()
    assert "no joystick sample" in out, out


def test_a_recorded_joystick_session_drives_it_again(ros_env, peer, spin_until, tmp_path):
    """`/joy` recorded by `archimede record` and played back by `archimede replay` drives teleop as the
    live stick did: forward while the recorded dead-man is held, nothing while it is not."""
    m = JoyMap()
    axes, buttons = [0.0] * 6, [0] * 12
    axes[m.axis_vx] = 0.5
    bag = tmp_path / "joy.mcap"
    cli = [sys.executable, "-m", "archimede_bringup.cli"]
    recorder = subprocess.Popen([*cli, "record", "/joy", "-o", str(bag)], env=ros_env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert spin_until(peer.executor, lambda: peer.node.count_subscribers("/joy") > 0, 30.0,
                          process=recorder)
        peer.spin(0.5)

        def stream(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                peer.joy(axes, buttons)
                peer.spin(0.05)

        stream(1.0)                # stick pushed, dead-man not held
        buttons[m.deadman] = 1
        stream(1.5)                # dead-man held
    finally:
        _stop(recorder)
    assert recorder.returncode == 0, recorder.stdout.read()
    teleop = subprocess.Popen([*cli, "teleop", "--joy", "--no-keyboard", "--speed", "0.2"], env=ros_env,
                              stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True)
    player = None
    try:
        assert spin_until(peer.executor, lambda: peer.node.count_subscribers("/joy") > 0, 30.0,
                          process=teleop)
        peer.spin(0.5)
        start = time.monotonic()
        # as docs/recording.md says for playing into a running node: until the player's new publisher
        # is matched (discovery, a second or two on a busy machine) what it sends is lost
        player = subprocess.Popen([*cli, "replay", str(bag), "--wait-for-subscribers", "30"], env=ros_env,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        assert spin_until(peer.executor, lambda: player.poll() is not None, 60.0), "replay did not end"
        assert player.returncode == 0, player.stdout.read()
        peer.spin(m.timeout + MARGIN_S + 0.5)  # the stream ended: the dead-man's timer stops the rover
        moving = _moving(peer.twists, start)
        assert moving and all(s[1] == pytest.approx(0.1) for s in moving)  # half stick of 0.2 m/s
        # the recorded second with the dead-man up drove nothing: the rover moved for the 1.5 s it was
        # held and the dead-man's timeout after, not for the whole 2.5 s of stick
        span = moving[-1][0] - moving[0][0]
        assert 1.0 < span < 1.5 + m.timeout + 0.4, span
        assert peer.twists[-1][1:] == (0.0, 0.0, 0.0)
    finally:
        if player is not None:
            _stop(player)
        _stop(teleop)
