"""The DYNAMIXEL XM540-W270's control table (ROBOTIS e-manual): model number 1120, the X-series
layout and units, Current Limit up to 2047 (5.5 A), Velocity Limit 128 by default, voltage limits
from 9.5 V, and the three external ports (mode in EEPROM, data in RAM)."""

from archimede_driver import control_table as ct

_EXTERNAL_PORTS = (
    *(ct.Register(f"external_port_mode_{n}", 55 + n, 1, ct.Area.EEPROM, True, 3, 0, 3) for n in (1, 2, 3)),
    *(ct.Register(f"external_port_data_{n}", 150 + 2 * n, 2, ct.Area.RAM, True, 0, 0, 65535)
      for n in (1, 2, 3)),
)
TABLE = ct.x_series("XM540-W270", 1120, current_limit=2047, velocity_limit=128, min_voltage=95,
                    extra=_EXTERNAL_PORTS)
