"""Makkar friction coefficient (paper eq. 8), synthesised from four engineering numbers.

mu(v) = g1 (tanh(g2 v) - tanh(g3 v)) + g4 tanh(g5 v) + g6 v

The paper gives mu_s, v_s, mu_k, v_k (rover.friction) and obtains g1..g6 by dual annealing; it does
not state the objective, so here it is, on the slip speed v >= 0 (mu is odd in v):

  J = ((mu(v_s) - mu_s) / mu_s)^2                       the stiction peak reaches mu_s ...
    + (v_s mu'(v_s) / mu_s)^2                           ... and peaks AT v_s (zero slope there)
    + ((mu(v_k) - mu_k) / mu_k)^2                       settled to mu_k at v_k ...
    + mean over v in V_settle of ((mu(v) - mu_k) / mu_k)^2   ... and stays there beyond
    + mean over v in V_rise of (max(0, mu(v) - mu_s) / mu_s)^2  never above mu_s before v_k
    + (max(0, v_s mu'(0) / mu_s - START_SLOPE_MAX) / START_SLOPE_MAX)^2  no needlessly steep start

with V_settle log-spaced from v_k to SETTLE_SPEED_MAX (well past any wheel slip the rover sees) and
V_rise log-spaced from v_s / 100 to v_k. All terms are relative, so J is dimensionless; the
speed-scaled gammas (g2, g3, g5 times v_s) are searched on a log scale, which keeps one search box
good for any v_s. The last term matters: without it the search is free to make mu jump to mu_k
within micrometres per second, which fits no better and makes the equations of motion stiff (the
friction slope at zero slip sets the wheel-spin eigenvalue); START_SLOPE_MAX allows a start up to
that many times the secant mu_s / v_s. The search is seeded, so a given input always yields the same gammas.

The result is cached on disk (a JSON per input set in $ARCHIMEDE_CACHE, else ~/.cache/archimede),
and the result for the rover description's default numbers is carried here in SHIPPED, so a fresh
machine needs no annealing for the default; a test checks SHIPPED against a fresh synthesis.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np

Gammas = tuple[float, float, float, float, float, float]

SEED = 20220301
SETTLE_SPEED_MAX = 2.0        # m/s: the settle band reaches the rover's top obstacle speed
OBJECTIVE_VERSION = 1         # bump when the objective changes: old cache entries then miss
MAX_ITERATIONS = 1000
START_SLOPE_MAX = 4.0         # mu'(0) at most this times mu_s / v_s

# (mu_static, mu_kinetic, v_static, v_kinetic) -> gammas, for rover.friction's default numbers,
# produced by makkar_gammas(..., use_cache=False) with OBJECTIVE_VERSION above.
SHIPPED: dict[tuple[float, float, float, float], Gammas] = {
    (0.3, 0.2, 0.00055, 0.002): (  # not-rover-data: the key of the shipped result, checked by a test
        0.8699403568771693, 2162.045092345494, 1513.9195388556068,
        0.1978347753139802, 2369.210567770283, 0.0020330625392759503),
}


def makkar_mu(v, gammas: Gammas):
    """Friction coefficient at slip speed v [m/s] (signed: odd in v); vectorised over v."""
    g1, g2, g3, g4, g5, g6 = gammas
    v = np.asarray(v, dtype=np.float64)
    return g1 * (np.tanh(g2 * v) - np.tanh(g3 * v)) + g4 * np.tanh(g5 * v) + g6 * v


def _makkar_slope(v, gammas: Gammas):
    g1, g2, g3, g4, g5, g6 = gammas
    return (g1 * (g2 / np.cosh(g2 * v) ** 2 - g3 / np.cosh(g3 * v) ** 2)
            + g4 * g5 / np.cosh(g5 * v) ** 2 + g6)


def _inputs(friction) -> tuple[float, float, float, float]:
    values = (friction.mu_static, friction.mu_kinetic, friction.v_static, friction.v_kinetic)
    mu_s, mu_k, v_s, v_k = (float(x) for x in values)
    if not (math.isfinite(mu_s) and math.isfinite(mu_k) and mu_s >= mu_k > 0.0):
        raise ValueError(f"friction.mu_kinetic: need 0 < mu_kinetic <= mu_static (or both 0 for no "
                         f"friction), got {mu_k}, {mu_s}")
    if not (math.isfinite(v_s) and math.isfinite(v_k) and 0.0 < v_s < v_k):
        raise ValueError(f"friction.v_kinetic: need 0 < v_static < v_kinetic, got {v_s}, {v_k}")
    return mu_s, mu_k, v_s, v_k


def _decode(x: np.ndarray, v_s: float, mu_k: float, v_k: float) -> Gammas:
    """Search vector -> gammas.

    x = [g1, log10(g2 v_s), log10(g2 / g3), g4, log10(g5 v_s), g6 v_k / mu_k]: searching the ratio
    g2 / g3 >= 1 keeps the Stribeck bump positive, as the paper's positive gammas imply.
    """
    return (float(x[0]), float(10 ** x[1] / v_s), float(10 ** (x[1] - x[2]) / v_s), float(x[3]),
            float(10 ** x[4] / v_s), float(x[5] * mu_k / v_k))


def objective(gammas: Gammas, mu_s: float, mu_k: float, v_s: float, v_k: float) -> float:
    """The synthesis objective J described in the module docstring (0 is a perfect fit)."""
    settle = np.geomspace(v_k, max(SETTLE_SPEED_MAX, 10 * v_k), 60)
    rise = np.geomspace(v_s / 100.0, v_k, 60)
    peak = (float(makkar_mu(v_s, gammas)) - mu_s) / mu_s
    slope = v_s * float(_makkar_slope(v_s, gammas)) / mu_s
    at_v_k = (float(makkar_mu(v_k, gammas)) - mu_k) / mu_k
    settled = np.mean(((makkar_mu(settle, gammas) - mu_k) / mu_k) ** 2)
    overshoot = np.mean((np.maximum(0.0, makkar_mu(rise, gammas) - mu_s) / mu_s) ** 2)
    start = max(0.0, v_s * float(_makkar_slope(0.0, gammas)) / mu_s - START_SLOPE_MAX) / START_SLOPE_MAX
    return start**2 + peak**2 + slope**2 + at_v_k**2 + float(settled) + float(overshoot)


def synthesise(mu_s: float, mu_k: float, v_s: float, v_k: float, seed: int = SEED) -> Gammas:
    """Run the seeded dual annealing (no cache); seconds of CPU."""
    from scipy.optimize import dual_annealing

    bounds = [(0.0, 20.0 * mu_s),      # g1: the Stribeck bump's amplitude
              (-1.0, 2.5), (0.0, 2.0),  # log10(g2 v_s), log10(g2 / g3)
              (0.0, 2.0 * mu_s),       # g4: the Coulomb level
              (-1.0, 2.5),             # log10(g5 v_s)
              (0.0, 0.1)]              # g6 v_k / mu_k: viscous share at v_k

    def cost(x: np.ndarray) -> float:
        return objective(_decode(x, v_s, mu_k, v_k), mu_s, mu_k, v_s, v_k)

    result = dual_annealing(cost, bounds, seed=seed, maxiter=MAX_ITERATIONS)
    return _decode(result.x, v_s, mu_k, v_k)


def cache_dir() -> Path:
    """$ARCHIMEDE_CACHE, else ~/.cache/archimede."""
    root = os.environ.get("ARCHIMEDE_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "archimede"


def _cache_path(inputs: tuple[float, float, float, float]) -> Path:
    key = json.dumps({"inputs": [repr(v) for v in inputs], "objective": OBJECTIVE_VERSION,
                      "seed": SEED, "iterations": MAX_ITERATIONS})
    return cache_dir() / "makkar" / f"{hashlib.sha256(key.encode()).hexdigest()[:16]}.json"


def makkar_gammas(friction, *, use_cache: bool = True) -> Gammas:
    """g1..g6 of eq. (8) for rover.friction (mu_static, mu_kinetic, v_static, v_kinetic).

    Looks in SHIPPED, then the disk cache, and only then anneals (and stores the result).
    mu_static = mu_kinetic = 0 means frictionless ground: all gammas zero.
    """
    if float(friction.mu_static) == 0.0 and float(friction.mu_kinetic) == 0.0:
        return (0.0,) * 6  # frictionless ground: nothing to synthesise
    inputs = _inputs(friction)
    if use_cache:
        if inputs in SHIPPED:
            return SHIPPED[inputs]
        path = _cache_path(inputs)
        try:
            stored = json.loads(path.read_text())
            if stored.get("inputs") == list(inputs) and len(stored.get("gammas", ())) == 6:
                return tuple(float(g) for g in stored["gammas"])
        except (OSError, ValueError, AttributeError):
            pass  # absent or unreadable cache entry: recompute and overwrite
    gammas = synthesise(*inputs)
    if use_cache:
        path = _cache_path(inputs)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(json.dumps({"inputs": list(inputs), "gammas": list(gammas),
                                   "objective": objective(gammas, *inputs)}))
        os.replace(tmp, path)
    return gammas
