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


_SEGMENT_COLOURS = {"straight": "#e8f1fa", "turning": "#fbeee0", "in place": "#eaf6e8", "stopped": "#f4f4f4",
                    "obstacle": "#f7e1e6"}


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.tmp{os.getpid()}")
    try:
        fig.savefig(tmp, format="png", dpi=110)
        os.replace(tmp, target)
    finally:
        plt.close(fig)
    return target


def plot_drive(path: Path, comparisons: list[tuple[str, object]], *, title: str = "") -> Path:
    """A drive against its re-simulation(s): the path seen from above, then heading, wheel speeds,
    steering, drive effort and yaw rate over time, the segments shaded (a panel is left out when
    neither side has its channel)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = comparisons[0][1]
    s = first.setting
    d = s.drive
    joints = "joint_states"
    panels = [("heading [rad]", [("ground_truth", "yaw"), ("odom", "yaw")]),
              ("wheel speed [rad/s]", [(joints, "wheel_fl.velocity"), (joints, "wheel_fr.velocity")]),
              ("steer angle [rad]", [(joints, "steer_fl.position"), (joints, "steer_rr.position")]),
              ("drive effort [N m]", [(joints, "wheel_fl.effort"), (joints, "wheel_rr.effort")]),
              ("yaw rate [rad/s]", [("imu", "wz"), ("ground_truth", "wz")])]

    def have(group, field, source):
        series = source.get(group) if isinstance(source, dict) else getattr(source, group)
        return series if series is not None and field in series.values and len(series) else None

    panels = [(label, [(g, f) for g, f in fields if have(g, f, d) is not None]) for label, fields in panels]
    panels = [(label, fields[:2]) for label, fields in panels if fields]
    height = 2.3 * (1 + len(panels)) + 1.0  # not-rover-data: inches
    fig, axes = plt.subplots(1 + len(panels), 1, figsize=(8.0, height), squeeze=False,
                             constrained_layout=True)
    axes = axes[:, 0]
    path_group = "ground_truth" if have("ground_truth", "x", d) is not None else "odom"
    rec = have(path_group, "x", d)
    if rec is not None:
        axes[0].plot(rec.values["x"], rec.values["y"], "k.", markersize=2, label=f"recorded {path_group}")
        for label, comp in comparisons:
            sim = have(path_group, "x", comp.raw)
            if sim is not None:
                axes[0].plot(sim.values["x"], sim.values["y"], "-", linewidth=1.2, label=label)
        axes[0].set_xlabel("x [m]")
        axes[0].set_ylabel("y [m]")
        axes[0].set_aspect("equal", adjustable="datalim")
        axes[0].legend(loc="best", fontsize="x-small")
        axes[0].grid(True, alpha=0.3)
    if title:
        axes[0].set_title(title)
    for ax, (label, fields) in zip(axes[1:], panels, strict=True):
        for seg in s.segments:
            ax.axvspan(seg.start, seg.end, color=_SEGMENT_COLOURS.get(seg.kind, "0.95"), zorder=0)
        for style, (group, field) in zip(("-", "--"), fields, strict=False):
            r = have(group, field, d)
            ax.plot(r.t, r.values[field], "k" + style, linewidth=0.8, label=f"recorded {group} {field}")
            for k, (name, comp) in enumerate(comparisons):
                sim = have(group, field, comp.raw)
                if sim is not None:
                    ax.plot(sim.t, sim.values[field], style, color=f"C{k}", linewidth=1.0,
                            label=f"{name} {group} {field}")
        ax.set_ylabel(label)
        ax.set_xlim(s.start, s.end)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="xx-small", ncol=2)
    if panels:
        axes[-1].set_xlabel("time on the stack's clock [s]; shaded: " + ", ".join(
            sorted({seg.kind for seg in s.segments})))
    return _save(fig, path)
