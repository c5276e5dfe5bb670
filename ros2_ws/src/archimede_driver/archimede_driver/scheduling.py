"""Real-time scheduling for the threads that keep the bus's timing, asked for by default.

Why by default: on a shared machine the two wake-ups of every bus cycle (the driver's on a reply,
the motors' side on a request) wait behind whatever else runs, and the cycle loses a tenth of the
wire (docs/driver.md, "Measured"). ros2_control's controller manager does the same for its update
loop: SCHED_FIFO at priority 50 unless configured otherwise, a warning and normal scheduling where
the machine refuses (no CAP_SYS_NICE and no RLIMIT_RTPRIO).

The fake bus stands for the motors' own processors, which the host's load never delays: its
responder asks for a priority above the driver's, and its motors' firmware loops (a free shaft
each, about a quarter of a CPU) one below. Measured at the shipped 100 Hz beside two CPU-bound
processes: with those loops at nice 5, 58-68 % of the readings came back with an unmoved Realtime
Tick, at nice 0 20-26 %; real motors never fall behind. A simulated rover's physics gets no
priority: it may need more than a CPU, and the simulated stack runs on its clock instead.

Threads the caller starts afterwards inherit the policy (the responder asks in its main thread,
before the thread that answers exists); none of these programs starts other processes. The
kernel's real-time throttling still leaves other work 5 % of each CPU.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

DRIVER_PRIORITY = 50  # ros2_control's default for its update thread
RESPONDER_PRIORITY = 60  # above the driver: a motor's reply never waits for its host
FIRMWARE_PRIORITY = 40  # the fake bus's motor loops: below both, never behind other programs
MAX_PRIORITY = 99  # SCHED_FIFO's range on Linux is 1..99; 0 means normal scheduling


@dataclass(frozen=True)
class Scheduling:
    """What the calling thread got, in words a log line can carry."""

    asked: int
    granted: bool
    detail: str


def check_priority(priority: object, what: str = "priority") -> int:
    """A SCHED_FIFO priority from 0 (normal scheduling) to 99, or a ValueError naming `what`."""
    if isinstance(priority, bool) or not isinstance(priority, int) or not 0 <= priority <= MAX_PRIORITY:
        raise ValueError(f"{what} must be a whole number from 0 (normal scheduling) to {MAX_PRIORITY}, "
                         f"got {priority!r}")
    return priority


def request_fifo(priority: int) -> Scheduling:
    """Put the calling thread under SCHED_FIFO at `priority`, or back to normal scheduling at 0.

    A refusal is not an error: the thread keeps normal scheduling and `detail` says why, for the
    caller to log as a warning."""
    priority = check_priority(priority)
    policy = getattr(os, "SCHED_FIFO", None)
    if policy is None or not hasattr(os, "sched_setscheduler"):
        return Scheduling(priority, False, "normal scheduling: this system has no SCHED_FIFO")
    if priority == 0:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))  # always allowed
        return Scheduling(0, False, "normal scheduling (no real-time priority asked for)")
    try:
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except OSError as err:
        return Scheduling(priority, False, f"normal scheduling: SCHED_FIFO priority {priority} refused "
                                           f"({err.strerror or err}; needs CAP_SYS_NICE or an rtprio limit)")
    return Scheduling(priority, True, f"SCHED_FIFO priority {priority}")
