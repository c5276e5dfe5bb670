"""`./archimede sim drop|obstacle` as a user runs them: the files they write and what is in them."""

from __future__ import annotations

import csv
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SUMMARY_KEYS = {"wall_s", "sim_s", "real_time_factor", "integrator", "rtol", "atol"}
FIRST_COLUMNS = ["t", "Bl_z", "Br_z", "G_z", "pitch", "roll"]


def _sim(*args, timeout=300):
    env = {**os.environ, "ARCHIMEDE_SKIP_BOOTSTRAP": "1"}
    return subprocess.run([str(ROOT / "archimede"), "sim", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


def _pixels(path: Path, colour: str) -> int:
    """How many pixels of the PNG at path are drawn in `colour` (a matplotlib colour)."""
    from matplotlib.colors import to_rgb
    from matplotlib.image import imread

    image = imread(path)[..., :3]
    return int(np.count_nonzero(np.all(np.abs(image - to_rgb(colour)) < 0.02, axis=-1)))


def _read_outputs(out: Path):
    with (out / "timeseries.csv").open() as f:
        rows = list(csv.reader(f))
    header, table = rows[0], np.array(rows[1:], dtype=float)
    summary = json.loads((out / "summary.json").read_text())
    for colour in ("C0", "C1", "C2"):  # B_l, B_r, G (then pitch, roll) are drawn
        assert _pixels(out / "plot.png", colour) > 100, colour
    assert sorted(p.name for p in out.iterdir()) == ["plot.png", "summary.json", "timeseries.csv"]
    return header, table, summary


def _reference_copy() -> Path:
    from archimede_sim.studies.reference import default_reference

    path = default_reference()
    if path is None:
        pytest.fail("the package carries no copy of the drop-test experiment")
    return path


def test_drop_with_reference_writes_its_files_and_the_papers_indices(tmp_path):
    from archimede_sim.studies.metrics import drop_indices
    from archimede_sim.studies.reference import load_reference

    reference = _reference_copy()
    out = tmp_path / "drop"
    result = _sim("drop", "--attitude", "horizontal", "--authors-config", "--out", str(out),
                  "--reference", str(reference))
    assert result.returncode == 0, result.stderr
    header, table, summary = _read_outputs(out)
    assert header[:6] == FIRST_COLUMNS and len(header) == 6 + 46
    assert SUMMARY_KEYS <= summary.keys() and summary["authors_config"] is True
    assert summary["real_time_factor"] == pytest.approx(summary["sim_s"] / summary["wall_s"], rel=1e-6)
    assert table[-1, 0] == pytest.approx(1.0)
    # The indices in the summary are those of the written series against the reference.
    ref = load_reference(reference)
    again = drop_indices(table[:, 0], table[:, 1], ref.t, ref.z)
    for key in ("deflection_error", "at_rest_error", "rms"):
        assert summary["indices"][key] == pytest.approx(getattr(again, key), rel=1e-4, abs=1e-7)
    assert "at-rest error" in result.stdout


def _step_under_the_right_wheels(path: Path) -> Path:
    """A 3 cm, 20 degree ramp-and-plateau just ahead of the right front wheel, zero at the y edges."""
    dx, dy = 0.01, 0.01
    x = 0.40 + dx * np.arange(21)
    y = -0.41 + dy * np.arange(38)
    profile = np.clip((x - 0.42) * np.tan(np.radians(20)), 0.0, 0.03)
    heights = np.where(((y > -0.40) & (y < -0.05))[:, None], profile[None, :], 0.0)
    path.write_text(json.dumps({"type": "grid", "origin": [0.40, -0.41], "spacing": [dx, dy],
                                "heights": heights.round(6).tolist()}))
    return path


def test_obstacle_run_on_a_given_terrain_lifts_the_right_side(tmp_path):
    terrain = _step_under_the_right_wheels(tmp_path / "step.json")
    out = tmp_path / "obstacle"
    result = _sim("obstacle", "--speed", "0.34", "--duration", "0.8", "--terrain", str(terrain),
                  "--out", str(out))
    assert result.returncode == 0, result.stderr
    header, table, summary = _read_outputs(out)
    assert summary["speed"] == 0.34 and summary["terrain"] == str(terrain) and SUMMARY_KEYS <= summary.keys()
    assert "indices" not in summary
    x = table[:, header.index("x")]
    assert x[-1] - x[0] > 0.15                                  # it drove forward
    bl, br = table[:, header.index("Bl_z")], table[:, header.index("Br_z")]
    assert np.max(br - bl) - (br[0] - bl[0]) > 0.005            # the right wheels climbed the step


def test_fidelity_names_the_missing_physics_and_writes_its_report(tmp_path):
    """`sim fidelity` on the real drop (routed to archimede_fidelity) with two candidates and a
    small budget: it writes its report and figure, its verdict is one of the candidates with an
    interval, and the fitted model is no worse; run as a plain drop, it gives the report's indices."""
    out = tmp_path / "fid"
    result = _sim("fidelity", "--out", str(out), "--candidates", "preload_rate_softening,module_damping",
                  "--rounds", "1", "--budget", "6", "--quiet")
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in out.iterdir()) == ["fidelity.json", "fidelity.png"]
    assert _pixels(out / "fidelity.png", "C0") > 100  # a model's curve is drawn
    report = json.loads((out / "fidelity.json").read_text())
    (first,) = report["rounds"]
    assert report["named"] in ("preload_rate_softening", "module_damping")
    assert [p["phase"] for p in first["location"]["phases"]] == [
        "free fall", "compression", "rebound", "settling", "rest"]
    assert report["final"]["chi2"] <= report["baseline"]["chi2"]
    low, high = first["fit"]["intervals"][next(iter(first["fit"]["values"]))]
    assert low <= next(iter(first["fit"]["values"].values())) <= high
    assert "which:" in result.stdout and "with the fitted physics" in result.stdout
    drop = tmp_path / "drop"
    again = _sim("drop", "--fitted", str(out / "fidelity.json"), "--reference", str(_reference_copy()),
                 "--out", str(drop))
    assert again.returncode == 0, again.stderr
    summary = json.loads((drop / "summary.json").read_text())
    assert summary["fitted"] == report["final"]["model"]
    for key in ("deflection_error", "at_rest_error"):
        assert summary["indices_marker"][key] == pytest.approx(report["final"]["indices"][key], abs=1e-6)
