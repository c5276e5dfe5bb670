"""Fidelity, part one: where a simulated drop and a real recording differ.

`locate` splits the recording into the phases of a drop (free fall, compression, rebound, settling,
rest), says how much of the squared difference each holds, and reads off the features a modeller
looks at first (falling speed before the impact, early braking, deflection, timing, rebound,
settling time, the free fall's apparent gravity), in words. Pure functions of arrays; which
physics is missing, and its fit, are in archimede_sim.identify.

What is compared: the recording from its impact on (compression, rebound, settling, rest), where
the candidates' physics acts. Before the impact only gravity acts on the rover, so a difference in
free fall is a property of the measurement (its time base, the camera's scale), not of the model:
`locate` reports it separately (the recording's apparent gravity), and no fit may chase it.
Why the time shift is fitted, and only a little: the recording's impact is detected from the
braking it shows, which a camera places only to within a frame. So the shift may move within one
frame interval of the impact alignment (9.1 ms for the prototype's 110 frames/s), for every run,
and is reported. A wider search would let the shift hide real timing errors of the model (a
compression that is too fast) instead of showing them. The vertical offset between the filmed
marker and the model's pin comes from the release heights (metrics.marker_offset).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from archimede_sim import metrics

SHIFT_GRID = 0.0005      # s: grid step of the shift search before its parabolic refinement
IMPACT_SPEED_WINDOW = 0.03  # s before the impact whose samples give the falling speed
EARLY_WINDOW = 0.04  # s after the impact over which the early braking is averaged
SETTLE_BAND = 0.002      # m: settled once within this of the rest height for good (or 5 % of the deflection)
REST_SHARE = 0.2         # the last 20 % of the window gives the rest height
EARLY_MISMATCH = 2.0  # m/s^2 apart in early braking (and half the recording's) gets a finding
IMPACT_SPEED_MISMATCH = 0.05  # 5 % apart at the impact gets a finding
FREE_FALL_MISMATCH = 0.02  # a recording whose free fall is 2 % off g gets a finding
PHASES = ("free fall", "compression", "rebound", "settling", "rest")

# A run: candidate setup -> (t, z) of the simulated point, on the simulation clock.
RunFunction = Callable[[object], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Phase:
    name: str
    start: float  # s, on the recording's own clock
    end: float


def drop_phases(t, z, gravity: float | None = None) -> list[Phase]:
    """The phases of a recorded drop, on its own clock: free fall to the impact (the first braking,
    metrics.touchdown_time), compression to the lowest point, rebound to the next peak, settling
    until it stays within SETTLE_BAND (or 5 % of the deflection) of its rest height, then rest."""
    t, z = np.asarray(t, dtype=float), np.asarray(z, dtype=float)
    touchdown = metrics.touchdown_time(t, z, gravity)
    lowest = int(np.argmin(z))
    rising = np.nonzero(np.diff(z[lowest:]) < 0)[0]
    peak = lowest + int(rising[0]) if rising.size else t.size - 1
    rest = float(np.median(z[t >= t[0] + (1 - REST_SHARE) * (t[-1] - t[0])]))
    band = max(SETTLE_BAND, 0.05 * (rest - z[lowest]))
    outside = np.nonzero(np.abs(z - rest) > band)[0]
    settle = int(outside[-1]) + 1 if outside.size else 0
    settle = min(max(settle, peak), t.size - 1)
    bounds = [t[0], touchdown, t[lowest], t[peak], t[settle], t[-1]]
    return [Phase(name, float(a), float(b))
            for name, a, b in zip(PHASES, bounds[:-1], bounds[1:], strict=True)]


def impact_speed(t, z, touchdown: float, guard: float, gravity: float | None = None) -> float:
    """Falling speed [m/s] `guard` s before the detected impact (the braking starts a little before
    it is detected), from the samples of the IMPACT_SPEED_WINDOW ending there (z + g t^2 / 2 is
    linear in free fall, its slope the speed at t = 0). Two series are compared at the same guard,
    the coarser one's sample interval: not extrapolated to the detected impact, whose lag differs
    between a stiff model and a soft prototype."""
    g = metrics.resolve_gravity(gravity)
    t, z = np.asarray(t, dtype=float), np.asarray(z, dtype=float)
    end = touchdown - guard
    m = (t >= end - IMPACT_SPEED_WINDOW) & (t <= end)
    if m.sum() < 2:
        raise ValueError(f"fewer than 2 samples in the {IMPACT_SPEED_WINDOW * 1e3:.0f} ms before the impact")
    slope = np.polyfit(t[m], z[m] + 0.5 * g * t[m] ** 2, 1)[0]
    return float(-(slope - g * end))


def drop_features(t, z, phases: list[Phase], guard: float, gravity: float | None = None) -> dict[str, float]:
    """What a modeller reads off a drop, on the series' own clock: the falling speed `guard` s before
    the impact, the mean deceleration [m/s^2] over the EARLY_WINDOW after it,
    deflection (rest minus lowest), time from impact to the lowest point, first rebound above rest,
    settling time after impact."""
    t, z = np.asarray(t, dtype=float), np.asarray(z, dtype=float)
    by = {p.name: p for p in phases}
    rest = float(np.median(z[t >= t[0] + (1 - REST_SHARE) * (t[-1] - t[0])]))
    lowest = int(np.argmin(z))
    after = z[lowest:]
    rising = np.nonzero(np.diff(after) < 0)[0]
    peak = float(after[int(rising[0])]) if rising.size else float(after.max())
    impact = by["compression"].start
    rate = np.gradient(z, t)
    early = (float(np.interp(impact + EARLY_WINDOW, t, rate)) - float(np.interp(impact, t, rate)))
    early /= EARLY_WINDOW
    return {"impact_speed": impact_speed(t, z, impact, guard, gravity),
            "early_deceleration": early,
            "rest_height": rest, "deflection": rest - float(z[lowest]),
            "impact_to_lowest": float(t[lowest]) - by["compression"].start,
            "rebound_above_rest": peak - rest,
            "settling_time": by["rest"].start - by["compression"].start}


@dataclass
class Comparison:
    """A simulated series against the recording over a window, with the fitted time shift."""

    t_ref: np.ndarray       # recording samples in the window, on the recording's clock
    z_ref: np.ndarray
    z_sim: np.ndarray       # the simulation at those samples (shifted clock)
    shift: float            # s added to the recording's clock to put it on the simulation's
    shift_impact: float     # the impact alignment's shift, for reference
    phases: list[Phase]
    t_series: np.ndarray | None = None  # the whole simulated series (simulation clock)
    z_series: np.ndarray | None = None
    holdout_from: float | None = None   # recording clock: samples from here on are held out of the cost

    @property
    def residual(self) -> np.ndarray:
        return self.z_sim - self.z_ref

    @property
    def fitted(self) -> np.ndarray:
        """The samples the cost uses: from the impact on (see the module docstring), up to the
        held-out part if there is one."""
        m = self.t_ref >= self.phases[1].start
        return m & (self.t_ref < self.holdout_from) if self.holdout_from is not None else m

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.residual[self.fitted] ** 2)))

    @property
    def holdout_rms(self) -> float | None:
        """RMS over the held-out samples, which no fit has seen (None without a held-out part)."""
        if self.holdout_from is None:
            return None
        m = self.t_ref >= self.holdout_from
        return float(np.sqrt(np.mean(self.residual[m] ** 2))) if m.any() else None

    def phase_errors(self) -> list[dict]:
        """Per phase: samples, RMS [m], share of the fitted squared difference (free fall: outside
        the fit, share against the same total), mean difference (sim - real)."""
        r = self.residual
        total = float(np.sum(r[self.fitted] ** 2)) or 1.0
        rows = []
        for p in self.phases:
            last = p.name == PHASES[-1]
            m = (self.t_ref >= p.start) & (self.t_ref <= p.end if last else self.t_ref < p.end)
            n = int(m.sum())
            rows.append({"phase": p.name, "start": p.start, "end": p.end, "samples": n,
                         "rms": float(np.sqrt(np.mean(r[m] ** 2))) if n else 0.0,
                         "share": float(np.sum(r[m] ** 2)) / total,
                         "mean_difference": float(np.mean(r[m])) if n else 0.0})
        return rows


def compare(t_sim, z_sim, t_ref, z_ref, *, window_end: float, phases: list[Phase] | None = None,
            gravity: float | None = None, holdout_from: float | None = None) -> Comparison:
    """The simulation against the recording on the recording's samples up to `window_end` of the
    simulation clock, the shift fitted within one recording frame of the impact alignment; with
    `holdout_from` (recording clock) the samples from there on stay out of the cost and the shift
    and are reported apart."""
    t_sim, z_sim = np.asarray(t_sim, dtype=float), np.asarray(z_sim, dtype=float)
    t_ref, z_ref = np.asarray(t_ref, dtype=float), np.asarray(z_ref, dtype=float)
    phases = phases if phases is not None else drop_phases(t_ref, z_ref, gravity)
    impact = metrics.touchdown_time(t_sim, z_sim, gravity) - phases[1].start

    def cost(shift: float) -> float:
        tt = t_ref + shift
        m = (tt >= t_sim[0]) & (tt <= min(window_end, t_sim[-1])) & (t_ref >= phases[1].start)
        if holdout_from is not None:
            m &= t_ref < holdout_from
        return float(np.mean((np.interp(tt[m], t_sim, z_sim) - z_ref[m]) ** 2)) if m.any() else math.inf

    frame = float(np.median(np.diff(t_ref)))
    grid = impact + np.arange(-frame, frame + 1e-12, SHIFT_GRID)
    costs = np.array([cost(s) for s in grid])
    k = int(np.argmin(costs))
    shift = float(grid[k])
    if 0 < k < grid.size - 1:  # parabola through the three best: sub-grid shift
        c0, c1, c2 = costs[k - 1], costs[k], costs[k + 1]
        denom = c0 - 2 * c1 + c2
        if denom > 0:
            shift += 0.5 * SHIFT_GRID * (c0 - c2) / denom
    tt = t_ref + shift
    m = (tt >= t_sim[0]) & (tt <= min(window_end, t_sim[-1]))
    return Comparison(t_ref[m], z_ref[m], np.interp(tt[m], t_sim, z_sim), shift, impact, phases, t_sim, z_sim,
                      holdout_from)


def drop_runner(*, attitude: str = "horizontal", authors_config: bool = False, duration: float = 1.0,
                solver: dict | None = None) -> RunFunction:
    """A run function for the Table 2 drop: a candidate's setup -> (t, left-pin height)."""
    from archimede_sim.scenarios import run_drop

    def run(setup):
        result = run_drop(attitude, authors_config=authors_config, duration=duration,
                          overrides=setup.overrides or None, extensions=setup.extensions,
                          extension_values=setup.extension_values, **(solver or {}))
        return result.t, result.channels["Bl_z"]

    return run


def apparent_gravity(t, z, phases: list[Phase]) -> float:
    """The acceleration [m/s^2] a free ballistic fit (a + b t - g t^2 / 2, g free) gives over the
    recording's free fall: the description's g if its clock and scale are right. Fitted on the
    first half of the free-fall samples, then over every later one that stays on that arc (within
    the braking tolerance): a recording whose clock is off is not cut short by the impact
    detection, which assumes the right g."""
    t, z = np.asarray(t, dtype=float), np.asarray(z, dtype=float)
    falling = np.nonzero((z <= z[0] - metrics.BRAKING_TOLERANCE) & (t <= phases[1].end))[0]
    falling = falling[falling <= np.argmin(z)]
    if falling.size < 8:
        raise ValueError(f"only {falling.size} samples from the release to the lowest point: too few "
                         "to fit the free fall's acceleration")

    def arc(idx):
        design = np.column_stack([np.ones(idx.size), t[idx], -0.5 * t[idx] ** 2])
        coef, *_ = np.linalg.lstsq(design, z[idx], rcond=None)
        return coef

    first = falling[: max(4, falling.size // 4)]
    a, b, g = arc(first)
    off = np.abs(z[falling] - (a + b * t[falling] - 0.5 * g * t[falling] ** 2)) > metrics.BRAKING_TOLERANCE
    stop = int(np.argmax(off)) if off.any() else falling.size
    return float(arc(falling[: max(stop, first.size)])[2])


@dataclass
class Location:
    comparison: Comparison
    phases: list[dict]
    features: dict[str, dict[str, float]]  # feature -> {"simulated", "recorded", "difference"}
    worst_phase: str
    findings: list[str]

    def as_dict(self) -> dict:
        return {"rms": self.comparison.rms, "shift": self.comparison.shift,
                "shift_impact": self.comparison.shift_impact, "phases": self.phases,
                "features": self.features, "worst_phase": self.worst_phase, "findings": self.findings}


def locate(t_sim, z_sim, t_ref, z_ref, *, window_end: float, gravity: float | None = None,
           holdout_from: float | None = None) -> Location:
    """Where the simulation and the recording differ, and how, in a modeller's words (the held-out
    part, if any, is left out of the shares: a fit must not be steered by it)."""
    comp = compare(t_sim, z_sim, t_ref, z_ref, window_end=window_end, gravity=gravity,
                   holdout_from=holdout_from)
    rows = comp.phase_errors()
    compared = [r for r in rows[1:] if holdout_from is None or r["start"] < holdout_from]
    worst = max(compared, key=lambda r: r["share"])  # free fall (and a held-out part) are outside
    t_ref, z_ref = np.asarray(t_ref, dtype=float), np.asarray(z_ref, dtype=float)
    ref_keep = t_ref <= window_end - comp.shift
    frame = float(np.median(np.diff(t_ref)))
    f_ref = drop_features(t_ref[ref_keep], z_ref[ref_keep], comp.phases, frame, gravity)
    sim_keep = np.asarray(t_sim) <= window_end
    ts, zs = np.asarray(t_sim)[sim_keep], np.asarray(z_sim)[sim_keep]
    f_sim = drop_features(ts, zs, drop_phases(ts, zs, gravity), frame, gravity)
    features = {k: {"simulated": f_sim[k], "recorded": f_ref[k], "difference": f_sim[k] - f_ref[k]}
                for k in f_ref}
    g = metrics.resolve_gravity(gravity)
    g_ref = apparent_gravity(t_ref, z_ref, comp.phases)
    features["free_fall_gravity"] = {"simulated": g, "recorded": g_ref, "difference": g - g_ref}
    end = min(worst["end"] + comp.shift, window_end)
    findings = [f"{worst['share'] * 100:.0f} % of the squared difference is in the {worst['phase']} "
                f"phase ({worst['start'] + comp.shift:.3f}-{end:.3f} s on the simulation clock, "
                f"RMS {worst['rms'] * 1e3:.1f} mm)"]
    findings += _findings(features, free_fall_rms=rows[0]["rms"])
    return Location(comp, rows, features, worst["phase"], findings)


def _findings(features: dict[str, dict[str, float]], free_fall_rms: float) -> list[str]:
    """The features' differences worth a sentence, each against its threshold."""
    out = []
    ff = features["free_fall_gravity"]
    g, g_ref = ff["simulated"], ff["recorded"]
    if abs(g_ref / g - 1.0) > FREE_FALL_MISMATCH:
        out.append(f"the recording's free fall is not ballistic at g: a free fit gives {g_ref:.2f} m/s^2 "
                   f"against {g:.2f} ({(g_ref / g - 1.0) * 100:+.0f} %), so its time base or scale is off "
                   f"there (the measurement, not the rover; free-fall RMS {free_fall_rms * 1e3:.1f} mm, "
                   "left out of every fit)")
    v = features["impact_speed"]
    if abs(v["difference"]) > IMPACT_SPEED_MISMATCH * v["simulated"]:
        energy = v["recorded"] ** 2 / v["simulated"] ** 2
        out.append(f"a frame before the impact the recording falls at {v['recorded']:.2f} m/s, the model "
                   f"at {v['simulated']:.2f} m/s ({energy * 100:.0f} % of the model's kinetic energy): the "
                   "drops start differently (the release mechanism, the initial conditions), or the "
                   "braking is detected later in one of them")
    e = features["early_deceleration"]
    if abs(e["difference"]) > max(EARLY_MISMATCH, 0.5 * abs(e["recorded"])):
        out.append(f"over the first {EARLY_WINDOW * 1e3:.0f} ms after the impact the model brakes at "
                   f"{e['simulated']:.1f} m/s^2 on average, the prototype at {e['recorded']:.1f}: "
                   + ("the prototype's pin keeps falling almost freely at first"
                      if e["recorded"] < e["simulated"] else "the prototype brakes harder at first"))
    d = features["deflection"]
    if abs(d["difference"]) > 0.1 * d["recorded"]:
        out.append(f"the model's impact deflection is {d['simulated'] * 1e3:.1f} mm against the "
                   f"prototype's {d['recorded'] * 1e3:.1f} mm: "
                   + ("too stiff at impact" if d["difference"] < 0 else "too soft at impact"))
    s = features["settling_time"]
    if s["simulated"] > 1.5 * s["recorded"] + 0.02:
        out.append(f"the model settles in {s['simulated']:.2f} s after impact against "
                   f"{s['recorded']:.2f} s: it loses energy too slowly after the impact")
    elif s["recorded"] > 1.5 * s["simulated"] + 0.02:
        out.append(f"the model settles in {s['simulated']:.2f} s after impact against "
                   f"{s['recorded']:.2f} s: it loses energy too fast")
    r = features["rebound_above_rest"]
    if abs(r["difference"]) > max(0.002, 0.3 * abs(r["recorded"])):
        out.append(f"its first rebound rises {r['simulated'] * 1e3:.1f} mm above rest against "
                   f"{r['recorded'] * 1e3:.1f} mm")
    return out


def indices(comp: Comparison, t_ref, z_ref, gravity: float | None = None) -> dict[str, float]:
    """The paper's drop indices (eq. 10, 11, RMS; impact-aligned) of a compared run's marker series."""
    return metrics.drop_indices(comp.t_series, comp.z_series, t_ref, z_ref, gravity=gravity).as_dict()
