"""Figures in the paper's style: Fig. 11 (pin heights, pitch and roll) and the Section 3.5 studies.

Every figure is drawn off-screen (matplotlib's Agg backend, no display needed) and written
atomically: to a temporary file beside the target, then renamed, so a run interrupted mid-write
never leaves a truncated PNG.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np


def _figure(rows: int, height: float):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, 1, figsize=(7.0, height), squeeze=False, constrained_layout=True)
    return plt, fig, axes[:, 0]


def _save(plt, fig, path: str | os.PathLike) -> Path:
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.tmp{os.getpid()}")
    try:
        fig.savefig(tmp, format="png", dpi=120)
        os.replace(tmp, target)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return target


def plot_run(path, t, channels: dict, *, title: str = "", reference=None,
             reference_label: str = "experiment", marker_offset: float | None = None) -> Path:
    """Fig. 11 style: heights of B_l, B_r, G [m] over time, then pitch and roll [deg].

    `channels` holds "Bl_z", "Br_z", "G_z", "pitch", "roll" (SI: m, rad) sampled at `t`;
    `reference` is an optional (t, z) pair for B_l, already on the simulation's clock;
    `marker_offset` [m] adds the simulated height of a filmed point that far below B_l.
    """
    plt, fig, (top, bottom) = _figure(2, 6.0)
    t = np.asarray(t)
    for key, label, style in (("Bl_z", r"$B_l$", "-"), ("Br_z", r"$B_r$", "--"), ("G_z", "G", ":")):
        top.plot(t, channels[key], style, label=label)
    if marker_offset is not None:
        top.plot(t, np.asarray(channels["Bl_z"]) - marker_offset, "-", color="0.55", linewidth=1.0,
                 label=rf"marker, {marker_offset * 1e3:.1f} mm below $B_l$")
    if reference is not None:
        ref_t, ref_z = (np.asarray(v) for v in reference)
        shown = (ref_t >= t[0]) & (ref_t <= t[-1])  # the reference only over the run's time span
        top.plot(ref_t[shown], ref_z[shown], "k.", markersize=3, label=f"$B_l$ {reference_label}")
    top.set_ylabel("vertical position [m]")
    top.legend(loc="best", fontsize="small")
    top.grid(True, alpha=0.3)
    if title:
        top.set_title(title)
    for key, label, style in (("pitch", "pitch", "-"), ("roll", "roll", "--")):
        bottom.plot(t, np.degrees(channels[key]), style, label=label)
    bottom.set_xlabel("time [s]")
    bottom.set_ylabel("angle [deg]")
    bottom.legend(loc="best", fontsize="small")
    bottom.grid(True, alpha=0.3)
    return _save(plt, fig, path)


def plot_grid_map(path, sharpness, damping, values, *, label: str, unit: str, scale: float = 1.0,
                  best: tuple[float, float] | None = None) -> Path:
    """Heat map of a per-run value over the (f, c_q) grid; values[i, j] at (f_i, c_j), NaN = failed."""
    plt, fig, (ax,) = _figure(1, 4.8)
    shown = np.asarray(values, dtype=np.float64) * scale
    mesh = ax.pcolormesh(np.arange(len(damping) + 1), np.arange(len(sharpness) + 1),
                         np.ma.masked_invalid(shown), shading="flat", cmap="viridis")
    ax.set_xticks(np.arange(len(damping)) + 0.5, [f"{c:.3g}" for c in damping])
    ax.set_yticks(np.arange(len(sharpness)) + 0.5, [f"{f:.3g}" for f in sharpness])
    finite = shown[np.isfinite(shown)]
    middle = 0.5 * (finite.min() + finite.max()) if finite.size else 0.0
    for i in range(shown.shape[0]):
        for j in range(shown.shape[1]):
            value = shown[i, j]
            text = "failed" if not math.isfinite(value) else f"{value:.3g}"
            colour = "k" if math.isfinite(value) and value > middle else "w"  # readable on viridis
            ax.text(j + 0.5, i + 0.5, text, ha="center", va="center", color=colour, fontsize="small")
    title = f"{label} [{unit}]"
    if best is not None:
        title += f"; best f = {best[0]:.3g}, c_q = {best[1]:.3g}"
    ax.set_title(title, fontsize="medium")
    ax.set_xlabel(r"S-structure damping $c_q$ [N m s/rad]")
    ax.set_ylabel("S-structure sharpness f [1]")
    fig.colorbar(mesh, ax=ax, label=f"{label} [{unit}]")
    return _save(plt, fig, path)


def plot_band(path, t, mean, std, *, samples=None, reference=None, title: str = "") -> Path:
    """The left-pin height under preload uncertainty: mean, 3-sigma envelope, optional samples."""
    plt, fig, (ax,) = _figure(1, 4.2)
    t, mean, std = (np.asarray(v) for v in (t, mean, std))
    if samples is not None:
        for k, z in enumerate(samples):
            ax.plot(t, z, color="0.7", linewidth=0.6, label="samples" if k == 0 else None)
    ax.fill_between(t, mean - 3 * std, mean + 3 * std, alpha=0.3, label=r"mean $\pm 3\sigma$")
    ax.plot(t, mean, label="mean")
    if reference is not None:
        ref_t, ref_z = (np.asarray(v) for v in reference)
        shown = (ref_t >= t[0]) & (ref_t <= t[-1])
        ax.plot(ref_t[shown], ref_z[shown], "k.", markersize=3, label="experiment")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"$B_l$ vertical position [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    if title:
        ax.set_title(title)
    return _save(plt, fig, path)
