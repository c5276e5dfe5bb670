"""The paper's Section 3.5 studies, spread over a Dask cluster.

(i)  RMS of the left bogie pin height against the real drop, over a grid of the S-structure
     sharpness f (s_structure.sharpness) and damping c_q (s_structure.damping), with each run's
     wall time (the paper's computation time t_c);
(ii) the preload uncertainty: many drops, each joint's preload m0 drawn from N(m0, sigma) of the
     rover description, giving the left pin's height band (mean and 3-sigma envelope).

Why Dask's distributed scheduler: the same code runs on a LocalCluster over this machine's cores
or, given a scheduler address, on a cluster of machines; each run is an independent task, so
nothing here manages processes. Each task is a plain function of plain data (below), and every
random draw comes from a generator seeded by (seed, sample index), so a study gives the same
numbers however its tasks are scheduled.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import os
import sys
from dataclasses import dataclass, field

import numpy as np

PRELOAD_JOINTS = ("tau_1", "tau_2")
# The default grids, as multiples of the description's f and c_q (Table 1's values at 1).
SWEEP_SHARPNESS_FACTORS = (0.01, 0.1, 1.0)
SWEEP_DAMPING_FACTORS = (0.1, 0.35, 1.0, 2.0)


@dataclass(frozen=True)
class RunSettings:
    """What every run of a study shares."""

    authors_config: bool = False
    duration: float = 1.0
    integrator: str | None = None  # None: the configuration's (scenarios.run_drop)
    rtol: float | None = None   # None: the integrator's default
    atol: float | None = None
    overrides: dict = field(default_factory=dict)
    step: float | None = None   # fixed-step integrators only; None = their default


# ------------------------------------------------------------------ tasks (run on the workers)

def _base_rover(settings: RunSettings):
    from archimede_description import load_rover, with_overrides

    return with_overrides(load_rover(), settings.overrides) if settings.overrides else load_rover()


def _drop(settings: RunSettings, extra: dict):
    from archimede_sim.studies.scenarios import run_drop

    step = {} if settings.step is None else {"step": settings.step}
    return run_drop("horizontal", authors_config=settings.authors_config,
                    overrides={**settings.overrides, **extra}, integrator=settings.integrator,
                    rtol=settings.rtol, atol=settings.atol, duration=settings.duration, **step)


def grid_point(sharpness: float, damping: float, settings: RunSettings, reference_t, reference_z) -> dict:
    """One (f, c_q) drop: its RMS against the reference (aligned by impact) and wall time."""
    from archimede_sim.studies.metrics import drop_indices

    row = {"sharpness": sharpness, "damping": damping}
    try:
        result = _drop(settings, {"s_structure.sharpness": sharpness, "s_structure.damping": damping})
        indices = drop_indices(result.t, result.channels["Bl_z"], reference_t, reference_z,
                               t_rest=min(1.0, settings.duration),
                               gravity=_base_rover(settings).ground.gravity)
    except Exception as exc:  # a failed run is a result of the study, reported in its cell
        return {**row, "ok": False, "error": f"{type(exc).__name__}: {exc}", "rms": math.nan,
                "wall_s": math.nan}
    return {**row, "ok": True, "rms": indices.rms, "wall_s": float(result.wall_s),
            "at_rest_error": indices.at_rest_error, "deflection_error": indices.deflection_error}


def preload_draw(rover, seed: int, index: int) -> dict[str, float]:
    """The overrides of one sample: every joint's m0 from N(m0, sigma), seeded by (seed, index)."""
    from archimede_description.names import WHEELS

    rng = np.random.default_rng([seed, index])
    draws = {}
    for wheel in WHEELS:
        for joint in PRELOAD_JOINTS:
            p = getattr(rover.s_structure.preload[wheel], joint)
            draws[f"s_structure.preload.{wheel}.{joint}.m0"] = float(max(rng.normal(p.m0, p.sigma),
                                                                         1e-3 * p.m0))
    return draws


def preload_sample(index: int, seed: int, settings: RunSettings, t_common) -> dict:
    """One drop with drawn preloads; the left pin height resampled on the common time base."""
    draws = preload_draw(_base_rover(settings), seed, index)
    try:
        result = _drop(settings, draws)
    except Exception as exc:  # reported, left out of the band
        return {"index": index, "ok": False, "error": f"{type(exc).__name__}: {exc}", "draws": draws}
    z = np.interp(t_common, result.t, result.channels["Bl_z"])
    return {"index": index, "ok": True, "draws": draws, "Bl_z": z, "wall_s": float(result.wall_s)}


# ------------------------------------------------------------------ the cluster

class SchedulerError(OSError):
    """The scheduler given by address cannot be reached."""


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None, connect_timeout: float = 10.0):
    """A distributed Client: to `scheduler` if given, else a LocalCluster of `workers` processes."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout=connect_timeout)
        except (OSError, ValueError, TypeError) as exc:
            raise SchedulerError(f"cannot connect to {scheduler!r}: {exc}") from None
        with client:
            yield client
        return
    n = workers or os.cpu_count() or 1
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        yield client


def _gather(client, futures, description: str, progress: bool) -> list:
    from distributed import as_completed
    from tqdm import tqdm

    results = {}
    with tqdm(total=len(futures), desc=description, unit="run", disable=not progress, file=sys.stderr) as bar:
        for future in as_completed(futures):
            results[future.key] = future.result()
            bar.update(1)
    return [results[f.key] for f in futures]


# ------------------------------------------------------------------ the studies

@dataclass(frozen=True)
class GridResult:
    sharpness: tuple[float, ...]
    damping: tuple[float, ...]
    rms: np.ndarray       # (len(sharpness), len(damping)) [m], NaN where a run failed
    wall_s: np.ndarray    # same shape [s]
    rows: list

    @property
    def best(self) -> tuple[float, float] | None:
        if not np.any(np.isfinite(self.rms)):
            return None
        i, j = np.unravel_index(np.nanargmin(self.rms), self.rms.shape)
        return self.sharpness[i], self.damping[j]

    def as_dict(self) -> dict:
        best = self.best
        return {"sharpness": list(self.sharpness), "damping": list(self.damping),
                "rms_m": _nan_to_none(self.rms), "wall_s": _nan_to_none(self.wall_s),
                "best": None if best is None else {"sharpness": best[0], "damping": best[1],
                                                   "rms_m": float(np.nanmin(self.rms))},
                "runs": [{k: _scalar(v) for k, v in row.items()} for row in self.rows]}


def grid_study(client, sharpness, damping, reference, settings: RunSettings,
               progress: bool = True) -> GridResult:
    """RMS against `reference` (a reference.ReferenceSeries) at every (f, c_q) of the grid."""
    sharpness, damping = tuple(map(float, sharpness)), tuple(map(float, damping))
    ref_t, ref_z = client.scatter([reference.t, reference.z], broadcast=True)
    futures = [client.submit(grid_point, f, c, settings, ref_t, ref_z, pure=False)
               for f, c in itertools.product(sharpness, damping)]
    rows = _gather(client, futures, "f x c_q grid", progress)
    shape = (len(sharpness), len(damping))
    rms = np.array([r["rms"] for r in rows], dtype=np.float64).reshape(shape)
    wall = np.array([r["wall_s"] for r in rows], dtype=np.float64).reshape(shape)
    return GridResult(sharpness, damping, rms, wall, rows)


@dataclass(frozen=True)
class BandResult:
    t: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    samples: np.ndarray   # (n_ok, len(t))
    rows: list
    seed: int

    def as_dict(self) -> dict:
        return {"seed": self.seed, "samples": len(self.rows), "ok": int(self.samples.shape[0]),
                "t": self.t.tolist(), "mean_m": self.mean.tolist(), "std_m": self.std.tolist(),
                "lower_3sigma_m": (self.mean - 3 * self.std).tolist(),
                "upper_3sigma_m": (self.mean + 3 * self.std).tolist(),
                "max_std_m": float(np.max(self.std)) if self.std.size else None,
                "runs": [{"index": r["index"], "ok": r["ok"], "draws": r["draws"],
                          **({"error": r["error"]} if not r["ok"] else {"wall_s": r["wall_s"]})}
                         for r in self.rows]}


def preload_study(client, n_samples: int, seed: int, settings: RunSettings, n_times: int = 501,
                  progress: bool = True) -> BandResult:
    """`n_samples` drops with drawn preloads; the left-pin band on a common time base."""
    t = np.linspace(0.0, settings.duration, n_times)
    futures = [client.submit(preload_sample, k, seed, settings, t, pure=False) for k in range(n_samples)]
    rows = _gather(client, futures, "preload samples", progress)
    ok = [r["Bl_z"] for r in rows if r["ok"]]
    samples = np.array(ok) if ok else np.empty((0, t.size))
    mean = samples.mean(axis=0) if ok else np.full(t.size, np.nan)
    std = samples.std(axis=0, ddof=1) if len(ok) > 1 else np.zeros(t.size)
    return BandResult(t, mean, std, samples, rows, seed)


def _scalar(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.generic):
        return _scalar(value.item())
    return value


def _nan_to_none(array: np.ndarray) -> list:
    return [[None if not math.isfinite(v) else float(v) for v in row] for row in array]
