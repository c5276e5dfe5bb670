"""X-series motors (each with its model's table) on one Protocol 2.0 bus: bytes in, timed bytes out (no I/O).

`FakeBus.handle` takes one decoded instruction packet and returns the status packets the
devices would put on the wire, each with the time after the instruction's last byte at which
its own last byte would arrive (return delay time plus wire time at the bus baud, devices
answering one after another). The pty server (`fakebus_server`) does the I/O and the waiting.

This is the motors' protocol side only, as in the real motor, where the bus never waits for the
motor loop: the control tables go out as goal registers through a `MotorLink` and present values
come back from it (`motor_link`). What moves the shafts is an engine (`motor_engine`): by
default the unloaded shafts of `FreeShaftEngine`, stepped in step with `advance(now)`; a server
runs the engine apart (`FakeBusServer`, `bus_host`), and a simulator brings its own engine.
"""

from __future__ import annotations

import struct
import threading
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from archimede_driver import control_table as ct
from archimede_driver import protocol as p
from archimede_driver import units
from archimede_driver.motor_engine import (
    AMBIENT_TEMPERATURE,
    INPUT_DTYPE,
    OUTPUT_DTYPE,
    PHYSICS_STEP,
    FreeShaftEngine,
)
from archimede_driver.motor_link import MotorLink, couple
from archimede_driver.motor_model import MotorLimits, OperatingMode, motor_limits, per_motor
from archimede_driver.protocol import HardwareError, Instruction

BITS_PER_BYTE = 10  # start + 8 data + stop

_GOAL_REGISTERS = (
    "goal_pwm",
    "goal_current",
    "goal_velocity",
    "profile_acceleration",
    "profile_velocity",
    "goal_position",
)
_MODE_RESET_REGISTERS = (
    "velocity_i_gain",
    "velocity_p_gain",
    "position_d_gain",
    "position_i_gain",
    "position_p_gain",
    "feedforward_2nd_gain",
    "feedforward_1st_gain",
    "profile_acceleration",
    "profile_velocity",
)


# Instructions that can change goal registers, torque or mode: the engine hears of them at once.
_CHANGING = (Instruction.WRITE, Instruction.ACTION, Instruction.SYNC_WRITE, Instruction.BULK_WRITE,
             Instruction.REBOOT, Instruction.FACTORY_RESET)
_GAINS = ("velocity_i_gain", "velocity_p_gain", "position_d_gain", "position_i_gain", "position_p_gain",
          "feedforward_1st_gain", "feedforward_2nd_gain")


def _code(r: ct.Register) -> str:
    code = {1: "b", 2: "h", 4: "i"}[r.size]
    return code if r.signed else code.upper()


_ACCESS = {r.name: (struct.Struct("<" + _code(r)), r.address) for r in ct.REGISTERS.values()}
# Every motor's table as one row of an (n, TABLE_SIZE) byte array; this dtype views a row as its
# registers, so present values and goals move for all motors in one numpy operation.
_REGISTERS = np.dtype({
    "names": [r.name for r in ct.REGISTERS.values()],
    "formats": ["<" + {"b": "i1", "h": "i2", "i": "i4", "B": "u1", "H": "u2", "I": "u4"}[_code(r)]
                for r in ct.REGISTERS.values()],
    "offsets": [r.address for r in ct.REGISTERS.values()],
    "itemsize": ct.TABLE_SIZE,
})

def _factory(table: ct.ControlTable) -> np.ndarray:
    """A model's control table as it leaves the factory."""
    return np.frombuffer(bytes(table.default_table()), np.uint8)
_INDIRECT_DATA = np.array(sorted(ct.INDIRECT_DATA))  # indirect data bytes, and their address registers
_INDIRECT_ADDRESS_LOW = np.array([ct.INDIRECT_DATA[a] for a in _INDIRECT_DATA])
_INDIRECT_ADDRESS_HIGH = _INDIRECT_ADDRESS_LOW + 1
_INDIRECT_ADDRESS_BYTES = np.concatenate([_INDIRECT_ADDRESS_LOW, _INDIRECT_ADDRESS_HIGH])
_FIRST_INDIRECT_DATA = int(_INDIRECT_DATA[0])  # below it, no byte is an indirect one
_INT32 = (-(2**31), 2**31 - 1)


def wire_time(n_bytes: int, baudrate: int) -> float:
    return n_bytes * BITS_PER_BYTE / baudrate


@dataclass
class Reply:
    after: float  # s after the instruction's last byte when this reply's last byte is on the wire
    data: bytes
    motor_id: int


@dataclass
class _Fault:
    kind: str  # "drop", "corrupt" or "delay"
    motor_id: int | None
    remaining: int
    delay: float = 0.0


@dataclass
class Faults:
    """Fault injection, applied to replies as they leave the bus. Thread-safe."""

    _pending: list[_Fault] = field(default_factory=list)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def drop(self, count: int = 1, motor_id: int | None = None) -> None:
        self._add(_Fault("drop", motor_id, count))

    def corrupt(self, count: int = 1, motor_id: int | None = None) -> None:
        self._add(_Fault("corrupt", motor_id, count))

    def delay(self, seconds: float, count: int = 1, motor_id: int | None = None) -> None:
        self._add(_Fault("delay", motor_id, count, seconds))

    def clear(self) -> None:
        with self._lock:
            self._pending.clear()

    @property
    def pending(self) -> int:
        """Faults armed but not yet spent."""
        with self._lock:
            return sum(f.remaining for f in self._pending)

    def _add(self, fault: _Fault) -> None:
        if fault.remaining < 1:
            raise ValueError(f"fault count must be at least 1, got {fault.remaining}")
        with self._lock:
            self._pending.append(fault)

    def apply(self, replies: list[Reply]) -> list[Reply]:
        out = []
        with self._lock:
            for reply in replies:
                for fault in self._pending:
                    if fault.motor_id not in (None, reply.motor_id):
                        continue
                    fault.remaining -= 1
                    if fault.kind == "drop":
                        reply = None
                    elif fault.kind == "corrupt":
                        flipped = bytearray(reply.data)
                        flipped[len(flipped) // 2] ^= 0x5A
                        reply = Reply(reply.after, bytes(flipped), reply.motor_id)
                    else:
                        reply = Reply(reply.after + fault.delay, reply.data, reply.motor_id)
                    break
                self._pending = [f for f in self._pending if f.remaining > 0]
                if reply is not None:
                    out.append(reply)
        return out


class FakeDevice:
    """One motor's control table (its model's: model number, defaults, ranges) and the rules its
    firmware applies to it."""

    def __init__(self, motor_id: int, baud_code: int, table: ct.ControlTable, mem: np.ndarray | None = None):
        self.table = table
        self._factory = _factory(self.table)
        self.mem = mem if mem is not None else self._factory.copy()  # a row of the bus's tables
        self.mem[:] = self._factory
        self._index_key, self._index_cache = b"", None
        self._set("id", motor_id)
        self._set("baud_rate", baud_code)
        self.registered: tuple[int, bytes] | None = None
        self.last_instruction_time = 0.0  # on the motors' clock
        self.temperature = AMBIENT_TEMPERATURE

    # Register access by name, raw values (the physics loop does this a lot: struct, not slicing).
    def get(self, name: str) -> int:
        fmt, address = _ACCESS[name]
        return fmt.unpack_from(self.mem, address)[0]

    def _set(self, name: str, raw: int) -> None:
        fmt, address = _ACCESS[name]
        fmt.pack_into(self.mem, address, raw)

    @property
    def motor_id(self) -> int:
        return self.get("id")

    @property
    def torque_on(self) -> bool:
        return self.get("torque_enable") == 1

    @property
    def shut_down(self) -> bool:
        return bool(self.get("hardware_error_status") & self.get("shutdown"))

    def error_byte(self, code: int = 0) -> int:
        return code | (p.ALERT_BIT if self.get("hardware_error_status") else 0)

    def reboot(self) -> None:
        eeprom = self.mem[:64].copy()
        self.mem[:] = self._factory
        self.mem[:64] = eeprom
        self.registered = None

    def factory_reset(self, option: int) -> None:
        keep_id, keep_baud = self.get("id"), self.get("baud_rate")
        self.mem[:] = self._factory
        if option in (0x01, 0x02):
            self._set("id", keep_id)
        if option == 0x02:
            self._set("baud_rate", keep_baud)

    # ---- indirect addressing: Indirect Data n is the byte Indirect Address n names -------------
    def _index(self) -> np.ndarray:
        """Each table address's target (itself, or for indirect data the byte its address names),
        rebuilt only when an indirect address changed: the state read goes through it every cycle."""
        key = self.mem[_INDIRECT_ADDRESS_BYTES].tobytes()
        if key != self._index_key:
            index = np.arange(ct.TABLE_SIZE)
            named = self.mem[_INDIRECT_ADDRESS_LOW].astype(np.int64) | self.mem[_INDIRECT_ADDRESS_HIGH] << 8
            index[_INDIRECT_DATA] = np.minimum(named, ct.TABLE_SIZE - 1)
            self._index_cache, self._index_key = index, key
        return self._index_cache

    def _runs(self, address: int, data: bytes) -> list[tuple[int, bytes]]:
        """A write as runs of consecutive target bytes (indirect data written through)."""
        runs: list[tuple[int, bytearray]] = []
        for target, byte in zip(self._index()[address:address + len(data)], data, strict=True):
            if runs and runs[-1][0] + len(runs[-1][1]) == target:
                runs[-1][1].append(byte)
            else:
                runs.append((int(target), bytearray((byte,))))
        return [(a, bytes(b)) for a, b in runs]

    def read(self, address: int, length: int) -> bytes:
        """The table's bytes as the firmware answers a read (indirect data read through)."""
        if address + length <= _FIRST_INDIRECT_DATA:
            return self.mem[address:address + length].tobytes()
        return self.mem[self._index()[address:address + length]].tobytes()

    def check_write(self, address: int, data: bytes) -> int:
        """Error number a write would get (0 if accepted): the firmware's checks, in its order."""
        if address < 0 or address + len(data) > ct.TABLE_SIZE:
            return p.AccessError.code
        if address + len(data) > _FIRST_INDIRECT_DATA:
            for target, chunk in self._runs(address, data):
                code = self._check_direct(target, chunk)
                if code:
                    return code
            return 0
        return self._check_direct(address, data)

    def _check_direct(self, address: int, data: bytes) -> int:
        end = address + len(data)
        if address < 0 or end > ct.TABLE_SIZE:
            return p.AccessError.code
        torque_on = tripped = None  # read once, and only if a register asks
        for r in self.table.registers_in(address, len(data)):
            if r.address < address or r.address + r.size > end:
                return p.DataLengthError.code
            if not r.writable:
                return p.AccessError.code
            if r.area is ct.Area.EEPROM:
                torque_on = self.torque_on if torque_on is None else torque_on
                if torque_on:
                    return p.AccessError.code
            raw = r.decode(data[r.address - address :])
            if not r.minimum <= raw <= r.maximum:
                return p.DataRangeError.code
            if r.name in _GOAL_REGISTERS:
                tripped = self.get("bus_watchdog") == -1 if tripped is None else tripped
                if tripped:
                    return p.DataRangeError.code
                limit = self._limit_error(r.name, raw)
                if limit:
                    return limit
            if r.name == "torque_enable" and raw == 1 and self.shut_down:
                return p.ResultFail.code
        return 0

    def _limit_error(self, name: str, raw: int) -> int:
        if name == "goal_velocity" and abs(raw) > self.get("velocity_limit"):
            return p.DataLimitError.code
        if name == "goal_pwm" and abs(raw) > self.get("pwm_limit"):
            return p.DataLimitError.code
        if name == "goal_current" and abs(raw) > self.get("current_limit"):
            return p.DataLimitError.code
        if name == "profile_velocity" and raw > self.get("velocity_limit"):
            return p.DataLimitError.code
        if name == "goal_position" and self.get("operating_mode") == OperatingMode.POSITION:
            if not self.get("min_position_limit") <= raw <= self.get("max_position_limit"):
                return p.DataLimitError.code
        return 0

    def apply_write(self, address: int, data: bytes) -> None:
        if address + len(data) > _FIRST_INDIRECT_DATA:
            for target, chunk in self._runs(address, data):
                self._apply_direct(target, chunk)
            return
        self._apply_direct(address, data)

    def _apply_direct(self, address: int, data: bytes) -> None:
        old_mode = self.get("operating_mode")
        self.mem[address : address + len(data)] = np.frombuffer(data, np.uint8)
        if self.get("operating_mode") != old_mode:
            for name in _MODE_RESET_REGISTERS:
                self._set(name, self.table.reg(name).default)
            self._set("goal_pwm", self.get("pwm_limit"))
            self._set("goal_current", self.get("current_limit"))


class FakeBus:
    """The devices and the bus they share; their motors are behind `link` (see the module doc)."""

    def __init__(
        self,
        ids: Iterable[int] = range(1, 9),
        baudrate: int = 1_000_000,
        limits: MotorLimits | tuple[MotorLimits, ...] | None = None,
        *,
        engine=None,
        link: MotorLink | None = None,
        start_time: float = 0.0,
        physics_step: float = PHYSICS_STEP,
    ):
        ids = list(ids)
        if not ids or len(set(ids)) != len(ids):
            raise ValueError(f"motor ids must be distinct and non-empty, got {ids}")
        code = ct.baud_code(baudrate)
        self.baudrate = baudrate
        self.tables = np.zeros((len(ids), ct.TABLE_SIZE), np.uint8)
        self.registers = self.tables.view(_REGISTERS)[:, 0]  # (n,) records, one field per register
        if limits is None:
            from archimede_description import load_rover

            limits = motor_limits(load_rover(), ids)
        self.limits = per_motor(limits, len(ids))  # each motor answers as its model
        self.devices = [FakeDevice(i, code, ct.table(self.limits[k].model), self.tables[k])
                        for k, i in enumerate(ids)]
        self._supply = np.array([v.supply_voltage for v in self.limits])
        if engine is None and link is None:
            engine = FreeShaftEngine(limits, len(ids), physics_step=physics_step, start_time=start_time)
        if link is not None and link.n != len(ids):
            raise ValueError(f"the motor link has {link.n} motors, the bus {len(ids)}")
        self.engine = engine  # stepped by advance(); None when a runner elsewhere drives the link
        self.link = link if link is not None else MotorLink(len(ids))
        self.faults = Faults()
        self.now = engine.time if engine is not None else float(start_time)  # the motors' clock
        self.lock = threading.RLock()
        self._memory_reset = False
        self._inputs_seen = 0
        self._outputs_seen = -1
        self._outputs = np.zeros(len(ids), OUTPUT_DTYPE)
        self._outputs["temperature"] = AMBIENT_TEMPERATURE
        self._push_inputs()
        if engine is not None:
            self.advance(engine.time)
        self._sync_present()

    def detach_engine(self):
        """Hand the engine to a runner of its own (a server's physics thread); returns it."""
        engine, self.engine = self.engine, None
        return engine

    # ---- faults a test or operator raises ----------------------------------------------------
    def raise_hardware_error(self, motor_id: int, bits: HardwareError) -> None:
        with self.lock:
            dev = self._device(motor_id)
            if dev is None:
                raise ValueError(f"no motor {motor_id} on this bus")
            dev._set("hardware_error_status", dev.get("hardware_error_status") | int(bits))
            if dev.shut_down:
                dev._set("torque_enable", 0)
                self._push_inputs()

    # ---- the motors behind the link --------------------------------------------------------------
    def advance(self, now: float) -> None:
        """Step the bus's own engine to `now` [s] on the motors' clock, then `refresh`."""
        with self.lock:
            if self.engine is None:
                raise RuntimeError("this bus's engine runs elsewhere: refresh() reads what it did")
            self._inputs_seen = couple(self.engine, self.link, now, self._inputs_seen)
            self.refresh()

    def refresh(self) -> None:
        """Take the latest present values from the link, and what the firmware does with time:
        the bus watchdogs and the overheating shutdown, on the motors' clock."""
        with self.lock:
            if self.link.outputs_published == self._outputs_seen:
                return  # the motors' clock has not moved: nothing has changed
            got = self.link.receive()
            if got is None:
                return
            self._outputs_seen = self.link.outputs_published
            self.now, self._outputs = got
            for i, d in enumerate(self.devices):
                d.temperature = float(self._outputs["temperature"][i])
            self._sync_present()
            for d in self.devices:
                if d.temperature > d.get("temperature_limit") and not (
                    d.get("hardware_error_status") & HardwareError.OVERHEATING
                ):
                    self.raise_hardware_error(d.motor_id, HardwareError.OVERHEATING)
            self._check_watchdogs()

    def _push_inputs(self) -> None:
        """The goal side of every control table, SI at the shaft, to the engine."""
        r = self.registers
        inputs = np.empty(len(self.devices), INPUT_DTYPE)
        inputs["mode"] = r["operating_mode"]
        inputs["torque_enabled"] = r["torque_enable"] == 1
        inputs["goal_position"] = (r["goal_position"].astype(np.int64) - r["homing_offset"]
                                   - units.CENTRE_TICK) * units.RAD_PER_TICK
        inputs["goal_velocity"] = r["goal_velocity"] * units.RAD_S_PER_VELOCITY_UNIT
        inputs["profile_velocity"] = r["profile_velocity"] * units.RAD_S_PER_VELOCITY_UNIT
        inputs["profile_acceleration"] = r["profile_acceleration"] * units.RAD_S2_PER_ACCEL_UNIT
        inputs["velocity_limit"] = r["velocity_limit"] * units.RAD_S_PER_VELOCITY_UNIT
        inputs["current_limit"] = r["current_limit"] * units.AMP_PER_CURRENT_UNIT
        inputs["goal_current"] = r["goal_current"] * units.AMP_PER_CURRENT_UNIT
        inputs["goal_duty"] = r["goal_pwm"] * units.DUTY_PER_PWM_UNIT
        for name in _GAINS:
            inputs[name] = r[name]
        self.link.send_inputs(inputs)

    def _check_watchdogs(self) -> None:
        tripped = False
        for d in self.devices:
            wd = d.get("bus_watchdog")
            if (
                wd > 0
                and d.torque_on
                and self.now - d.last_instruction_time > wd * units.SECONDS_PER_WATCHDOG_UNIT
            ):
                d._set("bus_watchdog", -1)
                # The motor stops: velocity goal to zero, position goal to where it is.
                d._set("goal_velocity", 0)
                d._set("goal_position", d.get("present_position"))
                tripped = True
        if tripped:
            self._push_inputs()

    def _sync_present(self) -> None:
        out, r = self._outputs, self.registers
        home = r["homing_offset"].astype(np.float64)

        def ticks(angle):
            return np.clip(np.rint(angle / units.RAD_PER_TICK + units.CENTRE_TICK + home), *_INT32)

        r["present_position"] = ticks(out["position"])
        r["position_trajectory"] = ticks(out["position_trajectory"])
        r["present_velocity"] = np.clip(np.rint(out["velocity"] / units.RAD_S_PER_VELOCITY_UNIT), *_INT32)
        r["velocity_trajectory"] = np.clip(
            np.rint(out["velocity_trajectory"] / units.RAD_S_PER_VELOCITY_UNIT), *_INT32)
        r["present_current"] = np.clip(np.rint(out["current"] / units.AMP_PER_CURRENT_UNIT), -32768, 32767)
        r["present_pwm"] = np.clip(np.rint(out["duty"] / units.DUTY_PER_PWM_UNIT), -32768, 32767)
        r["present_input_voltage"] = np.rint(self._supply / units.VOLT_PER_VOLTAGE_UNIT)
        r["present_temperature"] = np.clip(np.rint(out["temperature"]), 0, 255)
        r["moving"] = np.abs(r["present_velocity"].astype(np.int64)) > r["moving_threshold"]
        r["realtime_tick"] = int(self.now * 1000) % 32768

    # ---- the bus -------------------------------------------------------------------------------
    def _device(self, motor_id: int) -> FakeDevice | None:
        for d in self.devices:
            if d.motor_id == motor_id:
                return d
        return None

    def _listening(self, host_baud: int | None) -> list[FakeDevice]:
        """Devices that can hear the bus: their baud register matches the line's baud."""
        baud = host_baud or self.baudrate
        return [d for d in self.devices if ct.BAUD_RATES[d.get("baud_rate")] == baud]

    def handle(self, packet: p.Packet, now: float | None = None, host_baud: int | None = None) -> list[Reply]:
        """Execute one instruction; the replies come back in wire order with their timing.

        With `now` [s] the bus's own engine is first stepped to it (`advance`); without, the latest
        present values are taken from the link (`refresh`), as a server does whose engine runs apart.
        """
        with self.lock:
            if now is not None and self.engine is not None:
                self.advance(now)
            else:
                self.refresh()
            baud = host_baud or self.baudrate
            devices = self._listening(host_baud)
            self.link.host_contact(self.now)
            for d in devices:
                if packet.id in (d.motor_id, p.BROADCAST_ID):  # what the watchdog counts as contact
                    d.last_instruction_time = self.now
            homing = self.registers["homing_offset"].copy()
            statuses = self._execute(packet, devices)
            replies, t = [], 0.0
            for dev, frame in statuses:
                t += dev.get("return_delay_time") * units.SECONDS_PER_RETURN_DELAY_UNIT + wire_time(
                    len(frame), baud
                )
                replies.append(Reply(t, frame, dev.motor_id))
            # Present registers follow at once what a configuration write changed (homing offset, a
            # reboot or factory reset wiping them); the engine hears of every goal change at once.
            if self._memory_reset or np.any(self.registers["homing_offset"] != homing):
                self._memory_reset = False
                self._sync_present()
            if packet.instruction in _CHANGING:
                self._push_inputs()
            return self.faults.apply(replies)

    def _execute(self, packet: p.Packet, devices: list[FakeDevice]) -> list[tuple[FakeDevice, bytes]]:
        if packet.is_status:
            return []
        inst, params = packet.instruction, packet.params
        if packet.id == p.BROADCAST_ID:
            return self._broadcast(inst, params, devices)
        dev = next((d for d in devices if d.motor_id == packet.id), None)
        if dev is None:
            return []
        frame = self._unicast(dev, inst, params)
        return [] if frame is None else [(dev, frame)]

    def _status(self, dev: FakeDevice, inst: int, code: int = 0, data: bytes = b"") -> bytes | None:
        level = dev.get("status_return_level")
        if inst != Instruction.PING and (level == 0 or (level == 1 and inst != Instruction.READ)):
            return None
        return p.encode_status(dev.motor_id, dev.error_byte(code), data)

    def _read(self, dev: FakeDevice, address: int, length: int) -> tuple[int, bytes]:
        if length < 1 or address + length > ct.TABLE_SIZE:
            return p.AccessError.code, b""
        return 0, dev.read(address, length)

    def _unicast(self, dev: FakeDevice, inst: int, params: bytes) -> bytes | None:
        if inst == Instruction.PING:
            return self._ping_reply(dev)
        if inst == Instruction.READ:
            if len(params) != 4:
                return self._status(dev, inst, p.DataLengthError.code)
            code, data = self._read(dev, _u16(params, 0), _u16(params, 2))
            return self._status(dev, inst, code, data)
        if inst in (Instruction.WRITE, Instruction.REG_WRITE):
            if len(params) < 3:
                return self._status(dev, inst, p.DataLengthError.code)
            address, data = _u16(params, 0), params[2:]
            code = dev.check_write(address, data)
            if code == 0:
                if inst == Instruction.WRITE:
                    dev.apply_write(address, data)
                else:
                    dev.registered = (address, data)
                    dev._set("registered_instruction", 1)
            return self._status(dev, inst, code)
        if inst == Instruction.ACTION:
            code = self._action(dev)
            return self._status(dev, inst, code)
        if inst == Instruction.REBOOT:
            frame = self._status(dev, inst)
            self._reboot(dev)
            return frame
        if inst == Instruction.FACTORY_RESET:
            if len(params) != 1 or params[0] not in (0x01, 0x02, 0xFF):
                return self._status(dev, inst, p.DataRangeError.code)
            if dev.torque_on:
                return self._status(dev, inst, p.AccessError.code)
            frame = self._status(dev, inst)
            dev.factory_reset(params[0])
            self._memory_reset = True
            return frame
        if inst == Instruction.CLEAR:
            if params != p.CLEAR_MAGIC:
                return self._status(dev, inst, p.DataRangeError.code)
            code = p.ResultFail.code if dev.get("moving") else 0
            if code == 0:
                self.link.send_event("clear_turns", self.devices.index(dev))
            return self._status(dev, inst, code)
        return self._status(dev, inst, p.InstructionError.code)

    def _ping_reply(self, dev: FakeDevice) -> bytes:
        data = dev.get("model_number").to_bytes(2, "little") + bytes((dev.get("firmware_version"),))
        return p.encode_status(dev.motor_id, dev.error_byte(), data)

    def _action(self, dev: FakeDevice) -> int:
        if dev.registered is None:
            return p.InstructionError.code
        address, data = dev.registered
        dev.registered = None
        dev._set("registered_instruction", 0)
        code = dev.check_write(address, data)
        if code == 0:
            dev.apply_write(address, data)
        return code

    def _reboot(self, dev: FakeDevice) -> None:
        dev.reboot()
        self._memory_reset = True
        self.link.send_event("reboot", self.devices.index(dev))

    def _broadcast(
        self, inst: int, params: bytes, devices: list[FakeDevice]
    ) -> list[tuple[FakeDevice, bytes]]:
        by_id = {d.motor_id: d for d in devices}
        if inst == Instruction.PING:
            return [(d, self._ping_reply(d)) for d in sorted(devices, key=lambda d: d.motor_id)]
        if inst in (Instruction.SYNC_READ, Instruction.FAST_SYNC_READ):
            if len(params) < 5:
                return []
            address, length = _u16(params, 0), _u16(params, 2)
            ids = list(params[4:])
            if inst == Instruction.SYNC_READ:
                out = []
                for i in ids:
                    if i in by_id:
                        code, data = self._read(by_id[i], address, length)
                        out.append((by_id[i], p.encode_status(i, by_id[i].error_byte(code), data)))
                return out
            return self._fast_read([(i, address, length) for i in ids], by_id)
        if inst in (Instruction.BULK_READ, Instruction.FAST_BULK_READ):
            if len(params) % 5 or not params:
                return []
            requests = [
                (params[k], _u16(params, k + 1), _u16(params, k + 3)) for k in range(0, len(params), 5)
            ]
            if inst == Instruction.BULK_READ:
                out = []
                for i, address, length in requests:
                    if i in by_id:
                        code, data = self._read(by_id[i], address, length)
                        out.append((by_id[i], p.encode_status(i, by_id[i].error_byte(code), data)))
                return out
            return self._fast_read(requests, by_id)
        if inst == Instruction.SYNC_WRITE:
            if len(params) < 4:
                return []
            address, length = _u16(params, 0), _u16(params, 2)
            chunk = params[4:]
            if length < 1 or len(chunk) % (length + 1):
                return []
            for k in range(0, len(chunk), length + 1):
                dev = by_id.get(chunk[k])
                data = chunk[k + 1 : k + 1 + length]
                if dev is not None and dev.check_write(address, data) == 0:
                    dev.apply_write(address, data)
            return []
        if inst == Instruction.BULK_WRITE:
            k = 0
            while k + 5 <= len(params):
                motor_id, address, length = params[k], _u16(params, k + 1), _u16(params, k + 3)
                data = params[k + 5 : k + 5 + length]
                dev = by_id.get(motor_id)
                if dev is not None and len(data) == length and dev.check_write(address, data) == 0:
                    dev.apply_write(address, data)
                k += 5 + length
            return []
        if inst in (Instruction.WRITE, Instruction.REG_WRITE):
            if len(params) >= 3:
                for dev in devices:
                    self._unicast(dev, inst, params)
            return []
        if inst == Instruction.ACTION:
            for dev in devices:
                self._action(dev)
            return []
        if inst == Instruction.REBOOT:
            for dev in devices:
                self._reboot(dev)
            return []
        return []

    def _fast_read(self, requests, by_id) -> list[tuple[FakeDevice, bytes]]:
        """One packet for all devices; it is as late as the last device's slot in the chain. A reply
        longer than a packet may be is never started (the devices cannot send it)."""
        if 1 + sum(4 + length for _, _, length in requests) > p.MAX_LENGTH:  # its LEN field
            return []
        blocks, last = [], None
        for i, address, length in requests:
            dev = by_id.get(i)
            if dev is None:
                return []  # a missing device breaks the chain: nobody completes the packet
            code, data = self._read(dev, address, length)
            blocks.append((i, dev.error_byte(code), data.ljust(length, b"\x00")))
            last = dev
        return [(last, p.encode_fast_status(blocks))]


def _u16(data: bytes, offset: int) -> int:
    return data[offset] | data[offset + 1] << 8
