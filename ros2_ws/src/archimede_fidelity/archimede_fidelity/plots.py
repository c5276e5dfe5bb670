"""The fidelity figure: every recorded channel against the model before and after the rounds."""

from __future__ import annotations

import os
from pathlib import Path


def plot_diagnosis(path: Path, comparisons: list[tuple[str, object]], *, title: str = "") -> Path:
    """One panel per channel: the recording (dots) and each comparison's run (its shift and offset
    applied) on the recording's clock, phases shaded; below each, the run's difference."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = comparisons[0][1]
    setting = first.setting
    rec = setting.recording
    names = setting.channels
    fig, axes = plt.subplots(
        2 * len(names),
        1,
        figsize=(7.5, 2.6 * len(names) + 0.8),
        squeeze=False,
        constrained_layout=True,
        gridspec_kw={"height_ratios": [2, 1] * len(names)},
    )
    axes = axes[:, 0]
    for k, ch in enumerate(names):
        top, bottom = axes[2 * k], axes[2 * k + 1]
        m = first.masks[ch]
        t = rec.t[m]
        for j, p in enumerate(setting.phases):
            for ax in (top, bottom):
                ax.axvspan(p.start, p.end, color="0.9" if j % 2 else "0.97", zorder=0)
        top.plot(t, rec.channels[ch][m], "k.", markersize=2.5, label="recording")
        for label, comp in comparisons:
            z = rec.channels[ch][comp.masks[ch]] + comp.residuals[ch]
            top.plot(rec.t[comp.masks[ch]], z, "-", linewidth=1.1, label=label)
            bottom.plot(rec.t[comp.masks[ch]], comp.residuals[ch], "-", linewidth=0.9)
        unit = "m" if ch.endswith("_z") else "rad"
        top.set_ylabel(f"{ch} [{unit}]")
        bottom.set_ylabel("run - rec.")
        bottom.axhline(0.0, color="k", linewidth=0.5)
        for ax in (top, bottom):
            ax.grid(True, alpha=0.3)
        if k == 0:
            top.legend(loc="lower right", fontsize="x-small")
            if title:
                top.set_title(title)
    axes[-1].set_xlabel("time on the recording's clock [s]")
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.tmp{os.getpid()}")
    try:
        fig.savefig(tmp, format="png", dpi=110)
        os.replace(tmp, target)
    finally:
        plt.close(fig)
    return target


__all__ = ["plot_diagnosis"]
