"""The DYNAMIXEL XM430-W350's control table (ROBOTIS e-manual): model number 1020, the X-series
layout and units, Current Limit up to 1193 (3.2 A), Velocity Limit 200 by default."""

from archimede_driver import control_table as ct

TABLE = ct.x_series("XM430-W350", 1020, current_limit=1193, velocity_limit=200, min_voltage=60)
