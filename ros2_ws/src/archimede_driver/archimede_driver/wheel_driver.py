"""The rover's eight motors as joints: configuration, one control cycle, faults and recovery.

No rclpy here. `WheelDriver.step(now)` runs one cycle on the bus: a single sync write of every
motor's goals (the contiguous block Goal Velocity..Goal Position, so steer and drive motors
share it) and a single (fast) sync read of every motor's state and health, gathered into one
block by the motors' indirect addresses (`STATE`): so each cycle is two packets and a hardware
error or a tripped watchdog is seen within a cycle. Asked for more cycles a second than the wire
carries (`DriverConfig.rate_hz` above `cycle_wire_s`), it runs bus-bound: the next cycle's request
leaves as soon as this one's reply is in, and the reply is decoded while those bytes are on the
wire, so the host's own work costs no bus time (goals then leave one cycle after their command).
Joint values are SI
in `archimede_description.JOINT_NAMES` order; directions (mirrored right side) and steering
offsets are applied here and nowhere else.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from archimede_description import DRIVE_JOINTS, STEER_JOINTS, WHEELS
from archimede_driver import control_table as ct
from archimede_driver import protocol as p
from archimede_driver import units
from archimede_driver.client import DEFAULT_MARGIN, CommunicationError, DynamixelClient, NoReply, PortError
from archimede_driver.fakebus import wire_time
from archimede_driver.motor_model import MotorLimits, OperatingMode
from archimede_driver.protocol import ProtocolError, StatusError
from archimede_driver.tick_clock import TickClock

POLICIES = ("reboot", "safe")
LIMIT_TOLERANCE = 1e-9  # rad: rounding in the kinematics is not a limit violation (well under a tick)
# s without a wheel command before the wheels are stopped (the kinematics sends at 50 Hz: a dozen
# lost messages); the kinematics' own /cmd_vel timeout is what stops a rover whose teleop went quiet.
COMMAND_TIMEOUT = 0.25
BACKOFF_START, BACKOFF_MAX = 0.1, 2.0  # s between reconnection attempts
MAX_REBOOTS = 3  # per motor; after that the motor stays safe
SCAN_ROUNDS = 5  # pings of each silent motor while configuring, before it is left to the rescans
RESCAN_FIRST, RESCAN_MAX = 10, 200  # cycles before a silent motor is pinged again, doubling per miss
BOOT_PINGS = 20  # pings (each waits a reply timeout) for a rebooted motor to come back
GOAL_BLOCK = (ct.reg("goal_velocity").address, 16)  # goal velocity, profile acc/vel, goal position
# What each cycle reads of every motor, in this order, through Indirect Data 1.. (the registers are
# scattered over the table). The Realtime Tick (the motor's own millisecond clock) dates the reading:
# one whose tick has not moved is not new (Protocol 2.0 has no sequence numbers, so a reply too late
# for its own request would otherwise pass for the next one's).
STATE = ("realtime_tick", "present_current", "present_velocity", "present_position",
         "hardware_error_status", "bus_watchdog", "present_input_voltage", "present_temperature")
STATE_FORMAT = struct.Struct("<" + "".join(
    {1: "b", 2: "h", 4: "i"}[ct.reg(n).size] if ct.reg(n).signed else {1: "B", 2: "H", 4: "I"}[ct.reg(n).size]
    for n in STATE))
STATE_BLOCK = (ct.reg("indirect_data_1").address, STATE_FORMAT.size)  # what the indirect addresses fill
# SI per register unit of the state (read every cycle: the lookups once, here)
_RAD_S = ct.reg("present_velocity").scale
_VOLT = ct.reg("present_input_voltage").scale
_DEGREE = ct.reg("present_temperature").scale
STATE_ADDRESSES = b"".join(  # Indirect Address 1.. : every byte of STATE, in order
    (ct.reg(name).address + k).to_bytes(2, "little") for name in STATE for k in range(ct.reg(name).size))


def cycle_wire_s(ids: Sequence[int], baudrate: int, fast: bool = True) -> float:
    """Seconds one cycle keeps the wire busy (return delay 0): the goals' sync write, the state
    read and its replies, back to back. Its inverse is the most cycles a second the bus carries."""
    goal = p.sync_write(*GOAL_BLOCK, {i: bytes(GOAL_BLOCK[1]) for i in ids})
    request = p.sync_read(*STATE_BLOCK, ids, fast=fast)
    n = STATE_BLOCK[1]
    if fast:
        replies = len(p.encode_fast_status([(i, 0, bytes(n)) for i in ids]))
    else:
        replies = len(ids) * len(p.encode_status(1, 0, bytes(n)))
    return wire_time(len(goal) + len(request) + replies, baudrate)


class CommandError(ValueError):
    """A wheel command the rover cannot execute; names the wheel and the bound it breaks."""


@dataclass(frozen=True)
class Joint:
    name: str
    wheel: str
    motor_id: int
    direction: int
    offset: float  # joint angle at the motor's centre position, rad
    steer: bool
    lower: float = -math.inf
    upper: float = math.inf


def joints_from_rover(rover) -> list[Joint]:
    """Steer joints then drive joints, in JOINT_NAMES order."""
    joints = []
    for w, name in zip(WHEELS, STEER_JOINTS, strict=True):
        m, lim = rover.motors.wheels[w], rover.steering.limits[w]
        joints.append(
            Joint(name, w, m.steer_id, m.steer_direction, m.steer_offset, True, lim.lower, lim.upper)
        )
    for w, name in zip(WHEELS, DRIVE_JOINTS, strict=True):
        m = rover.motors.wheels[w]
        joints.append(Joint(name, w, m.drive_id, m.drive_direction, 0.0, False))
    return joints


@dataclass
class DriverConfig:
    port: str = "/dev/ttyACM0"
    baudrate: int = 1_000_000
    rate_hz: float = 100.0
    hardware_error_policy: str = "reboot"
    fast_read: bool = True
    margin: float = DEFAULT_MARGIN  # s allowed beyond the wire time for a reply
    command_timeout: float = COMMAND_TIMEOUT  # s without a command before the wheels stop

    def __post_init__(self) -> None:
        if self.hardware_error_policy not in POLICIES:
            raise ValueError(
                f"hardware_error_policy must be one of {POLICIES}, got {self.hardware_error_policy!r}"
            )
        if not (math.isfinite(self.rate_hz) and 0.0 < self.rate_hz <= 1000.0):
            raise ValueError(f"rate_hz must be in (0, 1000], got {self.rate_hz}")
        if not (math.isfinite(self.command_timeout) and self.command_timeout > 0.0):
            raise ValueError(f"command_timeout must be a positive number of seconds, got "
                             f"{self.command_timeout}")
        ct.baud_code(self.baudrate)

    @property
    def watchdog_units(self) -> int:
        """Bus Watchdog value: five missed cycles, but never under 100 ms, in 20 ms units."""
        seconds = max(0.1, 5.0 / self.rate_hz)
        return min(127, math.ceil(seconds / units.SECONDS_PER_WATCHDOG_UNIT))


@dataclass
class MotorHealth:
    temperature: float = math.nan  # degC
    voltage: float = math.nan  # V
    hardware_error: int = 0
    responding: bool = False
    reboots: int = 0
    safe: bool = False  # torque held off by policy
    problem: str = ""  # why it is not responding, for the operator
    stale_reads: int = 0  # cycles in which its state was not read (not published as fresh)


@dataclass
class JointSample:
    names: tuple[str, ...]
    position: list[float]
    velocity: list[float]
    effort: list[float]  # N m at the joint
    fresh: list[bool]  # answered in this cycle
    stamp: float = math.nan  # when the motors took these readings, on the clock step() was given


@dataclass
class BusStatus:
    connected: bool
    port: str
    message: str
    reconnect_attempts: int
    cycles: int
    health: dict[str, MotorHealth] = field(default_factory=dict)
    timeouts: dict[str, int] = field(default_factory=dict)
    status_errors: dict[str, int] = field(default_factory=dict)
    corrupt_packets: int = 0
    watchdog_trips: int = 0
    reply_margin: float = math.nan  # s a reply is waited for beyond its wire time now (learnt)
    late_replies: int = 0


class WheelDriver:
    def __init__(
        self, rover, config: DriverConfig, open_client: Callable[..., DynamixelClient] = DynamixelClient
    ):
        self.rover = rover
        self.config = config
        self.joints = joints_from_rover(rover)
        # Each joint's motor model, as the description says (its role's): its envelope and its table.
        self.limits = [MotorLimits.from_rover(rover, "steer" if j.steer else "drive") for j in self.joints]
        self.tables = [ct.table(lim.model) for lim in self.limits]
        self._newton_metre_per_unit = [ct.reg("present_current").scale * lim.torque_per_amp
                                       for lim in self.limits]
        self._open_client = open_client
        self.client: DynamixelClient | None = None
        self.health = {j.name: MotorHealth() for j in self.joints}
        n = len(self.joints)
        self.position, self.velocity, self.effort = [0.0] * n, [0.0] * n, [0.0] * n
        self._steer_goal = [0.0] * 4
        self._rate_goal = [0.0] * 4
        self._command_time = -math.inf
        self._next_attempt = -math.inf
        self._backoff = BACKOFF_START
        self.reconnect_attempts = 0
        self.cycles = 0
        self.message = "not connected yet"
        self._totals = {"timeouts": {}, "status_errors": {}, "corrupt": 0, "late": 0}
        self._alerts: set[str] = set()  # joints whose status carried the alert bit
        self.watchdog_trips = 0
        self._rescan_at: dict[str, tuple[int, int]] = {}  # joint -> (next rescan cycle, current gap)
        self._ticks_read: dict[str, int] = {}  # joint -> Realtime Tick of its last reading
        self._clocks = {j.name: TickClock() for j in self.joints}  # each motor's tick -> our clock
        self._stamps: list[float] = []  # this cycle's readings' times
        self._goal_key: tuple | None = None  # what the cached goal blocks were built for
        self._goal_frame = b""  # their sync write
        self._read_ids: tuple[int, ...] = ()  # whom the state read in flight asks
        self._cycle_s: dict[tuple[int, ...], float] = {}  # responding ids -> a cycle's wire time

    # ---- commands -------------------------------------------------------------------------------
    def set_command(self, steer_angle: Sequence[float], wheel_rate: Sequence[float], now: float) -> None:
        """Validate and store a wheel command; a bad one is refused whole, never clipped."""
        if len(steer_angle) != 4 or len(wheel_rate) != 4:
            raise CommandError(
                f"need 4 steer angles and 4 wheel rates, got {len(steer_angle)} and {len(wheel_rate)}"
            )
        max_rate = self.rover.steering.max_wheel_rate
        for w, angle, rate in zip(WHEELS, steer_angle, wheel_rate, strict=True):
            lim = self.rover.steering.limits[w]
            if not math.isfinite(angle) or not lim.contains(angle, tol=LIMIT_TOLERANCE):
                raise CommandError(f"steer_{w}: {angle} rad is outside its limits [{lim.lower}, {lim.upper}]")
            if not math.isfinite(rate) or abs(rate) > max_rate:
                raise CommandError(f"wheel_{w}: {rate} rad/s exceeds the motor limit {max_rate} rad/s")
        self._steer_goal = [float(a) for a in steer_angle]
        self._rate_goal = [float(r) for r in wheel_rate]
        self._command_time = now

    # ---- unit conversions at the joint boundary ---------------------------------------------------
    def _ticks(self, joint: Joint, angle: float) -> int:
        # The homing offset makes the register read dir * joint angle; only the direction is left.
        return units.CENTRE_TICK + int(round(joint.direction * angle / units.RAD_PER_TICK))

    def _homing_offset(self, joint: Joint) -> int:
        return int(round(joint.direction * joint.offset / units.RAD_PER_TICK))

    # ---- connection and configuration ---------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self.client is not None

    def _connect(self, now: float) -> bool:
        if now < self._next_attempt:
            return False
        self.reconnect_attempts += 1
        try:
            self.client = self._open_client(self.config.port, self.config.baudrate, margin=self.config.margin)
            self.configure()
        except (ProtocolError, OSError) as err:
            self._lose_port(now, f"cannot initialise the bus on {self.config.port}: {err}")
            return False
        self._backoff = BACKOFF_START
        for clock in self._clocks.values():  # the motors may have been powered off meanwhile
            clock.reset()
        self.message = f"running on {self.config.port} at {self.config.baudrate} bit/s"
        missing = [j.name for j in self.joints if not self.health[j.name].responding]
        if missing:
            self.message += f"; not responding: {', '.join(missing)}"
        return True

    def _lose_port(self, now: float, message: str) -> None:
        if self.client is not None:
            self._fold_counters()
            self.client.close()
        self.client = None
        self.message = message
        for h in self.health.values():
            h.responding = False
        self._next_attempt = now + self._backoff
        self._backoff = min(BACKOFF_MAX, self._backoff * 2.0)

    def configure(self) -> None:
        """Put every motor in its mode with its limits; motors that do not answer are reported."""
        assert self.client is not None
        found = self.client.scan(j.motor_id for j in self.joints)
        if not found:
            raise NoReply([j.motor_id for j in self.joints], "ping")
        # A reply lost to a busy host is not a missing motor: ask the silent ones again, quickly.
        for _ in range(SCAN_ROUNDS - 1):
            silent = [j.motor_id for j in self.joints if j.motor_id not in found]
            if not silent:
                break
            found |= self.client.scan(silent)
        for joint in self.joints:
            h = self.health[joint.name]
            h.responding = joint.motor_id in found
            h.problem = "" if h.responding else f"no answer to {SCAN_ROUNDS} pings"
            if h.responding and (wrong := self._wrong_model(joint, found[joint.motor_id][0])):
                h.responding, h.problem = False, wrong
            self._rescan_at.pop(joint.name, None)
            if h.responding:
                try:
                    self._configure_motor(joint)
                except (StatusError, NoReply) as err:  # this motor only; the others carry on
                    h.responding, h.problem = False, f"configuration failed: {err}"
        self.client.return_delay = 0.0
        # Armed only now, all at once: configuring the others takes longer than the watchdog.
        self._arm_watchdog([j.motor_id for j in self._active()])

    def _wrong_model(self, joint: Joint, model_number: int) -> str:
        """Why the motor answering as `model_number` is not configured as `joint`'s ("" if it is the
        model the description gives its role): another model's limits and table would be wrong."""
        expected = self.tables[self.joints.index(joint)]
        if model_number == expected.model_number:
            return ""
        return (f"motor {joint.motor_id} is {ct.model_name(model_number)} (model number {model_number}), the "
                f"description says {expected.model} ({expected.model_number}): not configured")

    def _configure_motor(self, joint: Joint) -> None:
        c, i = self.client, joint.motor_id
        assert c is not None

        table = self.tables[self.joints.index(joint)]  # its model's ranges

        def put(name: str, raw: int) -> None:
            r = table.reg(name)
            c.write(i, r.address, r.encode(raw))

        put("torque_enable", 0)
        put("bus_watchdog", 0)  # clears a trip (host gone): goal writes are refused until then
        put("return_delay_time", 0)
        c.write(i, ct.reg("indirect_address_1").address, STATE_ADDRESSES)  # RAM: again after a reboot
        mode = OperatingMode.POSITION if joint.steer else OperatingMode.VELOCITY
        put("operating_mode", int(mode))
        put("homing_offset", self._homing_offset(joint))
        speed = self.rover.steering.max_rate if joint.steer else self.rover.steering.max_wheel_rate
        put("velocity_limit", table.reg("velocity_limit").from_si(speed))
        if joint.steer:
            lo, hi = sorted((self._ticks(joint, joint.lower), self._ticks(joint, joint.upper)))
            put("min_position_limit", lo)
            put("max_position_limit", hi)
            # Hold where the wheel stands (brought inside its limits) from the moment torque is on.
            reg_pos = ct.reg("present_position")
            ticks = min(max(reg_pos.decode(c.read(i, reg_pos.address, 4)), lo), hi)
            put("goal_position", ticks)
            k = self.joints.index(joint)
            self._steer_goal[k] = joint.direction * (ticks - units.CENTRE_TICK) * units.RAD_PER_TICK
        else:
            gains = self.rover.motors.drive_velocity_gains
            put("velocity_p_gain", gains.p)
            put("velocity_i_gain", gains.i)
            put("goal_velocity", 0)
        if not self.health[joint.name].safe:
            put("torque_enable", 1)

    # ---- the cycle ---------------------------------------------------------------------------------
    def step(self, now: float) -> JointSample | None:
        """One control cycle; None while the port is down."""
        if self.client is None and not self._connect(now):
            return None
        try:
            if not self.client.reading:
                self._send_cycle(now)
            # Bus-bound, the next cycle's goals are queued now and leave with the same read the
            # moment this reply is in (unless the motors answering changed: then a fresh request).
            ids = tuple(self._responding_ids())
            again = ids == self._read_ids and self._bus_bound(ids)
            if again:
                self._write_goals(now)
            got = self._take_state(again=again)
            fresh = self._read_state(got, now)
            self._rescan()
            self._handle_hardware_errors()
        except PortError as err:
            self._lose_port(now, f"port lost: {err}; reconnecting")
            return None
        self.cycles += 1
        # One packet carries every motor: their readings are of one instant (the median drops a motor
        # whose clock mapping is still settling).
        stamp = float(sorted(self._stamps)[len(self._stamps) // 2]) if self._stamps else math.nan
        return JointSample(tuple(j.name for j in self.joints), list(self.position), list(self.velocity),
                           list(self.effort), fresh, stamp)

    def _active(self) -> list[Joint]:
        return [j for j in self.joints if self.health[j.name].responding and not self.health[j.name].safe]

    def _write_goals(self, now: float) -> None:
        stale = now - self._command_time > self.config.command_timeout
        active = tuple(self._active())
        steer = tuple(self._steer_goal)
        rates = (0.0,) * 4 if stale else tuple(self._rate_goal)
        key = (active, steer, rates)
        if key != self._goal_key:  # the goals' packet is built when they change, not every cycle
            data = self._goal_blocks(active, steer, rates)
            self._goal_key, self._goal_frame = key, p.sync_write(*GOAL_BLOCK, data) if data else b""
        if self._goal_frame:  # leaves with the state read's request
            self.client.queue(self._goal_frame)

    def _goal_blocks(self, active, steer, rates) -> dict[int, bytes]:
        gv, pa, pv, gp = (
            ct.reg(n) for n in ("goal_velocity", "profile_acceleration", "profile_velocity", "goal_position")
        )
        steer_profile = pv.from_si(self.rover.steering.max_rate)
        # Drive motors ramp to their goal speed in the firmware (1 kHz): no wheel-spin at a step.
        drive_ramp = pa.from_si(self.rover.steering.max_wheel_acceleration)
        data = {}
        for k, joint in enumerate(self.joints):
            if joint not in active:
                continue
            if joint.steer:
                block = gv.encode(0) + pa.encode(0) + pv.encode(steer_profile)
                block += gp.encode(self._ticks(joint, steer[k]))
            else:
                block = (
                    gv.encode(gv.from_si(joint.direction * rates[k - 4])) + pa.encode(drive_ramp)
                    + pv.encode(0) + gp.encode(0)
                )
            data[joint.motor_id] = block
        return data

    def _responding_ids(self) -> list[int]:
        return [j.motor_id for j in self.joints if self.health[j.name].responding]

    def _bus_bound(self, ids: tuple[int, ...]) -> bool:
        """Asked for more cycles than the wire carries with `ids`: keep a request in flight."""
        if ids not in self._cycle_s:
            self._cycle_s[ids] = cycle_wire_s(ids, self.config.baudrate, self.config.fast_read)
        return bool(ids) and 1.0 / self.config.rate_hz < self._cycle_s[ids]

    def _send_cycle(self, now: float) -> None:
        """The goals and the state read leave together; the replies are taken by _take_state."""
        self._write_goals(now)
        self._read_ids = tuple(self._responding_ids())
        if self._read_ids:
            self.client.begin_sync_read(*STATE_BLOCK, self._read_ids, fast=self.config.fast_read)
        else:
            self.client.flush()

    def _take_state(self, again: bool = False) -> dict[int, tuple[int, bytes]]:
        """This cycle's replies; with `again` the next cycle's read is on the wire as they are decoded."""
        if not self.client.reading:
            return {}
        try:
            return self.client.finish_sync_read(again=again)
        except NoReply:
            return {}

    def _read_state(self, got: dict[int, tuple[int, bytes]], now: float) -> list[bool]:
        fresh = [False] * len(self.joints)
        self._stamps = []
        tripped = []
        for k, joint in enumerate(self.joints):
            if joint.motor_id not in got:
                continue
            error, data = got[joint.motor_id]
            tick, current, velocity, position, hardware, watchdog, voltage, temperature = (
                STATE_FORMAT.unpack(data))
            h = self.health[joint.name]
            h.hardware_error = hardware
            if error & 0x80 or hardware:  # the alert bit, or Hardware Error Status itself
                self._alerts.add(joint.name)
            h.voltage, h.temperature = voltage * _VOLT, temperature * _DEGREE
            if watchdog == -1:  # a stalled host tripped it: stopped, refusing goals
                tripped.append(joint.motor_id)
            if tick == self._ticks_read.get(joint.name):
                continue  # the motor's clock has not moved: an old reply, not a new reading
            self._ticks_read[joint.name] = tick
            self._stamps.append(self._clocks[joint.name].stamp(tick, now))
            d = joint.direction
            self.position[k] = d * (position - units.CENTRE_TICK) * units.RAD_PER_TICK
            self.velocity[k] = d * velocity * _RAD_S
            self.effort[k] = d * current * self._newton_metre_per_unit[k]
            fresh[k] = True
        if tripped:
            self.watchdog_trips += len(tripped)
            active = {j.motor_id for j in self._active()}
            self._arm_watchdog([i for i in tripped if i in active])
        for joint, ok in zip(self.joints, fresh, strict=True):
            if not ok and self.health[joint.name].responding:
                self.health[joint.name].stale_reads += 1
        return fresh

    def _handle_hardware_errors(self) -> None:
        if not self._alerts:
            return
        alerts, self._alerts = self._alerts, set()
        hw = ct.reg("hardware_error_status")
        for name in sorted(alerts):
            joint = next(j for j in self.joints if j.name == name)
            h = self.health[name]
            try:
                h.hardware_error = self.client.read(joint.motor_id, hw.address, 1)[0]
            except (NoReply, StatusError, CommunicationError):
                continue
            if not h.hardware_error or h.safe:
                continue
            if self.config.hardware_error_policy == "reboot" and h.reboots < MAX_REBOOTS:
                h.reboots += 1
                try:
                    self.client.reboot(joint.motor_id)
                    self._clocks[name].reset()  # its tick starts again
                    self._await_boot(joint.motor_id)
                    self._configure_motor(joint)
                    # A reboot clears the Bus Watchdog: without it the motor would keep the last
                    # goal if the host fell silent.
                    self._arm_watchdog([joint.motor_id])
                    h.hardware_error = 0
                except (NoReply, StatusError):
                    pass
            else:
                h.safe = True
                self._torque_off([joint.motor_id])

    def _rescan(self) -> None:
        """Ping a motor that is silent when its turn comes: often at first, then less (each ping of a
        motor that is not there costs a reply timeout). A motor powered late joins when it appears."""
        for joint in self.joints:
            h = self.health[joint.name]
            if h.responding:
                continue
            due, gap = self._rescan_at.setdefault(joint.name, (self.cycles + RESCAN_FIRST, RESCAN_FIRST))
            if self.cycles < due:
                continue
            self._rescan_at[joint.name] = (self.cycles + min(2 * gap, RESCAN_MAX), min(2 * gap, RESCAN_MAX))
            try:
                model_number, _ = self.client.ping(joint.motor_id)
                if wrong := self._wrong_model(joint, model_number):
                    h.problem = wrong
                    continue
                self._configure_motor(joint)
                self._arm_watchdog([joint.motor_id])
            except (StatusError, NoReply) as err:
                h.problem = h.problem if isinstance(err, NoReply) else f"configuration failed: {err}"
                continue
            h.responding, h.problem = True, ""
            del self._rescan_at[joint.name]
            return  # one motor a cycle: configuring one costs a dozen transactions

    def _await_boot(self, motor_id: int) -> None:
        """A rebooting motor is deaf for a moment; ping until it answers (NoReply if it never does)."""
        for _ in range(BOOT_PINGS - 1):
            try:
                self.client.ping(motor_id)
                return
            except NoReply:
                continue
        self.client.ping(motor_id)

    def _arm_watchdog(self, ids: Sequence[int]) -> None:
        """Write 0 (clears a trip) then the timeout: motors stop by themselves if the host stalls."""
        wd = ct.reg("bus_watchdog")
        if ids:
            self.client.sync_write(wd.address, 1, {i: wd.encode(0) for i in ids})
            self.client.sync_write(wd.address, 1, {i: wd.encode(self.config.watchdog_units) for i in ids})

    def _torque_off(self, ids: Sequence[int]) -> None:
        reg = ct.reg("torque_enable")
        self.client.sync_write(reg.address, 1, {i: reg.encode(0) for i in ids})

    def shutdown(self) -> None:
        """Torque off everywhere; the motors coast rather than hold a stale command."""
        if self.client is None:
            return
        ids = self._responding_ids()
        try:
            self._torque_off(ids)
            # Read it back: confirms the write left the port before it closes.
            self.client.sync_read(ct.reg("torque_enable").address, 1, ids)
        except CommunicationError:
            pass
        self._fold_counters()
        self.client.close()
        self.client = None
        self.message = "shut down, torque off"

    # ---- reporting ---------------------------------------------------------------------------------
    def _fold_counters(self) -> None:
        c = self.client
        if c is None:
            return
        for j in self.joints:
            t = self._totals
            t["timeouts"][j.name] = t["timeouts"].get(j.name, 0) + c.timeouts.get(j.motor_id, 0)
            t["status_errors"][j.name] = t["status_errors"].get(j.name, 0) + c.status_errors.get(
                j.motor_id, 0
            )
        self._totals["corrupt"] += c.corrupt_packets
        self._totals["late"] += c.late_replies
        c.late_replies = 0
        c.timeouts.clear()
        c.status_errors.clear()
        c.decoder.errors.clear()

    def status(self) -> BusStatus:
        self._fold_counters()
        return BusStatus(
            connected=self.connected,
            port=self.config.port,
            message=self.message,
            reconnect_attempts=self.reconnect_attempts,
            cycles=self.cycles,
            health=dict(self.health),
            timeouts=dict(self._totals["timeouts"]),
            status_errors=dict(self._totals["status_errors"]),
            corrupt_packets=self._totals["corrupt"],
            watchdog_trips=self.watchdog_trips,
            reply_margin=self.client.latency.margin if self.client is not None else math.nan,
            late_replies=self._totals["late"],
        )
