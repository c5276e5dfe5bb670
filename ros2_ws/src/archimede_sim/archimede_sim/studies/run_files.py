"""What a drop or obstacle run leaves in its folder, written whole or not at all.

  timeseries.csv  t, Bl_z, Br_z, G_z, pitch, roll, then every state by name (SI units)
  summary.json    wall_s, sim_s, real_time_factor, integrator, rtol, atol, the run's settings, the
                  solver's counts, and with a reference the paper's indices (eqs. 10, 11, RMS) and
                  the alignment
  plot.png        Fig. 11 style

Why apart from the command line: the fidelity tool and the benches write the same files for the
runs they make, and a reader of a run folder finds its format here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from archimede_description.outputs import write_json, write_text

CHANNELS = ("Bl_z", "Br_z", "G_z", "pitch", "roll")


def timeseries_csv(result) -> str:
    columns = ["t", *CHANNELS, *result.state_names]
    table = np.column_stack([result.t, *(result.channels[c] for c in CHANNELS), result.states])
    lines = [",".join(columns)]
    lines += [",".join(f"{v:.9g}" for v in row) for row in table]
    return "\n".join(lines) + "\n"


def run_summary(result, settings: dict) -> dict:
    return {"wall_s": float(result.wall_s), "sim_s": float(result.sim_s),
            "real_time_factor": float(result.real_time_factor), "integrator": result.integrator,
            "rtol": float(result.rtol), "atol": float(result.atol), **settings,
            "solver": dict(getattr(result, "info", {}) or {})}  # the runner's counts (steps, RHS calls)


def write_run(out: Path, result, settings: dict, *, title: str, reference=None,
              gravity: float | None = None) -> dict:
    """Write timeseries.csv, summary.json and plot.png for one run; returns the summary."""
    from archimede_sim.studies import metrics, plots

    summary = run_summary(result, settings)
    aligned = None
    if reference is not None:
        indices = metrics.drop_indices(result.t, result.channels["Bl_z"], reference.t, reference.z,
                                       gravity=gravity)
        offset = metrics.marker_offset(result.t, result.channels["Bl_z"], reference.t, reference.z, gravity)
        marker = metrics.drop_indices(result.t, result.channels["Bl_z"], reference.t, reference.z,
                                      gravity=gravity, marker_offset=offset)
        summary["reference"] = reference.source
        summary["indices"] = indices.as_dict()
        summary["indices_marker"] = marker.as_dict()  # the tracked marker, placed by the release heights
        summary["paper_indices"] = metrics.PAPER_HORIZONTAL_DROP
        aligned = (reference.t + indices.time_shift, reference.z)
    write_text(out / "timeseries.csv", timeseries_csv(result))
    plots.plot_run(out / "plot.png", result.t, result.channels, title=title, reference=aligned,
                   marker_offset=summary.get("indices_marker", {}).get("marker_offset"))
    write_json(out / "summary.json", summary)
    return summary
