"""Fixtures shared by the driver's tests."""

import subprocess
import sys
import time

import pytest


@pytest.fixture
def fakebus_link(tmp_path):
    """`archimede fakebus` started as a user starts it, in its own processes; yields its link.
    A responder thread inside the test process would wait for the interpreter behind whatever
    busy loop the test runs (the SDK's polling, the driver flat out)."""
    link = tmp_path / "opencr"
    bus = subprocess.Popen([sys.executable, "-m", "archimede_driver.fakebus_cli", "--link", str(link)],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 30
        while not link.exists() and bus.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert link.exists(), bus.stdout.read() if bus.poll() is not None else "no link in 30 s"
        yield link
    finally:
        bus.terminate()
        bus.wait(timeout=10)
