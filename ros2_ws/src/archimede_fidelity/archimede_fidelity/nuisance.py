"""The set-up's own numbers, fitted with every run: the release height and attitude.

Why: a release set up 1.5 mm high lands 1.3 % faster, which moves the pins by up to 0.5 mm after
the impact and the attitude by a milliradian, more than a camera's noise; a set-up estimated once
and held fixed reads that as physics (a stiffer leg, a heavier chassis) and sets a floor between
two drops with nothing changed. Re-running the simulation for every set-up of every candidate
would multiply the runs; instead the model's slopes d(channel)/d(initial value) are taken by two
runs either side of the set-up, and compare.compare fits the change within its prior in closed
form with the offsets. Linear is good here: 1.5 mm moves the impact by 1.4 ms, short against the
20 ms the legs take to brake, and the slopes of the model as it is serve every candidate near it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from archimede_fidelity.compare import Nuisance
from archimede_fidelity.recording import CHANNELS

STEPS = {"G_z": 1.0e-3, "pitch": 2.0e-3, "roll": 2.0e-3}  # either side of the set-up (m, rad)
GRID = 1.0e-3  # s: the slopes' time grid on the simulation clock

RunAt = Callable[[dict[str, float]], Callable]  # initial values -> run function (variant -> (t, raw))


def set_up_slopes(
    run_at: RunAt, initial: dict[str, dict], variant, channels: list[str], duration: float
) -> tuple[Nuisance, ...]:
    """One Nuisance per set-up number in `initial` (name -> {"value", "sigma"}, as
    diagnosis.initial_conditions gives it) that has a finite prior sigma: central differences of
    the `variant` run started STEPS either side."""
    values = {k: v["value"] for k, v in initial.items()}
    grid = np.arange(0.0, duration + 1e-9, GRID)
    out = []
    for name, entry in initial.items():
        sigma = float(entry["sigma"])
        if name not in STEPS or not np.isfinite(sigma) or sigma <= 0:
            continue
        h = STEPS[name]
        runs = []
        for sign in (1.0, -1.0):
            t, raw = run_at({**values, name: values[name] + sign * h})(variant)
            runs.append({c: np.interp(grid, t, raw[CHANNELS[c]]) for c in channels})
        slopes = {c: (runs[0][c] - runs[1][c]) / (2 * h) for c in channels}
        out.append(Nuisance(name, sigma, grid, slopes))
    return tuple(out)
