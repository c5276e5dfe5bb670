"""Shared pytest fixtures: an isolated DDS domain per test session, and the stack's paths."""

from __future__ import annotations

import os
import random
from pathlib import Path

import pytest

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
