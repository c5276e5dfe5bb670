"""95 % intervals of a drive fit that cover the truth: what the drive's parts, fitted apart, say.

Why not the chi^2 curvature (identify.intervals): a drive's residual is neither N independent
samples nor noise. Ten channels see the same slip, a position carries every earlier error, and
what is left after a fit is mostly the model's form: over an obstacle a wheel's climb moves with
the parameter so steeply that the obstacle's few seconds outweigh the rest of the drive and pull
the least chi^2 off the value the flat driving agrees on. The curvature there gives intervals a
few parts in 10^4 wide around a value that is off by a percent. Scaling it by an effective sample
count, or a block sandwich of the residual's scores about the fit (both tried on concealed
drives: the truth still several widths outside), cannot see that: they measure the spread about
the least chi^2, not how far apart the drive's parts put it.

What is done (a re-fit per block, from runs along each parameter):
  - each parameter walked over STENCIL (unit-cube steps either side of the fit, the others held),
    one re-simulation per point (the fit's own runs answer again from the runner's memory);
  - the fitted window cut into BLOCKS stretches of time, all channels together (channels that see
    the same slip are one observation, not ten); each block's chi^2 along the walk and where it
    is least (a parabola through its three lowest points): what that stretch alone fits;
  - blocks whose chi^2 does not move by the 95 % chi^2 point at their own dispersion say nothing
    about the parameter (standing still, say) and are left out;
  - the interval spans the fit and the blocks' median (where the fit and its parts disagree, the
    model's form is in doubt and both are kept), widened either side by the t quantile (blocks - 1
    degrees of freedom) of the blocks' standard error: their spread over the root of their count;
  - a block least at an end of the walk may be least anywhere beyond it: one such block counts at
    the end, more than one on a side take the interval to the range's bound there.
Blocks that agree (a right model, noise only) give about the fit's own precision; disagreeing
ones widen it by what they disagree by. A parameter with fewer than MIN_BLOCKS informative blocks
is not identifiable on this recording (its whole range).
"""

from __future__ import annotations

import math

import numpy as np

BLOCKS = 12  # stretches of the fitted window: about a second each on a drive of 10-20 s
STENCIL = (-0.16, -0.08, -0.03, 0.03, 0.08, 0.16)  # unit-cube steps from the fit, each side
MIN_BLOCKS = 3
CONFIDENCE = 0.95
CHI2_95 = 3.841  # the 95 % point of chi^2 with one degree of freedom


def block_chi2(comp, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(chi^2, samples) of a comparison's fitted samples per block of time, all channels together."""
    chi2 = np.zeros(edges.size - 1)
    n = np.zeros(edges.size - 1)
    for c in comp.setting.channels:
        m = comp.fitted_mask(c)
        t = comp.times[c][m]
        z2 = (comp.residuals[c][m] / comp.sigmas[c][m]) ** 2
        chi2 += np.histogram(t, edges, weights=z2)[0]
        n += np.histogram(t, edges)[0]
    return chi2, n


def least(us: np.ndarray, chi2: np.ndarray) -> float:
    """Where chi2(u) is least: the vertex of the parabola through the lowest point and its
    neighbours (the walk's end when the lowest is at an end)."""
    k = int(np.argmin(chi2))
    if k == 0 or k == us.size - 1:
        return float(us[k])
    a, b, _c = np.polyfit(us[k - 1 : k + 2], chi2[k - 1 : k + 2], 2)
    if a <= 0:
        return float(us[k])
    return float(min(max(-b / (2 * a), us[k - 1]), us[k + 1]))


def block_estimates(us: np.ndarray, chi2: np.ndarray, n: np.ndarray, centre: int) -> np.ndarray:
    """Each informative block's own least-chi^2 point along the walk (us ascending; chi2 and n are
    runs x blocks; `centre` the fit's row): at the walk's first or last point when least there."""
    out = []
    for b in range(chi2.shape[1]):
        col = chi2[:, b]
        dispersion = max(1.0, col[centre] / max(n[centre, b], 1.0))
        if n[centre, b] < 1 or col.max() - col.min() < CHI2_95 * dispersion:
            continue
        out.append(least(us, col))
    return np.array(out)


def span(u0: float, estimates: np.ndarray, walk=(0.0, 1.0)) -> tuple[float, float, dict] | None:
    """The interval in the unit cube (see the module docstring), or None with too few blocks;
    `walk` the walk's first and last points (estimates there are beyond it)."""
    from scipy.stats import t as student

    if estimates.size < MIN_BLOCKS:
        return None
    med = float(np.median(estimates))
    se = float(np.std(estimates, ddof=1)) / math.sqrt(estimates.size)
    q = float(student.ppf(0.5 + CONFIDENCE / 2, estimates.size - 1))
    lo, hi = min(u0, med) - q * se, max(u0, med) + q * se
    below, above = int(np.sum(estimates <= walk[0])), int(np.sum(estimates >= walk[1]))
    if below > 1:
        lo = 0.0
    if above > 1:
        hi = 1.0
    return lo, hi, {"median": med, "standard_error": se, "t_quantile": q, "blocks": int(estimates.size),
                    "beyond_walk": [below, above]}


def block_intervals(evaluator, candidate, result, phi: float = 1.0, *, blocks: int = BLOCKS) -> None:
    """The fitted parameters' 95 % intervals (see the module docstring) into `result.intervals`,
    whether each is identifiable here into `result.identifiable`, and what they rest on into
    `result.interval_basis`. `phi` (the decision's dispersion) is not used: the blocks' spread is
    the dispersion; it is taken so that identify.improve can call either kind."""
    centre = result.comparison
    if centre is None or not hasattr(centre, "times"):
        raise TypeError("block intervals need a drive comparison (drive_compare.DriveComparison)")
    setting = centre.setting
    end = setting.holdout_from if setting.holdout_from is not None else setting.end
    edges = np.linspace(setting.start, end, blocks + 1)
    params = candidate.parameters
    u0 = np.array([p.to_unit(result.values[p.name]) for p in params])
    c0, n0 = block_chi2(centre, edges)
    basis = {
        "method": f"re-fit per block: {blocks} blocks of the fitted window, all channels together, "
        "each parameter walked the others held; the fit to the blocks' median, widened by the t "
        "quantile of their standard error",
        "parameters": {},
    }
    for i, p in enumerate(params):
        rows = {float(u0[i]): (c0, n0, centre.chi2)}
        for du in STENCIL:
            u = min(max(u0[i] + du, 0.0), 1.0)
            if u in rows:
                continue
            point = u0.copy()
            point[i] = u
            tr, comp = evaluator.trial(candidate, candidate.values(point))
            if comp is not None:
                rows[u] = (*block_chi2(comp, edges), tr.chi2)
        us = np.array(sorted(rows))
        chi2 = np.array([rows[u][0] for u in us])
        n = np.array([rows[u][1] for u in us])
        ests = block_estimates(us, chi2, n, int(np.searchsorted(us, u0[i])))
        got = span(float(u0[i]), ests, (float(us[0]), float(us[-1])))
        basis["parameters"][p.name] = {
            "walk": [[p.from_unit(u), rows[u][2]] for u in us],
            "block_estimates": [p.from_unit(e) for e in ests],
            **({} if got is None else {k: v for k, v in got[2].items() if k != "median"}),
            **({} if got is None else {"median": p.from_unit(got[2]["median"])}),
        }
        if got is None:
            result.intervals[p.name] = (p.low, p.high)
            result.identifiable[p.name] = False
            continue
        lo_u, hi_u = got[0], got[1]
        lo, hi = p.from_unit(lo_u), p.from_unit(hi_u)
        result.intervals[p.name] = (lo, hi)
        value = result.values[p.name]
        result.identifiable[p.name] = (
            (lo_u > 0 or hi_u < 1) and (hi_u - lo_u) < 0.5 and (value == 0 or (hi - lo) < abs(value))
        )
    result.interval_basis = basis
