"""The paper's comparison indices (Section 3.4) and the time alignment they need.

- deflection error, eq. (10): eps_d = (z_r - z_min) / (z_r,ref - z_min,ref) - 1, with z_min the
  minimum of the left bogie pin height and z_r its value at t = 1 s;
- at-rest error, eq. (11): eps_r = z_r / z_r,ref - 1;
- RMS of the difference of two time series on a common time base.

The reference (a camera track) and a simulation start their clocks at different moments (the
camera's near the release, the simulation's at the release pose), so the series are aligned by
the impact: `touchdown_time` finds in each the first braking from free fall, and the reference is
shifted so both touchdowns coincide. "t = 1 s" in eq. (10) is then read on the simulation's clock.

The camera tracks a marker "in close proximity to B_l", not B_l itself. `marker_offset` estimates how
far below the model's B_l that marker sits from the one phase where the rover is a rigid body
hanging still, before the release: the model's pin height at release against the release height
of the reference's free-fall arc. Only the at-rest index depends on it (the deflection is a
difference); `drop_indices(..., marker_offset=...)` reports the indices of the marker.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

FREE_FALL_FIT_SHARE = 0.2   # the first 20 % of the drop (start to minimum) is surely free fall
BRAKING_TOLERANCE = 5e-4    # m: the series must rise this far above the ballistic curve
PAPER_HORIZONTAL_DROP = {"at_rest_error": 0.007, "deflection_error": 0.126}  # Table 3, SA model


def resolve_gravity(gravity: float | None) -> float:
    """The given g, else the rover description's (the value the simulation used)."""
    if gravity is not None:
        return float(gravity)
    from archimede_description import load_rover

    return load_rover().ground.gravity


def touchdown_time(t, z, gravity: float | None = None, tolerance: float = BRAKING_TOLERANCE) -> float:
    """Time of the first braking from free fall in a falling height series z(t).

    Fits a ballistic arc z = a + b t - g t^2 / 2 (g given, else the description's) to the samples in the first
    FREE_FALL_FIT_SHARE of the drop (from the start to the lowest point), then returns the first
    time the series rises `tolerance` above that arc, interpolated between samples. The small
    fixed threshold delays the detection by about the same for any two similar drops, which is
    what the alignment needs.
    """
    gravity = resolve_gravity(gravity)
    t = np.asarray(t, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    try:
        a, b, fit, lowest = _ballistic_fit(t, z, gravity, tolerance)
    except ValueError as exc:
        raise ValueError(f"touchdown_time: {exc}") from None
    excess = z - (a + b * t - 0.5 * gravity * t**2)
    after = np.nonzero(excess[: lowest + 1] > tolerance)[0]
    after = after[after > fit[-1]]
    if after.size == 0:
        raise ValueError("touchdown_time: no braking found before the lowest point")
    k = int(after[0])
    e0, e1 = excess[k - 1], excess[k]
    return float(t[k - 1] + (tolerance - e0) / (e1 - e0) * (t[k] - t[k - 1]))


def _ballistic_fit(t, z, gravity: float, tolerance: float):
    """(a, b, fit indices, lowest index) of z = a + b t - g t^2 / 2 over the surely free-fall samples."""
    t = np.asarray(t, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    if t.shape != z.shape or t.ndim != 1 or t.size < 5:
        raise ValueError("t and z must be 1-D series of equal length, at least 5")
    lowest = int(np.argmin(z))
    drop = z[0] - z[lowest]
    if lowest == 0 or drop <= 2 * tolerance:
        raise ValueError("the series does not fall")
    # Samples still hanging before the release (within `tolerance` of the start) stay out of the fit.
    head = z[:lowest]
    fit = np.nonzero((head >= z[0] - FREE_FALL_FIT_SHARE * drop) & (head <= z[0] - tolerance))[0]
    if fit.size < 3:
        raise ValueError("too few samples in free fall to fit the ballistic arc")
    design = np.column_stack([np.ones(fit.size), t[fit]])
    (a, b), *_ = np.linalg.lstsq(design, z[fit] + 0.5 * gravity * t[fit] ** 2, rcond=None)
    return float(a), float(b), fit, lowest


def release_height(t, z, gravity: float | None = None, tolerance: float = BRAKING_TOLERANCE) -> float:
    """Height at which a falling series was released from rest: the apex of its fitted ballistic arc."""
    gravity = resolve_gravity(gravity)
    a, b, _, _ = _ballistic_fit(t, z, gravity, tolerance)
    return a + b * b / (2.0 * gravity)


def marker_offset(t_sim, z_sim, t_ref, z_ref, gravity: float | None = None) -> float:
    """How far [m] the tracked marker sits below the model's point, from the two release heights."""
    return release_height(t_sim, z_sim, gravity) - release_height(t_ref, z_ref, gravity)


def value_at(t, z, when: float) -> float:
    """z at time `when` by linear interpolation; fails if `when` is outside the series."""
    t = np.asarray(t, dtype=np.float64)
    if not t[0] - 1e-9 <= when <= t[-1] + 1e-9:
        raise ValueError(f"time {when} s is outside the series [{t[0]}, {t[-1]}] s")
    return float(np.interp(when, t, z))


def rms_error(t_a, a, t_b, b) -> float:
    """RMS of a - b over the overlap of both time bases, sampled at the union of their sample times."""
    t_a, a, t_b, b = (np.asarray(v, dtype=np.float64) for v in (t_a, a, t_b, b))
    lo, hi = max(t_a[0], t_b[0]), min(t_a[-1], t_b[-1])
    if hi <= lo:
        raise ValueError("rms_error: the two series do not overlap in time")
    common = np.union1d(t_a[(t_a >= lo) & (t_a <= hi)], t_b[(t_b >= lo) & (t_b <= hi)])
    return float(np.sqrt(np.mean((np.interp(common, t_a, a) - np.interp(common, t_b, b)) ** 2)))


def deflection(t, z, t_rest: float = 1.0) -> float:
    """z(t_rest) - min z: the impact deflection of eq. (10)."""
    return value_at(t, z, t_rest) - float(np.min(np.asarray(z)[np.asarray(t) <= t_rest + 1e-9]))


@dataclass(frozen=True)
class DropIndices:
    deflection_error: float      # eq. (10), 1
    at_rest_error: float         # eq. (11), 1
    rms: float                   # m, over the aligned overlap
    time_shift: float            # s, added to the reference clock
    deflection: float            # m, simulation
    deflection_reference: float  # m
    at_rest: float               # m, simulation z at t_rest
    at_rest_reference: float     # m
    touchdown: float             # s, simulation clock
    touchdown_reference: float   # s, reference's own clock
    marker_offset: float = 0.0   # m, subtracted from the simulated series before the indices

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def drop_indices(t_sim, z_sim, t_ref, z_ref, *, t_rest: float = 1.0, gravity: float | None = None,
                 marker_offset: float = 0.0) -> DropIndices:
    """The paper's drop-test indices of a simulated pin height against a reference, aligned by impact;
    with `marker_offset` those of a marker that far below the simulated point."""
    gravity = resolve_gravity(gravity)
    if not math.isfinite(marker_offset):
        raise ValueError(f"marker_offset must be finite, got {marker_offset}")
    t_sim = np.asarray(t_sim, dtype=np.float64)
    z_sim = np.asarray(z_sim, dtype=np.float64) - marker_offset
    t_ref = np.asarray(t_ref, dtype=np.float64)
    touchdown = touchdown_time(t_sim, z_sim, gravity)
    touchdown_ref = touchdown_time(t_ref, z_ref, gravity)
    shift = touchdown - touchdown_ref
    t_ref_aligned = t_ref + shift
    d_sim = deflection(t_sim, z_sim, t_rest)
    d_ref = deflection(t_ref_aligned, z_ref, t_rest)
    rest_sim = value_at(t_sim, z_sim, t_rest)
    rest_ref = value_at(t_ref_aligned, z_ref, t_rest)
    return DropIndices(
        deflection_error=d_sim / d_ref - 1.0,
        at_rest_error=rest_sim / rest_ref - 1.0,
        rms=rms_error(t_sim, z_sim, t_ref_aligned, z_ref),
        time_shift=shift, deflection=d_sim, deflection_reference=d_ref,
        at_rest=rest_sim, at_rest_reference=rest_ref,
        touchdown=touchdown, touchdown_reference=touchdown_ref, marker_offset=float(marker_offset))
