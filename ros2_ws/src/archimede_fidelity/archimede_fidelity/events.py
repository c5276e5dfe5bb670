"""The events of a recorded drop, found with thresholds tied to the recording's own noise.

Why not fixed thresholds: a fixed 0.5 mm above a ballistic arc fitted to a few early samples
fires early on a noisy recording (0.3 mm noise crosses it by chance) and late on a clean one, and
a few noisy samples give any gravity one likes. Here:
  noise     each channel's sigma from its own samples: the scatter of second differences (which a
            smooth motion does not have) over the rest, and over the hang before the release when
            there is one; the larger is kept.
  release   the hang level and the release time fitted jointly with the free fall's arc at the
            scenario's g, z = h for t < tr and h - g (t - tr)^2 / 2 after: tr comes from the whole
            arc, not from the first sample that moved.
  impact    found by a test: the first of two consecutive samples more than IMPACT_SIGMAS
            standard deviations (noise and the arc's extrapolation) above the free fall's own arc
            (gravity free); then placed by a two-piece fit, the arc before and a short quadratic
            for the braking after, at the sample that leaves the least squared residual.
  gravity   the free fall fitted with g free, with its standard error: "not ballistic" only when
            the 95 % interval excludes the description's g.
Pure functions of arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

IMPACT_SIGMAS = 5.0  # braking must show this many sigma above the arc, twice in a row
MIN_NOISE = 1e-6  # m (or rad): a floor, for synthetic recordings without any noise
REST_SHARE = 0.25  # the last quarter of the recording is at rest
Z95 = 1.96


class EventError(ValueError):
    """The recording does not show a drop (no fall, no impact): says what was looked for."""


def noise_sigma(t, z, hang_until: float | None = None) -> float:
    """A channel's noise sigma: second differences of white noise have variance 6 sigma^2, a smooth
    motion sampled finely has almost none; median absolute deviation against outliers."""
    t, z = np.asarray(t, float), np.asarray(z, float)
    parts = [z[t >= t[0] + (1 - REST_SHARE) * (t[-1] - t[0])]]
    if hang_until is not None:
        parts.append(z[t < hang_until])
    sigmas = []
    for part in parts:
        if part.size >= 8:
            d2 = np.diff(part, 2)
            sigmas.append(1.4826 * float(np.median(np.abs(d2 - np.median(d2)))) / math.sqrt(6.0))
    return max(max(sigmas, default=0.0), MIN_NOISE)


@dataclass(frozen=True)
class FreeFall:
    release: float  # s, recording clock
    release_sigma: float
    hang_height: float  # m, the channel's height before the release
    impact: float  # s: the first braking sample
    impact_index: int
    gravity: float  # m/s^2 fitted freely over the free fall
    gravity_sigma: float
    samples: int  # in the free fall (after the release, before the impact)
    hang_samples: int

    def gravity_interval(self) -> tuple[float, float]:
        return (self.gravity - Z95 * self.gravity_sigma, self.gravity + Z95 * self.gravity_sigma)

    def excludes(self, g: float) -> bool:
        """The 95 % interval of the fitted gravity excludes g: only then is the fall not ballistic."""
        low, high = self.gravity_interval()
        return math.isfinite(self.gravity) and not low <= g <= high


def _arc_fit(t, z, g, grid):
    """Best (cost, tr, h) of z = h - g/2 max(t - tr, 0)^2 over release times `grid`, h by least squares."""
    best = (math.inf, 0.0, 0.0)
    for tr in grid:
        shape = -0.5 * g * np.maximum(t - tr, 0.0) ** 2
        h = float(np.mean(z - shape))
        cost = float(np.sum((z - shape - h) ** 2))
        if cost < best[0]:
            best = (cost, float(tr), h)
    return best


def _release(t, z, g, stop: int):
    """Release time and hang height from the samples before index `stop`, jointly with the arc."""
    ts, zs = t[:stop], z[:stop]
    frame = float(np.median(np.diff(t)))
    lo, hi = ts[0] - 0.5, ts[-1]
    coarse = np.arange(lo, hi, frame / 4)
    _, tr, _ = _arc_fit(ts, zs, g, coarse)
    fine = np.arange(tr - frame / 2, tr + frame / 2, frame / 200)
    return _arc_fit(ts, zs, g, fine)


def _quadratic(t, z, sigma, centre: float):
    """z = a + b (t - centre) + c (t - centre)^2 by least squares: coefficients, their covariance,
    the residual variance (never below the noise's). Centred: a recording's clock may start
    anywhere, and t, t^2 far from zero are nearly the same column."""
    x = t - centre
    design = np.column_stack([np.ones(t.size), x, x**2])
    coef, *_ = np.linalg.lstsq(design, z, rcond=None)
    resid = z - design @ coef
    s2 = max(float(resid @ resid) / max(t.size - 3, 1), sigma**2)
    return coef, s2 * np.linalg.inv(design.T @ design), s2


def free_fall(t, z, g: float, sigma: float) -> FreeFall:
    """Release and impact of a height channel (see the module docstring). The impact test uses the
    free fall's own arc (gravity free, so a recording whose clock or scale is off is not cut short)
    and its prediction interval: a sample brakes when it lies IMPACT_SIGMAS standard deviations of
    (noise + the arc's extrapolation) above it, twice in a row."""
    t, z = np.asarray(t, float), np.asarray(z, float)
    low = int(np.argmin(z))
    drop = float(np.max(z[: low + 1]) - z[low]) if low > 0 else 0.0
    if low < 4 or drop < max(20 * sigma, 5e-3):
        raise EventError(
            f"no drop: the channel falls {drop * 1e3:.1f} mm to its lowest point, at sample {low}"
        )
    top = float(np.max(z[: low + 1]))
    frame = float(np.median(np.diff(t)))
    # surely in free fall: everything until a third of the way down
    stop = max(int(np.nonzero(z[: low + 1] < top - drop / 3)[0][0]) + 1, 5)

    def first_braking(stop: int) -> int:
        """The first sample from `stop` on that, with the next, lies above the arc fitted on the
        samples before `stop` (low when none does)."""
        _, tr, _ = _release(t, z, g, stop)
        fall = np.nonzero((t > tr + frame / 2) & (np.arange(t.size) < stop))[0]
        if fall.size < 4:
            return low
        coef, cov, s2 = _quadratic(t[fall], z[fall], sigma, tr)
        ahead = np.arange(stop, low + 1)
        x = t[ahead] - tr
        design = np.column_stack([np.ones(ahead.size), x, x**2])
        spread = np.sqrt(s2 + np.einsum("ij,jk,ik->i", design, cov, design))
        above = z[ahead] - design @ coef > IMPACT_SIGMAS * spread
        hits = [i for i in range(ahead.size) if above[i] and (i + 1 >= ahead.size or above[i + 1])]
        return int(ahead[hits[0]]) if hits else low

    def sse(idx, centre):
        if idx.size < 4:
            return 0.0
        coef, _, _ = _quadratic(t[idx], z[idx], sigma, centre)
        x = t[idx] - centre
        r = z[idx] - (coef[0] + coef[1] * x + coef[2] * x * x)
        return float(r @ r)

    # The test from the sure part finds the braking, late by however far that arc's extrapolation
    # is uncertain; the impact is then placed where a two-piece fit (the arc before, a short
    # quadratic for the braking after) leaves the least squared residual, searched back from there.
    found = first_braking(stop)
    _, tr, _ = _release(t, z, g, stop)
    after = max(4, int(round(0.02 / frame)))
    best, impact = math.inf, found
    end = min(found + 3, t.size)  # every candidate's braking piece runs to the same sample
    for k in range(max(stop, found - after), found + 1):
        before = np.nonzero((t > tr + frame / 2) & (np.arange(t.size) < k))[0]
        braking = np.arange(k, max(end, k + 4))
        if before.size < 4 or braking.size < 4:
            continue
        cost = sse(before, tr) + sse(braking, float(t[k]))
        if cost < best:
            best, impact = cost, k
    _, tr, h = _release(t, z, g, impact)
    fall = np.nonzero((t > tr + frame / 2) & (np.arange(t.size) < impact))[0]
    hang = np.nonzero(t < tr - frame / 2)[0]
    # gravity from the fall less its last three samples before the impact: braking starts gently,
    # a little before it shows above the noise, and would read as a weaker gravity
    clean = fall[fall < max(stop, impact - 3)]
    if clean.size >= 4:
        coef, cov, _ = _quadratic(t[clean], z[clean], sigma, tr)
        g_fit, g_sig = float(-2 * coef[2]), float(2 * math.sqrt(cov[2, 2]))
    else:
        g_fit, g_sig = math.nan, math.inf
    # release-time uncertainty: the arc's slope at the fall's samples pins it (sigma / speed / sqrt n)
    speeds = g * np.maximum(t[fall] - tr, frame)
    tr_sig = float(sigma / math.sqrt(max(float(np.sum(speeds**2)), 1e-12))) if fall.size else frame
    return FreeFall(
        tr, max(tr_sig, 1e-5), h, float(t[impact]), int(impact), g_fit, g_sig, int(fall.size), int(hang.size)
    )


@dataclass(frozen=True)
class Phase:
    name: str
    start: float  # s, on the recording's clock
    end: float


PHASES = ("free fall", "compression", "rebound", "settling", "rest")


def drop_phases(t, z, impact: float, sigma: float, start: float | None = None) -> list[Phase]:
    """Free fall (from the release) to the impact, compression to the lowest point, rebound to the
    next peak, settling until it stays within max(4 sigma, 5 % of the deflection) of its rest
    height, then rest."""
    t, z = np.asarray(t, float), np.asarray(z, float)
    after = t >= impact
    lowest = int(np.argmin(np.where(after, z, np.inf)))
    rising = np.nonzero(np.diff(z[lowest:]) < -2 * sigma)[0]
    peak = lowest + int(rising[0]) if rising.size else t.size - 1
    rest = float(np.median(z[t >= t[0] + (1 - REST_SHARE) * (t[-1] - t[0])]))
    band = max(4 * sigma, 0.05 * (rest - z[lowest]), 1e-4)
    outside = np.nonzero((np.abs(z - rest) > band) & after)[0]
    settle = int(outside[-1]) + 1 if outside.size else lowest
    settle = min(max(settle, peak), t.size - 1)
    bounds = [t[0] if start is None else max(t[0], start), impact, t[lowest], t[peak], t[settle], t[-1]]
    return [Phase(n, float(a), float(b)) for n, a, b in zip(PHASES, bounds[:-1], bounds[1:], strict=True)]
