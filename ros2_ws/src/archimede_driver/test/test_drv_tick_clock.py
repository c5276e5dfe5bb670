"""Readings stamped by the motor's own clock: exact spacing whatever the host's lateness."""

import random

import pytest

from archimede_driver.tick_clock import WRAP_S, TickClock


def test_late_arrivals_do_not_misspace_the_stamps():
    """Readings every 10 ms on the motor's clock, received 0.5-40 ms late at random: the stamps keep
    the motor's spacing (to its 1 ms tick) and sit at the least latency seen, not at arrival."""
    rng = random.Random(1)
    clock, stamps, start = TickClock(), [], 1000.0
    for k in range(400):
        taken = start + 0.01 * k
        arrived = taken + rng.choice([0.0005, 0.0005, 0.002, 0.015, 0.04])
        stamps.append(clock.stamp(round(taken * 1000) % 32768, arrived))
    gaps = [b - a for a, b in zip(stamps[100:], stamps[101:], strict=False)]
    assert all(gap == pytest.approx(0.01, abs=1.01e-3) for gap in gaps)
    assert all(abs(s - (start + 0.01 * k)) < 0.0016 for k, s in enumerate(stamps) if k >= 100)


def test_the_tick_wraps_every_32768_ms_without_a_jump():
    clock = TickClock()
    host = 50.0
    stamps = []
    for k in range(100):  # across a wrap of the tick
        tick_ms = (32_000 + 20 * k) % 32768
        stamps.append(clock.stamp(tick_ms, host + 0.02 * k + 0.001))
    gaps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    assert all(gap == pytest.approx(0.02, abs=1e-9) for gap in gaps)
    assert max(stamps) - min(stamps) < WRAP_S


def test_a_motor_that_restarted_is_followed_after_a_reset_not_jumped_by_a_turn():
    clock = TickClock()
    clock.stamp(20_000, 10.0)
    clock.stamp(20_010, 10.01)
    # A reboot: the tick starts again near 0; the host's clock has moved on by 0.5 s.
    after = clock.stamp(5, 10.5)
    assert after == pytest.approx(10.5, abs=0.05)
