"""The motors' control tables as data, and the one place raw register values become SI.

One table per motor model (xm430_w350.py, xm540_w270.py, each an X-series table with its own model
number, defaults and ranges); addresses, sizes, areas, access and defaults follow the ROBOTIS
e-manual (firmware 4x). `scale` is the SI value of one register unit; registers without a physical
unit have scale None.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from enum import Enum

from archimede_driver import units

TABLE_SIZE = 662  # bytes 0..661 (indirect data ends at 661)


class Area(Enum):
    EEPROM = "EEPROM"
    RAM = "RAM"


@dataclass(frozen=True)
class Register:
    name: str
    address: int
    size: int
    area: Area
    writable: bool
    default: int
    minimum: int
    maximum: int
    scale: float | None = None  # SI per raw unit
    signed: bool = False
    si_unit: str = ""
    zero: int = 0  # raw value of SI zero (positions: the shaft's centre, tick 2048)

    def encode(self, raw: int) -> bytes:
        return int(raw).to_bytes(self.size, "little", signed=self.signed)

    def decode(self, data: bytes) -> int:
        return int.from_bytes(data[: self.size], "little", signed=self.signed)

    def to_si(self, raw: int) -> float:
        if self.scale is None:
            raise TypeError(f"{self.name} has no SI unit")
        return (raw - self.zero) * self.scale

    def from_si(self, value: float) -> int:
        """Nearest raw value; a value outside the register's range is an error, never clipped."""
        if self.scale is None:
            raise TypeError(f"{self.name} has no SI unit")
        if not math.isfinite(value):
            raise ValueError(f"{self.name}: {value!r} is not a finite number")
        raw = int(round(value / self.scale)) + self.zero
        if not self.minimum <= raw <= self.maximum:
            raise ValueError(
                f"{self.name}: {value:g} {self.si_unit} is {raw} units, "
                f"outside {self.minimum}..{self.maximum}"
            )
        return raw


@dataclass(frozen=True)
class ControlTable:
    """One motor model's control table: its model number, its units and its registers (addresses,
    sizes, defaults, ranges). The X-series models here share every address and unit; their
    defaults and ranges (current limit, velocity limit, voltage limits) and extra registers differ."""

    model: str
    model_number: int
    firmware_version: int
    registers: dict[str, Register]

    def reg(self, name: str) -> Register:
        try:
            return self.registers[name]
        except KeyError:
            raise KeyError(f"no register named {name!r} in the {self.model} control table") from None

    def default_table(self) -> bytearray:
        """Control-table memory as a device leaves the factory."""
        mem = bytearray(TABLE_SIZE)
        for r in self.registers.values():
            mem[r.address : r.address + r.size] = r.encode(r.default)
        return mem

    @functools.lru_cache(maxsize=1024)  # noqa: B019 - a few tables, alive for the process
    def registers_in(self, address: int, length: int) -> tuple[Register, ...]:
        """Registers overlapping [address, address + length) (cached: a bus asks the same every cycle)."""
        end = address + length
        return tuple(r for r in self.registers.values() if r.address < end and address < r.address + r.size)

    def __hash__(self) -> int:
        return hash(self.model)


E, R = Area.EEPROM, Area.RAM
_RAD, _RADS, _AMP = units.RAD_PER_TICK, units.RAD_S_PER_VELOCITY_UNIT, units.AMP_PER_CURRENT_UNIT
# Indirect Address n (2 bytes, the control-table address whose byte Indirect Data n stands for):
# a read or write of Indirect Data n is one of that address. 1-28 then 29-56, two separate runs.
INDIRECT_RUNS = ((168, 224, 28), (578, 634, 28))  # (first address register, first data byte, count)
INDIRECT_DATA = {data + k: address + 2 * k for address, data, count in INDIRECT_RUNS for k in range(count)}


def x_series(model: str, model_number: int, *, current_limit: int, velocity_limit: int,
             min_voltage: int, extra: tuple[Register, ...] = (), firmware_version: int = 48) -> ControlTable:
    """An X-series control table (ROBOTIS e-manual, firmware 4x): the layout and units every model
    here shares, with the model's own Current Limit (default and top), Velocity Limit default, lowest
    voltage limit and extra registers."""
    table = [
        # name, address, size, area, writable, default, min, max, scale, signed, unit
        Register("model_number", 0, 2, E, False, model_number, 0, 65535),
        Register("model_information", 2, 4, E, False, 0, 0, 2**32 - 1),
        Register("firmware_version", 6, 1, E, False, firmware_version, 0, 255),
        Register("id", 7, 1, E, True, 1, 0, 252),
        Register("baud_rate", 8, 1, E, True, 1, 0, 7),
        Register("return_delay_time", 9, 1, E, True, 250, 0, 254, units.SECONDS_PER_RETURN_DELAY_UNIT,
                 si_unit="s"),
        Register("drive_mode", 10, 1, E, True, 0, 0, 13),
        Register("operating_mode", 11, 1, E, True, 3, 0, 16),
        Register("secondary_id", 12, 1, E, True, 255, 0, 255),
        Register("protocol_type", 13, 1, E, True, 2, 1, 2),
        Register("homing_offset", 20, 4, E, True, 0, -1044479, 1044479, _RAD, True, "rad"),
        Register("moving_threshold", 24, 4, E, True, 10, 0, 1023, _RADS, si_unit="rad/s"),
        Register("temperature_limit", 31, 1, E, True, 80, 0, 100, 1.0, si_unit="degC"),
        Register("max_voltage_limit", 32, 2, E, True, 160, min_voltage, 160, units.VOLT_PER_VOLTAGE_UNIT,
                 si_unit="V"),
        Register("min_voltage_limit", 34, 2, E, True, 95, min_voltage, 160, units.VOLT_PER_VOLTAGE_UNIT,
                 si_unit="V"),
        Register("pwm_limit", 36, 2, E, True, 885, 0, 885, units.DUTY_PER_PWM_UNIT),
        Register("current_limit", 38, 2, E, True, current_limit, 0, current_limit, _AMP, si_unit="A"),
        Register("velocity_limit", 44, 4, E, True, velocity_limit, 0, 1023, _RADS, si_unit="rad/s"),
        Register("max_position_limit", 48, 4, E, True, 4095, 0, 4095, _RAD, si_unit="rad",
                 zero=units.CENTRE_TICK),
        Register("min_position_limit", 52, 4, E, True, 0, 0, 4095, _RAD, si_unit="rad",
                 zero=units.CENTRE_TICK),
        Register("startup_configuration", 60, 1, E, True, 0, 0, 3),
        Register("shutdown", 63, 1, E, True, 0x34, 0, 255),
        Register("torque_enable", 64, 1, R, True, 0, 0, 1),
        Register("led", 65, 1, R, True, 0, 0, 1),
        Register("status_return_level", 68, 1, R, True, 2, 0, 2),
        Register("registered_instruction", 69, 1, R, False, 0, 0, 1),
        Register("hardware_error_status", 70, 1, R, False, 0, 0, 255),
        Register("velocity_i_gain", 76, 2, R, True, 1920, 0, 16383),
        Register("velocity_p_gain", 78, 2, R, True, 100, 0, 16383),
        Register("position_d_gain", 80, 2, R, True, 0, 0, 16383),
        Register("position_i_gain", 82, 2, R, True, 0, 0, 16383),
        Register("position_p_gain", 84, 2, R, True, 800, 0, 16383),
        Register("feedforward_2nd_gain", 88, 2, R, True, 0, 0, 16383),
        Register("feedforward_1st_gain", 90, 2, R, True, 0, 0, 16383),
        Register("bus_watchdog", 98, 1, R, True, 0, 0, 127, units.SECONDS_PER_WATCHDOG_UNIT, True, "s"),
        Register("goal_pwm", 100, 2, R, True, 885, -885, 885, units.DUTY_PER_PWM_UNIT, True),
        Register("goal_current", 102, 2, R, True, current_limit, -current_limit, current_limit, _AMP, True,
                 "A"),
        Register("goal_velocity", 104, 4, R, True, 0, -1023, 1023, _RADS, True, "rad/s"),
        Register("profile_acceleration", 108, 4, R, True, 0, 0, 32767, units.RAD_S2_PER_ACCEL_UNIT,
                 si_unit="rad/s^2"),
        Register("profile_velocity", 112, 4, R, True, 0, 0, 32767, _RADS, si_unit="rad/s"),
        Register("goal_position", 116, 4, R, True, 0, -1048575, 1048575, _RAD, True, "rad",
                 zero=units.CENTRE_TICK),
        Register("realtime_tick", 120, 2, R, False, 0, 0, 32767, 1e-3, si_unit="s"),
        Register("moving", 122, 1, R, False, 0, 0, 1),
        Register("moving_status", 123, 1, R, False, 0, 0, 255),
        Register("present_pwm", 124, 2, R, False, 0, -885, 885, units.DUTY_PER_PWM_UNIT, True),
        Register("present_current", 126, 2, R, False, 0, -32768, 32767, _AMP, True, "A"),
        Register("present_velocity", 128, 4, R, False, 0, -(2**31), 2**31 - 1, _RADS, True, "rad/s"),
        Register("present_position", 132, 4, R, False, 0, -(2**31), 2**31 - 1, _RAD, True, "rad",
                 zero=units.CENTRE_TICK),
        Register("velocity_trajectory", 136, 4, R, False, 0, -(2**31), 2**31 - 1, _RADS, True, "rad/s"),
        Register("position_trajectory", 140, 4, R, False, 0, -(2**31), 2**31 - 1, _RAD, True, "rad",
                 zero=units.CENTRE_TICK),
        Register("present_input_voltage", 144, 2, R, False, 120, 0, 65535, units.VOLT_PER_VOLTAGE_UNIT,
                 si_unit="V"),
        Register("present_temperature", 146, 1, R, False, 25, 0, 255, 1.0, si_unit="degC"),
        Register("backup_ready", 147, 1, R, False, 0, 0, 1),
        *extra,
    ]
    for first_address, first_data, count in INDIRECT_RUNS:
        for k in range(count):
            n = k + 1 + (0 if first_address == 168 else 28)
            table.append(Register(f"indirect_address_{n}", first_address + 2 * k, 2, R, True,
                                  first_data + k, 64, TABLE_SIZE - 1))
            table.append(Register(f"indirect_data_{n}", first_data + k, 1, R, True, 0, 0, 255))
    return ControlTable(model, model_number, firmware_version, {r.name: r for r in table})


def tables() -> dict[str, ControlTable]:
    """Every model's control table by model name (one module each)."""
    from archimede_driver import xm430_w350, xm540_w270

    return {t.model: t for t in (xm430_w350.TABLE, xm540_w270.TABLE)}


def table(model: str) -> ControlTable:
    """The control table of the model named `model` (the description's motors.models keys)."""
    known = tables()
    if model not in known:
        raise KeyError(f"no control table for motor model {model!r} (the driver knows {sorted(known)})")
    return known[model]


def model_name(model_number: int) -> str:
    """The name of the model a ping's model number stands for, or a description of an unknown one."""
    for t in tables().values():
        if t.model_number == model_number:
            return t.model
    return f"an unknown model (number {model_number})"


BAUD_RATES = {
    0: 9600,
    1: 57600,
    2: 115200,
    3: 1_000_000,
    4: 2_000_000,
    5: 3_000_000,
    6: 4_000_000,
    7: 4_500_000,
}


# The layout every X-series table shares (addresses, sizes, units): what the bus and the state read
# address by name. A model's defaults, ranges and model number are in its own table.
LAYOUT = x_series("X-series", 0, current_limit=1193, velocity_limit=200, min_voltage=60)
REGISTERS = LAYOUT.registers


def reg(name: str) -> Register:
    return LAYOUT.reg(name)


def baud_code(baudrate: int) -> int:
    for code, rate in BAUD_RATES.items():
        if rate == baudrate:
            return code
    raise ValueError(f"{baudrate} bit/s is not an X-series baud rate ({sorted(BAUD_RATES.values())})")


def registers_in(address: int, length: int) -> tuple[Register, ...]:
    """Registers of the shared layout overlapping [address, address + length)."""
    return LAYOUT.registers_in(address, length)
