"""Shared pytest fixtures: an isolated DDS domain per test session, and the stack's paths."""

from __future__ import annotations

import os
import random
import time
from pathlib import Path

import pytest
from hypothesis import settings

# Property tests explore new random cases on every developer run; CI replays a fixed set, so a
# landing is never turned red by a case nobody has seen (found cases go in as regressions).
settings.register_profile("ci", derandomize=True, database=None)
if os.environ.get("CI"):
    settings.load_profile("ci")

ROOT = Path(__file__).resolve().parent


def _pick_domain() -> int:
    # Domains 1..101 keep Fast DDS' port arithmetic valid; pid-based so parallel sessions differ.
    return 1 + (os.getpid() + random.randrange(1000)) % 101


# Set for this process too, so in-process rclpy and child processes share one private domain.
os.environ["ROS_DOMAIN_ID"] = str(_pick_domain())
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)


@pytest.fixture(scope="session")
def ros_env() -> dict[str, str]:
    """Environment for child processes that speak DDS: this session's domain, loopback only."""
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    return env


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT


def _spin_until(executor, predicate, timeout: float, every=None, process=None) -> bool:
    """Spin an rclpy executor until predicate() holds, calling every() at 20 Hz meanwhile.

    Returns False on timeout. A node process that dies meanwhile fails the test with its output,
    instead of leaving the test to time out without saying why.
    """
    end, next_call = time.monotonic() + timeout, 0.0
    while time.monotonic() < end:
        if every is not None and time.monotonic() >= next_call:
            every()
            next_call = time.monotonic() + 0.05
        executor.spin_once(timeout_sec=0.01)
        if predicate():
            return True
        if process is not None:
            assert process.poll() is None, process.stdout.read()
    return False


@pytest.fixture(scope="session")
def spin_until():
    """`spin_until(executor, predicate, timeout, every=None, process=None) -> bool`."""
    return _spin_until
