"""Real-time scheduling as the driver and the fake bus ask for it: granted, refused, or bad input."""

from __future__ import annotations

import subprocess
import sys

import pytest

from archimede_driver.scheduling import MAX_PRIORITY, check_priority, request_fifo


@pytest.mark.parametrize("bad", [-1, MAX_PRIORITY + 1, 10**400, 1.5, float("nan"), True, "50", None])
def test_a_priority_outside_0_to_99_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="thread_priority must be a whole number from 0"):
        check_priority(bad, "thread_priority")
    with pytest.raises(ValueError, match="priority"):
        request_fifo(bad)


def _in_child(code: str) -> str:
    """Run `code` in a fresh interpreter (scheduling changes stay out of the test process)."""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


ASK = """
import os
from archimede_driver.scheduling import request_fifo
{before}
got = request_fifo({priority})
fifo = os.sched_getscheduler(0) == os.SCHED_FIFO
print(got.granted, fifo, os.sched_getparam(0).sched_priority, '|', got.detail)
"""


def test_granted_means_the_kernel_has_the_thread_at_that_priority():
    out = _in_child(ASK.format(before="", priority=37))
    if out.startswith("False"):
        pytest.skip(f"this machine refuses SCHED_FIFO: {out}")
    assert out == "True True 37 | SCHED_FIFO priority 37"


def test_zero_puts_a_real_time_thread_back_to_normal_scheduling():
    before = "request_fifo(20)"
    out = _in_child(ASK.format(before=before, priority=0))
    assert out.startswith("False False 0 | normal scheduling"), out


def test_a_refusal_is_said_and_leaves_normal_scheduling():
    """Without the privilege (no CAP_SYS_NICE, rtprio limit 0) the kernel refuses: no exception,
    normal scheduling, and a reason the node can log."""
    before = ("import resource\n"
              "resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))\n"
              "if os.getuid() == 0:\n"
              "    os.setgid(65534); os.setuid(65534)  # root: become nobody, who has no CAP_SYS_NICE")
    out = _in_child(ASK.format(before=before, priority=50))
    assert out.startswith("False False 0 | normal scheduling: SCHED_FIFO priority 50 refused"), out
