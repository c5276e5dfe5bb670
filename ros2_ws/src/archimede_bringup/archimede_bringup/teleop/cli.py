"""`archimede teleop`: drive from the terminal's keyboard and/or a joystick, dead-man included.

The keyboard is read from the terminal in cbreak mode (keys arrive as typed, Ctrl-C still
interrupts); a joystick arrives as sensor_msgs/Joy on /joy (any joy node, or `archimede replay`
of a recording that has /joy). Commands go out as geometry_msgs/Twist on /cmd_vel; a mode key
or button sends archimede_msgs/DriveCommand (that mode, zero twist) on /drive_command until
/kinematics/status reports the mode. What decides is archimede_bringup.teleop.core.
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import sys
import termios
import threading
import time
import tty
from pathlib import Path

from archimede_bringup import discovery
from archimede_bringup.teleop.core import (
    JoyMap,
    Joystick,
    Keyboard,
    Teleop,
    decode_keys,
    default_speeds,
    help_text,
    joy_map_from_dict,
)
from archimede_description import topics
from archimede_description.arguments import positive_number

CMD_VEL_TOPIC, DRIVE_COMMAND_TOPIC = topics.CMD_VEL, topics.DRIVE_COMMAND
STATUS_TOPIC, JOY_TOPIC = topics.KINEMATICS_STATUS, topics.JOY
# s of no key repeat after which a held key counts as released: longer than the usual autorepeat
# delay of a terminal or desktop (250-600 ms), shorter than the time a rover needs to matter.
DEFAULT_HOLD_S = 0.6


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="archimede teleop", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--speed", type=positive_number("--speed", high=10.0, unit="m/s"),
                   help="linear speed of a key press or full stick [m/s] "
                        "(default: half the rover's top speed)")
    p.add_argument("--turn", type=positive_number("--turn", high=20.0, unit="rad/s"),
                   help="turn rate of a key press or full stick [rad/s] (default: half the rover's top rate)")
    p.add_argument("--hold", type=positive_number("--hold", high=60.0, unit="s"), default=DEFAULT_HOLD_S,
                   help=f"seconds a key drives after its last repeat (default {DEFAULT_HOLD_S})")
    p.add_argument("--rate", type=positive_number("--rate", high=1000.0, unit="Hz"), default=20.0,
                   help="command rate [Hz]")
    p.add_argument("--joy", action="store_true", help=f"also drive from sensor_msgs/Joy on {JOY_TOPIC}")
    p.add_argument("--joy-map", type=Path, metavar="FILE",
                   help="YAML joystick map (axis_vx, axis_vy, axis_wz, deadman, modes, deadzone, timeout)")
    p.add_argument("--no-keyboard", action="store_true",
                   help="joystick only (for running without a terminal)")
    discovery.add_arguments(p)
    return p


def load_joy_map(path: Path | None) -> JoyMap:
    if path is None:
        return JoyMap()
    import yaml

    if path.is_dir():
        raise ValueError(f"--joy-map {path}: is a directory, not a YAML file")
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"--joy-map {path}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ValueError(f"--joy-map {path}: not UTF-8 text") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"--joy-map {path}: not YAML: {exc}") from None
    try:
        return joy_map_from_dict(data)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"--joy-map {path}: {exc}") from None


class Terminal:
    """The operator's terminal: keys in (cbreak), one status line out; restored on exit."""

    def __init__(self, fd: int):
        self.fd = fd
        self.saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        self.ignored = 0

    def keys(self) -> list[str]:
        if not select.select([self.fd], [], [], 0.0)[0]:
            return []
        data = os.read(self.fd, 256)
        if not data:
            raise EOFError
        keys, ignored = decode_keys(data)
        self.ignored += ignored
        return keys

    def restore(self) -> None:
        termios.tcsetattr(self.fd, termios.TCSADRAIN, self.saved)


class _Shell:
    """The rclpy side: publishers, subscriptions, and the tick that publishes what the core says."""

    def __init__(self, node, teleop: Teleop, say):
        from geometry_msgs.msg import Twist

        from archimede_msgs.msg import DriveCommand, KinematicsStatus

        self.node, self.teleop, self.say = node, teleop, say
        self.Twist, self.DriveCommand = Twist, DriveCommand
        self.cmd_pub = node.create_publisher(Twist, CMD_VEL_TOPIC, 10)
        self.mode_pub = node.create_publisher(DriveCommand, DRIVE_COMMAND_TOPIC, 10)
        node.create_subscription(KinematicsStatus, STATUS_TOPIC, self._on_status, 10)
        self.last_limit = ""
        if teleop.joystick is not None:
            from sensor_msgs.msg import Joy

            node.create_subscription(Joy, JOY_TOPIC, self._on_joy, 10)

    def _on_status(self, msg) -> None:
        note = self.teleop.status(msg.mode)
        if note:
            self.say(note)
        reason = msg.reason if msg.modified or not msg.feasible else ""
        if reason and reason != self.last_limit:
            self.say(f"kinematics: {reason}")
        self.last_limit = reason

    def _on_joy(self, msg) -> None:
        note = self.teleop.joystick.sample(msg.axes, msg.buttons, time.monotonic())
        if note:
            self.say(note)

    def publish(self, twist, mode=None) -> None:
        t = self.Twist()
        t.linear.x, t.linear.y, t.angular.z = twist
        if mode is None:
            self.cmd_pub.publish(t)
            return
        cmd = self.DriveCommand()
        cmd.header.stamp = self.node.get_clock().now().to_msg()
        cmd.header.frame_id = "base_link"
        cmd.mode, cmd.twist = int(mode), t
        self.mode_pub.publish(cmd)

    def tick(self, now: float) -> None:
        out, note = self.teleop.output(now)
        if note:
            self.say(note)
        joy = self.teleop.joystick
        if joy is not None and joy.warning:
            self.say(joy.warning)
            joy.warning = None
        if out.twist is not None:
            self.publish(out.twist, out.mode)


def run(args, keyboard_fd: int | None) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from archimede_description import load_rover

    speeds = default_speeds(load_rover(), args.speed, args.turn)
    keyboard = Keyboard(speeds, args.hold) if keyboard_fd is not None else None
    joystick = Joystick(speeds, load_joy_map(args.joy_map)) if args.joy else None
    teleop = Teleop(keyboard, joystick)
    terminal = Terminal(keyboard_fd) if keyboard_fd is not None else None

    def say(text: str) -> None:
        print(f"\r\x1b[K[teleop] {text}", flush=True)

    from rclpy.signals import SignalHandlerOptions

    # Ctrl-C must reach the loop below, which stops the rover, not rclpy's handler, which would
    # shut the context down first and leave nothing to publish the stop with. A flag, not Python's
    # KeyboardInterrupt: raised inside an executor's wait, that leaves the executor unusable for
    # the stop it must still publish.
    quit_asked = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: quit_asked.set())
    signal.signal(signal.SIGTERM, lambda *_: quit_asked.set())
    rclpy.init(args=["archimede_teleop"], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("teleop")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    shell = _Shell(node, teleop, say)
    print(help_text(speeds) if keyboard is not None else
          f"joystick on {JOY_TOPIC}: hold button {joystick.map.deadman} to drive; Ctrl-C quits", flush=True)
    period = 1.0 / args.rate
    next_tick = time.monotonic()
    waiting_said = False
    try:
        while not quit_asked.is_set():
            if terminal is not None:
                try:
                    keys = terminal.keys()
                except EOFError:
                    say("the terminal closed: stopping")
                    break
                for key in keys:
                    note = keyboard.key(key, time.monotonic())
                    if note:
                        say(note)
            now = time.monotonic()
            if now >= next_tick:
                shell.tick(now)
                next_tick = max(next_tick + period, now)
                if shell.cmd_pub.get_subscription_count() == 0 and not waiting_said:
                    say(f"nothing subscribes to {CMD_VEL_TOPIC} yet (is the stack up? ./archimede up ...)")
                    waiting_said = True
                elif shell.cmd_pub.get_subscription_count() > 0 and waiting_said:
                    say(f"{CMD_VEL_TOPIC} has a subscriber: ready")
                    waiting_said = False
            executor.spin_once(timeout_sec=min(0.01, max(0.0, next_tick - time.monotonic())))
        else:
            say("quit: stopping the rover")
    finally:
        for _ in range(3):
            shell.publish((0.0, 0.0, 0.0))
            executor.spin_once(timeout_sec=0.02)
        if terminal is not None:
            terminal.restore()
            if terminal.ignored:
                print(f"[teleop] {terminal.ignored} byte(s) that are no key were ignored", flush=True)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def main(argv: list[str]) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.no_keyboard and not args.joy:
        parser.error("--no-keyboard needs --joy (else nothing drives)")
    if args.joy_map is not None and not args.joy:
        parser.error("--joy-map needs --joy")
    keyboard_fd = None
    if not args.no_keyboard:
        if not os.isatty(sys.stdin.fileno()):
            print("archimede teleop: standard input is not a terminal, and the keyboard needs one "
                  "(use --joy --no-keyboard to drive from a joystick only)", file=sys.stderr)
            return 2
        keyboard_fd = sys.stdin.fileno()
    try:
        discovery.from_arguments(args)
        return run(args, keyboard_fd)
    except (ValueError, discovery.DiscoveryError) as exc:
        print(f"archimede teleop: {exc}", file=sys.stderr)
        return 2
