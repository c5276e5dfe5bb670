"""A drive recording of the stack (MCAP with rosbag2's conventions), read into arrays.

What is read, each where present (names from archimede_description.topics):
  commands        /cmd_vel (Twist, or TwistStamped), else /drive_command (mode and twist)
  wheel commands  /wheel_commands (the kinematics' set-points)
  state           /joint_states, /odom, /imu, /ground_truth/odom, /kinematics/status (its mode)
  clock           /clock (the simulated clock, in a recording of the simulated stack)
  set-up          the simulator's (terrain, start, rover, model: archimede_sim.plant.scenario_record),
                  from the file's metadata record, else from a recorded /sim/scenario message

Time base: the stack's clock, which is what the messages' header stamps are on (simulated time in
simulation, the host's clock on hardware). A command without a stamp (/cmd_vel as a Twist) has only
the recorder's log time (the wall clock, or /clock with `record --use-sim-time`), and it is mapped
onto the stack's clock: through the recorded /clock (each /clock message's log time against its
value), else through the stamped messages' log times against their stamps, else taken as it is.
`Drive.time_base` says which.

Stamps that disagree with the clock: with a mapping independent of them (/clock, or one clock for
log and stamps), each stamped topic's reception delay (its log times on the stack's clock less its
stamps, median) is compared with the quickest topic's; a topic whose stamps lead by more than
STAMP_SLACK_S is moved onto the stack's clock by the difference, and `Drive.notes` says so. (In the
simulated stack the driver's /joint_states come stamped some 0.1 s early: it maps the motors'
millisecond tick onto its own /clock time by their least offset, and the simulated motors run
ahead of the nodes' /clock by up to the lockstep and /clock's own lag.)

Decoding uses mcap-ros2-support with the schemas the file carries, so no ROS install is needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from archimede_description import DRIVE_JOINTS, STEER_JOINTS, topics

MCAP_MAGIC = b"\x89MCAP0\r\n"
MAX_BYTES = 4_000_000_000  # 4 GB: a drive of hours; beyond this it is not one drive
JOINTS = STEER_JOINTS + DRIVE_JOINTS
MIN_CLOCK_PAIRS = 10  # /clock messages needed to map log times through it
STAMP_SLACK_S = 0.02  # s: stamps leading their reception by more than the quickest topic's are re-based


class DriveLogError(ValueError):
    """A recording that cannot be re-simulated; the message names the file and what is wrong."""


@dataclass
class Series:
    """One topic's samples: stack-clock times and named fields (equal length)."""

    t: np.ndarray
    values: dict[str, np.ndarray]

    def __len__(self) -> int:
        return int(self.t.size)

    def window(self, start: float, end: float) -> Series:
        m = (self.t >= start) & (self.t <= end)
        return Series(self.t[m], {k: v[m] for k, v in self.values.items()})


@dataclass(frozen=True)
class TopicInfo:
    """What a topic needs to be written again under another name: its type, schema and QoS."""

    type_name: str
    schema_encoding: str
    schema_data: bytes
    offered_qos_profiles: str | None
    type_hash: str


@dataclass
class Drive:
    source: str
    command_topic: str | None
    commands: Series | None  # vx, vy, wz, mode (-1: /cmd_vel, whatever mode the kinematics is in)
    wheel_commands: Series | None  # steer_<w>, rate_<w>
    joint_states: Series | None  # <joint>.position, .velocity, .effort (NaN where a message lacked it)
    odom: Series | None  # x, y, yaw, vx, vy, wz
    imu: Series | None  # roll, pitch, wx, wy, wz, ax, ay, az
    ground_truth: Series | None  # x, y, z, yaw, pitch, roll, vx, vy, wz
    kinematics_mode: int | None
    scenario: object | None  # archimede_sim.plant.scenario_record.SimScenario
    scenario_source: str  # "metadata", "topic" or "none"
    time_base: str
    log_to_stack: tuple[np.ndarray, np.ndarray]  # (log times, stack times) the mapping interpolates
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    log_span: tuple[int, int] = (0, 0)  # first and last log time [ns]
    notes: list[str] = field(default_factory=list)
    stamp_shifts: dict[str, float] = field(default_factory=dict)  # topic -> s added to its stamps

    def stack_time(self, log_s: np.ndarray) -> np.ndarray:
        """Recorder log times [s] on the stack's clock (slope 1 beyond the mapping's ends)."""
        lx, sx = self.log_to_stack
        log_s = np.asarray(log_s, float)
        if lx.size == 0:
            return log_s
        if lx.size == 1:
            return log_s + (sx[0] - lx[0])
        out = np.interp(log_s, lx, sx)
        out = np.where(log_s < lx[0], sx[0] + (log_s - lx[0]), out)
        return np.where(log_s > lx[-1], sx[-1] + (log_s - lx[-1]), out)

    def log_time(self, stack_s: np.ndarray) -> np.ndarray:
        """The inverse: stack times on the recorder's log clock [s] (what a writer beside it uses)."""
        lx, sx = self.log_to_stack
        stack_s = np.asarray(stack_s, float)
        if lx.size == 0:
            return stack_s
        if lx.size == 1:
            return stack_s - (sx[0] - lx[0])
        out = np.interp(stack_s, sx, lx)
        out = np.where(stack_s < sx[0], lx[0] + (stack_s - sx[0]), out)
        return np.where(stack_s > sx[-1], lx[-1] + (stack_s - sx[-1]), out)

    @property
    def state_span(self) -> tuple[float, float]:
        """First and last stack time of the recorded state (joint states, odometry, IMU, ground truth)."""
        series = [
            s for s in (self.joint_states, self.odom, self.imu, self.ground_truth) if s is not None and len(s)
        ]
        if not series:
            raise DriveLogError(
                f"{self.source}: no recorded state ({topics.JOINT_STATES}, {topics.ODOM}, "
                f"{topics.IMU} or {topics.GROUND_TRUTH_ODOM})"
            )
        return min(float(s.t[0]) for s in series), max(float(s.t[-1]) for s in series)


def _stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def yaw_pitch_roll(q) -> tuple[float, float, float]:
    """Z-Y-X angles of a quaternion message (x, y, z, w)."""
    x, y, z, w = q.x, q.y, q.z, q.w
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    return yaw, pitch, roll


def _open(path: Path):
    if not path.exists():
        raise DriveLogError(f"{path}: no such file")
    if path.is_dir():
        raise DriveLogError(f"{path}: is a directory, not an .mcap recording")
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise DriveLogError(f"{path}: cannot read it: {exc.strerror}") from None
    if size > MAX_BYTES:
        raise DriveLogError(f"{path}: {size} bytes, more than a drive recording's {MAX_BYTES}")
    if head != MCAP_MAGIC:
        raise DriveLogError(f"{path}: not an MCAP file ({'empty' if not head else 'no MCAP magic bytes'})")


_COLLECTED = (
    topics.CMD_VEL,
    topics.DRIVE_COMMAND,
    topics.WHEEL_COMMANDS,
    topics.JOINT_STATES,
    topics.ODOM,
    topics.IMU,
    topics.GROUND_TRUTH_ODOM,
    topics.CLOCK,
    topics.KINEMATICS_STATUS,
    topics.SIM_SCENARIO,
)


class _Rows:
    def __init__(self) -> None:
        self.t: list[float] = []
        self.log: list[float] = []
        self.rows: list[dict[str, float]] = []

    def add(self, t: float, log: float, row: dict[str, float]) -> None:
        self.t.append(t)
        self.log.append(log)
        self.rows.append(row)

    def series(self, t: np.ndarray | None = None) -> Series | None:
        if not self.rows:
            return None
        tt = np.asarray(self.t if t is None else t, float)
        order = np.argsort(tt, kind="stable")
        names = list(self.rows[0])
        for r in self.rows:
            names += [n for n in r if n not in names]
        values = {n: np.array([r.get(n, math.nan) for r in self.rows], float)[order] for n in names}
        return Series(tt[order], values)


def _odometry(msg) -> dict[str, float]:
    p, tw = msg.pose.pose, msg.twist.twist
    yaw, pitch, roll = yaw_pitch_roll(p.orientation)
    return {
        "x": p.position.x,
        "y": p.position.y,
        "z": p.position.z,
        "yaw": yaw,
        "pitch": pitch,
        "roll": roll,
        "vx": tw.linear.x,
        "vy": tw.linear.y,
        "wz": tw.angular.z,
    }


def _imu(msg) -> dict[str, float]:
    _, pitch, roll = yaw_pitch_roll(msg.orientation)
    w, a = msg.angular_velocity, msg.linear_acceleration
    return {"roll": roll, "pitch": pitch, "wx": w.x, "wy": w.y, "wz": w.z, "ax": a.x, "ay": a.y, "az": a.z}


def _joints(msg) -> dict[str, float]:
    row = {}
    for k, name in enumerate(msg.name):
        if name not in JOINTS:
            continue
        for fname in ("position", "velocity", "effort"):
            values = getattr(msg, fname)
            if k < len(values):
                row[f"{name}.{fname}"] = float(values[k])
    return row


def _wheels(msg) -> dict[str, float]:
    from archimede_description import WHEELS

    row = {f"steer_{w}": float(msg.steer_angle[k]) for k, w in enumerate(WHEELS)}
    row.update({f"rate_{w}": float(msg.wheel_rate[k]) for k, w in enumerate(WHEELS)})
    return row


def _twist(msg) -> dict[str, float]:
    t = msg.twist if hasattr(msg, "twist") else msg
    return {"vx": t.linear.x, "vy": t.linear.y, "wz": t.angular.z}


def read_drive(path: str | Path) -> Drive:
    """The drive recorded in `path`; DriveLogError naming the file for anything that stops it."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = Path(path)
    _open(path)
    rows = {name: _Rows() for name in _COLLECTED}
    info: dict[str, TopicInfo] = {}
    scenario_texts: list[tuple[str, str]] = []
    try:
        with path.open("rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            if summary is None:
                raise DriveLogError(
                    f"{path}: was never finished (no summary section); "
                    "`archimede bag recover` rewrites it whole"
                )
            for channel in summary.channels.values():
                schema = summary.schemas.get(channel.schema_id)
                if schema is not None:
                    info[channel.topic] = TopicInfo(
                        schema.name,
                        schema.encoding,
                        bytes(schema.data),
                        channel.metadata.get("offered_qos_profiles"),
                        channel.metadata.get("topic_type_hash", ""),
                    )
            for record in reader.iter_metadata():
                if record.name == "archimede.sim" and "scenario" in record.metadata:
                    scenario_texts.append(("metadata", record.metadata["scenario"]))
            wanted = [t for t in _COLLECTED if t in info]
            for _schema, channel, message, msg in reader.iter_decoded_messages(
                topics=wanted, log_time_order=True
            ):
                _collect(rows, channel.topic, message.log_time * 1e-9, msg, scenario_texts)
            stats = summary.statistics
            span = (stats.message_start_time, stats.message_end_time) if stats else (0, 0)
    except DriveLogError:
        raise
    except (McapError, OSError, ValueError, KeyError, IndexError, AttributeError, TypeError, EOFError) as exc:
        raise DriveLogError(
            f"{path}: unreadable ({type(exc).__name__}: {exc}); "
            "`archimede bag check` says what is wrong with it"
        ) from None
    return _assemble(path, rows, info, scenario_texts, span)


def _collect(rows, topic: str, log: float, msg, scenario_texts) -> None:
    if topic == topics.CLOCK:
        rows[topic].add(msg.clock.sec + msg.clock.nanosec * 1e-9, log, {})
    elif topic == topics.CMD_VEL:
        stamped = hasattr(msg, "header")
        rows[topic].add(_stamp(msg.header) if stamped else math.nan, log, {**_twist(msg), "mode": -1.0})
    elif topic == topics.DRIVE_COMMAND:
        rows[topic].add(math.nan, log, {**_twist(msg), "mode": float(msg.mode)})
    elif topic == topics.WHEEL_COMMANDS:
        rows[topic].add(_stamp(msg.header), log, _wheels(msg))
    elif topic == topics.JOINT_STATES:
        row = _joints(msg)
        if row:
            rows[topic].add(_stamp(msg.header), log, row)
    elif topic in (topics.ODOM, topics.GROUND_TRUTH_ODOM):
        rows[topic].add(_stamp(msg.header), log, _odometry(msg))
    elif topic == topics.IMU:
        rows[topic].add(_stamp(msg.header), log, _imu(msg))
    elif topic == topics.KINEMATICS_STATUS:
        rows[topic].add(_stamp(msg.header), log, {"mode": float(msg.mode)})
    elif topic == topics.SIM_SCENARIO:
        scenario_texts.append(("topic", msg.data))


def _time_mapping(rows) -> tuple[str, np.ndarray, np.ndarray]:
    clock = rows[topics.CLOCK]
    if len(clock.t) >= MIN_CLOCK_PAIRS:
        lx, sx = np.asarray(clock.log), np.asarray(clock.t)
        how = f"stack clock (header stamps); log times mapped through the recorded {topics.CLOCK}"
    else:
        pairs = [
            (lg, t)
            for name in (topics.WHEEL_COMMANDS, topics.JOINT_STATES, topics.ODOM, topics.IMU)
            for lg, t in zip(rows[name].log, rows[name].t, strict=True)
            if t > 0.0
        ]
        if not pairs:
            return "the recorder's log clock (no stamped messages, no /clock)", np.array([]), np.array([])
        lx, sx = (np.asarray(v, float) for v in zip(*sorted(pairs), strict=True))
        offset = lx - sx
        if float(np.percentile(offset, 95) - np.percentile(offset, 5)) < 0.5:
            # one clock (hardware, or recorded with --use-sim-time): the least delay is the offset
            lag = float(np.percentile(offset, 2))
            return (
                (
                    "stack clock (header stamps); log times shifted by the least recorded delay "
                    f"({lag * 1e3:.1f} ms)"
                ),
                np.array([lx[0]]),
                np.array([lx[0] - lag]),
            )
        how = "stack clock (header stamps); log times mapped through the stamped messages' log times"
    order = np.argsort(lx, kind="stable")
    lx, sx = lx[order], np.maximum.accumulate(sx[order])  # a clock never runs back
    keep = np.concatenate([[True], np.diff(lx) > 0])
    return how, lx[keep], sx[keep]


def _stamp_shifts(drive: Drive, rows) -> dict[str, float]:
    """Topic -> how far its stamps lead its reception beyond the quickest topic's (see the module
    docstring), for the topics beyond STAMP_SLACK_S."""
    delays = {}
    for name in (
        topics.WHEEL_COMMANDS,
        topics.JOINT_STATES,
        topics.ODOM,
        topics.IMU,
        topics.GROUND_TRUTH_ODOM,
        topics.KINEMATICS_STATUS,
    ):
        r = rows[name]
        if len(r.t) >= 5:
            delays[name] = float(np.median(drive.stack_time(np.asarray(r.log)) - np.asarray(r.t)))
    if len(delays) < 2:
        return {}
    quickest = min(delays.values())
    return {name: d - quickest for name, d in delays.items() if d - quickest > STAMP_SLACK_S}


def _assemble(path: Path, rows, info, scenario_texts, span) -> Drive:
    from archimede_sim.plant.scenario_record import ScenarioRecordError, parse

    how, lx, sx = _time_mapping(rows)
    drive = Drive(
        str(path), None, None, None, None, None, None, None, None, None, "none", how, (lx, sx), info, span
    )
    command = (
        topics.CMD_VEL
        if rows[topics.CMD_VEL].rows
        else (topics.DRIVE_COMMAND if rows[topics.DRIVE_COMMAND].rows else None)
    )
    if command is not None:
        r = rows[command]
        stamped = np.asarray(r.t, float)
        t = np.where(np.isfinite(stamped) & (stamped > 0.0), stamped, drive.stack_time(np.asarray(r.log)))
        drive.command_topic, drive.commands = command, r.series(t)
    shifts = _stamp_shifts(drive, rows) if "stamped messages" not in how else {}
    drive.stamp_shifts = shifts
    for name, shift in shifts.items():
        drive.notes.append(
            f"{name}: its stamps lead its reception by {shift * 1e3:.0f} ms more than the "
            "quickest topic's; re-based onto the stack's clock"
        )

    def series(name):
        r = rows[name]
        return r.series(np.asarray(r.t) + shifts.get(name, 0.0)) if r.rows else None

    drive.wheel_commands = series(topics.WHEEL_COMMANDS)
    drive.joint_states = series(topics.JOINT_STATES)
    drive.odom = series(topics.ODOM)
    drive.imu = series(topics.IMU)
    drive.ground_truth = series(topics.GROUND_TRUTH_ODOM)
    status = rows[topics.KINEMATICS_STATUS].series()
    if status is not None:
        drive.kinematics_mode = int(status.values["mode"][0])
    for where, text in scenario_texts:
        try:
            drive.scenario = parse(text, f"{path}: the simulator's set-up ({where})")
        except ScenarioRecordError as exc:
            raise DriveLogError(str(exc)) from None
        drive.scenario_source = where
        break
    drive.state_span  # noqa: B018 - raises when the recording holds no state at all
    return drive
