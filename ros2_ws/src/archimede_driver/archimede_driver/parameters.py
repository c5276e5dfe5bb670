"""The driver node's parameters (see `archimede_description.parameters`)."""

from __future__ import annotations

from archimede_description.parameters import Param, ParameterTable
from archimede_driver import control_table as ct
from archimede_driver.client import DEFAULT_MARGIN
from archimede_driver.scheduling import DRIVER_PRIORITY, MAX_PRIORITY
from archimede_driver.wheel_driver import COMMAND_TIMEOUT, POLICIES


def driver_parameters(rover) -> ParameterTable:
    return ParameterTable("driver", (
        Param("port", str, "/dev/ttyACM0", "serial port of the OpenCR (or a fake bus's link)"),
        Param("baudrate", int, int(rover.motors.baudrate), "bus baud rate [bit/s]",
              choices=tuple(sorted(ct.BAUD_RATES.values()))),
        Param("rate_hz", float, 100.0, "control cycles per second", bounds=(1.0, 1000.0)),
        Param("hardware_error_policy", str, "reboot", "after a motor's hardware error: reboot it (at most "
              "three times) or keep its torque off ('safe')", choices=POLICIES),
        Param("fast_sync_read", bool, True, "read all motors' state in one Fast Sync Read packet"),
        Param("reply_margin", float, DEFAULT_MARGIN, "seconds a reply may arrive after its wire time "
              "(USB round trip and host scheduling)", bounds=(1e-4, 1.0)),
        Param("command_timeout", float, COMMAND_TIMEOUT, "seconds without a wheel command before the "
              "wheels are stopped", bounds=(0.01, 10.0)),
        Param("thread_priority", int, DRIVER_PRIORITY, "SCHED_FIFO priority of the thread that runs the bus "
              "cycle, 0 for normal scheduling (refused without privileges: a warning, then normal)",
              bounds=(0, MAX_PRIORITY)),
    ))

