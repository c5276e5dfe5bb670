"""`archimede up`: start a profile's processes, prefix their logs, stop them all together.

ros2 launch is not available from PyPI, so this is the launcher: each process in its own process
group, its output line-prefixed with its name; Ctrl-C (SIGINT) or SIGTERM, or any one process
exiting, stops all the others in reverse start order (SIGINT, then SIGTERM, then SIGKILL after
grace periods) and says which process ended and why.
"""

from __future__ import annotations

import argparse
import os
import selectors
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

from archimede_bringup import discovery, security
from archimede_bringup.stack import DEFAULT_PROFILE, HOST_ROLES, LINK, PROFILES, VIEW, ProcessSpec
from archimede_description.arguments import positive_number
from archimede_description.inputs import shown

GRACE_S = 5.0


class LaunchError(RuntimeError):
    """A process cannot be started (missing executable, bad parameter)."""


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)


def stop_group(proc: subprocess.Popen, graces: tuple[float, float, float], wait) -> signal.Signals | None:
    """Stop a process started in its own process group: SIGINT (as Ctrl-C), then SIGTERM, then
    SIGKILL to the group, each followed by `wait(grace)` (which returns early once proc exits).
    Returns the last signal sent before proc exited, or None if it had exited already."""
    sent = None
    for sig, grace in zip(STOP_SIGNALS, graces, strict=True):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        sent = sig
        wait(grace)
    return sent


def find_executable(package: str, executable: str) -> Path:
    """Where colcon installed a package's console script (<prefix>/lib/<package>/<exe>)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError as exc:
        raise LaunchError(f"package {package!r} is not installed (is the workspace built?)") from exc
    path = prefix / "lib" / package / executable
    if not os.access(path, os.X_OK):
        raise LaunchError(f"executable {executable!r} of package {package!r} not found at {path}")
    return path


def ros_value(value: object) -> str:
    """A parameter value in --ros-args -p syntax (YAML scalars)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value
    return repr(value)


def program_arguments(options: dict[str, object]) -> list[str]:
    """A program's options as its command line: --name value, True a bare flag, False left out."""
    out: list[str] = []
    for key, value in options.items():
        flag = "--" + key.replace("_", "-")
        if value is True:
            out.append(flag)
        elif value is not False:
            out += [flag, ros_value(value)]
    return out


def command_line(spec: ProcessSpec, executable: Path) -> list[str]:
    cmd = [str(executable), *program_arguments(spec.options)]
    if spec.ros:
        cmd += ["--ros-args", "-r", f"__node:={spec.name}", *spec.ros_arguments]
        for key, value in spec.parameters.items():
            cmd += ["-p", f"{key}:={ros_value(value)}"]
    return cmd


def parameter_table(spec: ProcessSpec):
    """The node's parameter table (archimede_description.parameters)."""
    if spec.executable == "driver_node":
        from archimede_description import load_rover
        from archimede_driver.parameters import driver_parameters

        return driver_parameters(load_rover())
    if spec.executable == "kinematics_node":
        from archimede_kinematics.parameters import KINEMATICS_PARAMETERS

        return KINEMATICS_PARAMETERS
    from archimede_bringup.view.parameters import ROBOT_STATE_PARAMETERS, VIEW_PARAMETERS

    tables = {"robot_state": ROBOT_STATE_PARAMETERS, "view": VIEW_PARAMETERS}
    if spec.executable not in tables:
        raise LaunchError(f"{spec.name}: no parameter table for {spec.package}/{spec.executable}")
    return tables[spec.executable]


def _checked(spec: ProcessSpec, param: str, value: object) -> object:
    """`value` for `param` of `spec` as it will be applied, or LaunchError: every --set must land."""
    from archimede_description.parameters import ParameterError

    if not spec.ros:
        if param not in spec.options:
            raise LaunchError(f"{spec.name} has no option {param!r} (it has {sorted(spec.options)})")
        default = spec.options[param]
        kind = type(default) if default is not LINK else str
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
            raise LaunchError(f"{spec.name}.{param} must be like {default!r}, got {value!r}")
        return value
    if param == "use_sim_time":  # rclpy's own, on every node
        if not isinstance(value, bool):
            raise LaunchError(f"{spec.name}.use_sim_time must be true or false, got {value!r}")
        return value
    table = parameter_table(spec)
    try:
        return table.check({param: value})[param]
    except ParameterError as exc:
        raise LaunchError(str(exc)) from None


def apply_overrides(specs: tuple[ProcessSpec, ...], sets: list[str]) -> tuple[ProcessSpec, ...]:
    """Apply `--set node.param=value` overrides; an unknown node, parameter or option, or a value
    the node would refuse, is an error naming it (nothing is silently ignored)."""
    import yaml

    by_name = {s.name: s for s in specs}
    for item in sets:
        key, sep, raw = item.partition("=")
        node, dot, param = key.partition(".")
        if not sep or not dot or not param:
            raise LaunchError(f"--set {shown(item)}: expected NODE.PARAM=VALUE")
        if node not in by_name:
            raise LaunchError(f"--set {shown(item)}: no process named {shown(node)} (have {sorted(by_name)})")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError as exc:
            reason = str(exc).splitlines()[0]
            raise LaunchError(f"--set {shown(item)}: the value is not YAML: {reason}") from None
        except (ValueError, RecursionError):  # e.g. an integer of more digits than Python converts
            raise LaunchError(f"--set {shown(item)}: the value is far beyond any parameter's range") from None
        spec = by_name[node]
        try:
            value = _checked(spec, param, value)
        except LaunchError as exc:
            raise LaunchError(f"--set {shown(item)}: {exc}") from None
        if spec.ros:
            by_name[node] = replace(spec, parameters={**spec.parameters, param: value})
        else:
            by_name[node] = replace(spec, options={**spec.options, param: value})
    return tuple(by_name[s.name] for s in specs)


def bus_link(profile: str) -> str:
    """A link of this launch's own for the profile's bus: per user and per launch."""
    from archimede_driver.bus_host import default_link

    return default_link(f"{profile}bus")


def resolve_link(specs: tuple[ProcessSpec, ...], link: str) -> tuple[ProcessSpec, ...]:
    """Fill in the bus link: the bus program's own --link if one was set, else `link`."""
    chosen = next((s.options["link"] for s in specs if s.options.get("link", LINK) != LINK), link)

    def fill(values: dict) -> dict:
        return {k: chosen if v == LINK else v for k, v in values.items()}

    return tuple(replace(s, parameters=fill(s.parameters), options=fill(s.options)) for s in specs)


@dataclass
class Child:
    spec: ProcessSpec
    proc: subprocess.Popen
    buffer: bytes = b""
    ready: bool = False


def _emit(name: str, width: int, line: bytes, out) -> None:
    text = line.decode("utf-8", "replace").rstrip("\n")
    out.write(f"[{name:<{width}}] {text}\n")
    out.flush()


def _describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code}"


class Launcher:
    """Runs a set of processes; `run()` returns the exit code for the whole launch."""

    def __init__(self, specs: tuple[ProcessSpec, ...], out=sys.stdout, resolve=find_executable):
        self.specs = specs
        self.resolve = resolve
        self.out = out
        self.children: list[Child] = []
        self.width = max((len(s.name) for s in specs), default=4)
        self._stop_reason: str | None = None

    def log(self, text: str) -> None:
        _emit("up", self.width, text.encode(), self.out)

    def _on_signal(self, signum, _frame) -> None:
        self._stop_reason = f"received {signal.Signals(signum).name}"

    def start(self) -> None:
        executables = [self.resolve(s.package, s.executable) for s in self.specs]
        for spec, exe in zip(self.specs, executables, strict=True):
            cmd = command_line(spec, exe)
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, start_new_session=True,
                                    env={**os.environ, "PYTHONUNBUFFERED": "1"})
            child = Child(spec, proc)
            self.children.append(child)
            self.log(f"started {spec.name} (pid {proc.pid}): {' '.join(cmd)}")
            if spec.settle_s:
                self._settle(child)
                if proc.poll() is not None:
                    return

    def _settle(self, child: Child) -> None:
        """Wait for the child's ready line (at most settle_s), or settle_s when it has none."""
        if not child.spec.ready:
            self._pump(child.spec.settle_s)
            return
        deadline = time.monotonic() + child.spec.settle_s
        while time.monotonic() < deadline and child.proc.poll() is None and not child.ready:
            self._pump(0.1)
        if not child.ready and child.proc.poll() is None:
            self.log(f"{child.spec.name} printed no {child.spec.ready.strip()!r} line within "
                     f"{child.spec.settle_s:g} s; starting the rest anyway")

    def _pump(self, timeout: float) -> None:
        sel = selectors.DefaultSelector()
        for child in self.children:
            if child.proc.stdout and not child.proc.stdout.closed:
                os.set_blocking(child.proc.stdout.fileno(), False)
                sel.register(child.proc.stdout, selectors.EVENT_READ, child)
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            events = sel.select(min(remaining, 0.1)) if sel.get_map() else (time.sleep(remaining) or [])
            if not events:
                break
            for key, _ in events:
                self._read(key.data)
        sel.close()

    def _read(self, child: Child) -> None:
        try:
            chunk = os.read(child.proc.stdout.fileno(), 65536)
        except BlockingIOError:
            return
        if not chunk:
            return
        child.buffer += chunk
        *lines, child.buffer = child.buffer.split(b"\n")
        for line in lines:
            _emit(child.spec.name, self.width, line, self.out)
            if child.spec.ready and child.spec.ready.encode() in line:
                child.ready = True

    def _drain(self, child: Child) -> None:
        self._read(child)
        if child.buffer:
            _emit(child.spec.name, self.width, child.buffer, self.out)
            child.buffer = b""

    def stop(self) -> None:
        """Stop processes in reverse start order: each gets SIGINT, then SIGTERM, then SIGKILL.

        Reverse order matters: the driver turns the motors' torque off on shutdown, which only
        reaches the motors while the bus it was started after (e.g. the fake bus) still runs.
        """
        for child in reversed(self.children):
            self._stop_one(child)
        for child in self.children:
            self._drain(child)
            self.log(f"{child.spec.name} {_describe_exit(child.proc.wait())}")

    def _stop_one(self, child: Child) -> None:
        def wait(grace: float) -> None:  # keep relaying output while it shuts down
            deadline = time.monotonic() + grace
            while time.monotonic() < deadline and child.proc.poll() is None:
                self._pump(0.05)

        sent = stop_group(child.proc, (GRACE_S, GRACE_S, 1.0), wait)
        if sent not in (None, signal.SIGINT) and child.proc.poll() is not None:
            self.log(f"{child.spec.name} needed {sent.name} to stop")

    def run(self, duration: float | None = None) -> int:
        old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        status = 0
        try:
            self.start()
            end = None if duration is None else time.monotonic() + duration
            while self._stop_reason is None:
                self._pump(0.1)
                dead = [c for c in self.children if c.proc.poll() is not None]
                if dead:
                    child = dead[0]
                    self._drain(child)
                    code = child.proc.returncode
                    self._stop_reason = f"{child.spec.name} {_describe_exit(code)}"
                    status = 1
                    break
                if end is not None and time.monotonic() >= end:
                    self._stop_reason = f"--duration {duration} s elapsed"
            self.log(f"stopping all: {self._stop_reason}")
        finally:
            self.stop()
            for s, handler in old.items():
                signal.signal(s, handler)
        return status


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="archimede up", description=__doc__.split("\n\n")[0])
    parser.add_argument("profile", nargs="?", default=DEFAULT_PROFILE, choices=sorted(PROFILES),
                        help=f"which processes to start (default {DEFAULT_PROFILE})")
    parser.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE",
                        help="override a node parameter, e.g. --set driver.port=/dev/ttyUSB0")
    parser.add_argument("--dry-run", action="store_true", help="print the command lines and exit")
    parser.add_argument("--duration", type=positive_number("--duration", high=1e7, unit="s"), default=None,
                        help="stop everything after this many seconds (default: until Ctrl-C)")
    parser.add_argument("--view", action="store_true",
                        help="also serve the live view to Foxglove (robot_state + view, ws://127.0.0.1:8765)")
    parser.add_argument("--secure", type=Path, metavar="KEYSTORE",
                        help="start every node with DDS-Security enforced, enclaves /archimede/<node> "
                             "(only where the DDS has security; docs/operator.md)")
    discovery.add_arguments(parser)
    return parser


def prepare(args, out=sys.stdout) -> tuple[ProcessSpec, ...]:
    """The processes to start and the DDS environment they share (discovery, security)."""
    specs = PROFILES[args.profile]
    if args.view:  # the rover profile has its own robot_state already
        have = {s.name for s in specs}
        specs += tuple(s for s in VIEW if s.name not in have)
    specs = resolve_link(apply_overrides(specs, args.set), bus_link(args.profile))
    settings = discovery.from_arguments(args)
    print(f"[up] {settings.describe()}", file=out, flush=True)
    if args.profile in HOST_ROLES and not settings.peers:
        print(f"[up] {args.profile} is one host of a pair: name the {HOST_ROLES[args.profile]} machine with "
              "--peer HOST (or ROS_STATIC_PEERS), else only this host hears it", file=out, flush=True)
    if args.secure is not None:
        specs, env = security.secure(specs, args.secure, security.detect())
        os.environ.update(env)
        print(f"[up] DDS-Security enforced, keystore {env['ROS_SECURITY_KEYSTORE']}", file=out, flush=True)
    else:
        security.refuse_insecure_request()
    return specs


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    try:
        specs = prepare(args)
        if args.dry_run:
            for spec in specs:
                print(" ".join(command_line(spec, find_executable(spec.package, spec.executable))))
            return 0
        return Launcher(specs).run(duration=args.duration)
    except (LaunchError, discovery.DiscoveryError, security.SecurityError) as exc:
        print(f"archimede up: {exc}", file=sys.stderr)
        return 2
