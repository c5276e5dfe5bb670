"""Events found with thresholds tied to the recording's noise: the impact within a frame of the
truth at any noise the generator uses, a hang before the release moving nothing, and "not
ballistic" only when the free fall's interval excludes g."""

import numpy as np
import pytest

from archimede_fidelity.events import EventError, drop_phases, free_fall, noise_sigma

G = 9.81


def _drop(t, release=0.1, impact_after=0.15, rest=0.2, g=G):
    """Hanging, released at `release`, falling at g until the impact, then braking to rest like a
    damped spring (continuous in height and rate)."""
    z0 = rest + 0.5 * g * impact_after**2 + 0.0
    s = np.maximum(t - release, 0.0)
    fall = z0 - 0.5 * g * s**2
    ti = release + impact_after
    v = g * impact_after
    w, d = 2 * np.pi / 0.2, 8.0
    a = t - ti
    ring = rest - (v / w) * np.exp(-d * a) * np.sin(w * a)
    return np.where(t < ti, fall, ring), ti


@pytest.mark.parametrize("sigma", [0.0, 1e-4, 3e-4, 6e-4])
@pytest.mark.parametrize("rate", [110.0, 240.0])
def test_the_impact_is_found_within_about_a_frame_of_the_truth(sigma, rate):
    rng = np.random.default_rng(int(sigma * 1e5) + int(rate))
    frame = 1.0 / rate
    for _ in range(5):
        release = rng.uniform(0.05, 0.3)  # a random hang
        t = np.arange(0.0, 1.2, frame) + rng.uniform(0, frame)
        z, ti = _drop(t, release=release)
        z = z + rng.normal(0.0, sigma, t.size)
        ff = free_fall(t, z, G, noise_sigma(t, z))
        assert ff.release == pytest.approx(release, abs=frame / 2)
        # never more than a frame early (the old fixed 0.5 mm test fired 11-50 ms early at 0.3 mm
        # noise); late by at most two frames (the sample after the contact, or the next when the
        # contact falls just before a sample) plus the time this braking (33 m/s^2 off the fall) needs
        # to rise 5 sigma above the noise
        assert -frame - 1e-9 <= ff.impact - ti <= 2 * frame + np.sqrt(2 * 5 * sigma / 33.0) + 1e-9


def test_a_ballistic_fall_is_not_called_otherwise_and_a_slow_one_is():
    rng = np.random.default_rng(4)
    flagged = 0
    for _ in range(20):
        t = np.arange(0.0, 1.0, 1 / 120)
        z, _ = _drop(t)
        z = z + rng.normal(0.0, 3e-4, t.size)
        flagged += free_fall(t, z, G, noise_sigma(t, z)).excludes(G)
    assert flagged <= 2  # a 95 % interval: one in twenty by chance
    t = np.arange(0.0, 1.0, 1 / 240)
    z, _ = _drop(t, g=8.8)
    ff = free_fall(t, z + rng.normal(0.0, 1e-4, t.size), G, 1e-4)
    assert ff.excludes(G) and ff.gravity == pytest.approx(8.8, abs=0.3)


def test_noise_is_measured_from_the_recording_itself():
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 2.0, 1 / 240)
    z, _ = _drop(t)
    assert noise_sigma(t, z + rng.normal(0.0, 4e-4, t.size)) == pytest.approx(4e-4, rel=0.25)
    assert noise_sigma(t, z + rng.normal(0.0, 1e-4, t.size)) == pytest.approx(1e-4, rel=0.25)


def test_phases_follow_the_drop_and_a_recording_without_a_fall_is_refused():
    t = np.arange(0.0, 1.2, 1 / 110)
    z, ti = _drop(t)
    ff = free_fall(t, z, G, 1e-5)
    phases = drop_phases(t, z, ff.impact, 1e-5, start=ff.release)
    assert [p.name for p in phases] == ["free fall", "compression", "rebound", "settling", "rest"]
    assert phases[2].start == pytest.approx(t[np.argmin(z)])
    assert all(a.end == b.start for a, b in zip(phases, phases[1:], strict=False))
    with pytest.raises(EventError, match="no drop"):
        free_fall(t, 0.2 + 0 * t, G, 1e-4)
