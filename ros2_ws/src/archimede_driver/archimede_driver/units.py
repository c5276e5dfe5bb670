"""XM430-W350 register units and their SI equivalents.

Motor units live only inside the driver; every conversion to SI goes through these constants
(ROBOTIS e-manual, XM430-W350 control table).
"""

import math

TICKS_PER_REV = 4096
RAD_PER_TICK = 2.0 * math.pi / TICKS_PER_REV  # 0.088 deg
CENTRE_TICK = 2048  # position register value at the shaft's centre (0 rad)
RAD_S_PER_VELOCITY_UNIT = 0.229 * 2.0 * math.pi / 60.0  # 0.229 rpm
RAD_S2_PER_ACCEL_UNIT = 214.577 * 2.0 * math.pi / 3600.0  # 214.577 rev/min^2
AMP_PER_CURRENT_UNIT = 2.69e-3
DUTY_PER_PWM_UNIT = 1.0 / 885.0  # 885 = 100 % duty (0.113 % per unit)
VOLT_PER_VOLTAGE_UNIT = 0.1
SECONDS_PER_RETURN_DELAY_UNIT = 2e-6
SECONDS_PER_WATCHDOG_UNIT = 20e-3


def ticks_to_rad(ticks: float) -> float:
    return (ticks - CENTRE_TICK) * RAD_PER_TICK


def rad_to_ticks(angle: float) -> int:
    return int(round(angle / RAD_PER_TICK)) + CENTRE_TICK
