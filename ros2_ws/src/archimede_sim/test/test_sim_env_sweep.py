"""A tiny Section 3.5 study through a real Dask LocalCluster with two worker processes.

The grid's reference is itself a simulated drop at one grid point, so the study must find that
point with zero RMS; the preload band must come from distinct, reproducible draws.
"""

import numpy as np
import pytest

from archimede_description import load_rover
from archimede_sim.studies import sweep
from archimede_sim.studies.reference import ReferenceSeries
from archimede_sim.studies.scenarios import run_drop

DURATION = 0.35   # s: release, impact and the deepest dip
SHARPNESS = (1e3, 1e4)
DAMPING = (0.05, 0.14)


@pytest.fixture(scope="module")
def client():
    with sweep.dask_client(workers=2) as c:
        yield c


def test_grid_finds_the_parameters_that_made_the_reference(client):
    truth = {"s_structure.sharpness": SHARPNESS[1], "s_structure.damping": DAMPING[0]}
    made = run_drop("horizontal", overrides=truth, duration=DURATION + 0.05)  # covers the aligned span
    reference = ReferenceSeries(np.asarray(made.t), np.asarray(made.channels["Bl_z"]), "simulated")
    settings = sweep.RunSettings(duration=DURATION)
    grid = sweep.grid_study(client, SHARPNESS, DAMPING, reference, settings, progress=False)
    assert grid.rms.shape == (2, 2) and np.all(np.isfinite(grid.rms)), grid.rows
    assert grid.best == (SHARPNESS[1], DAMPING[0])
    assert grid.rms[1, 0] < 1e-6 < np.min(np.delete(grid.rms.ravel(), 2))
    for row in grid.rows:  # each cell of the wall-time map is its own run's
        i, j = SHARPNESS.index(row["sharpness"]), DAMPING.index(row["damping"])
        assert grid.wall_s[i, j] == row["wall_s"] and grid.rms[i, j] == row["rms"]
    assert grid.as_dict()["best"]["rms_m"] == pytest.approx(grid.rms[1, 0])


def test_preload_band_from_seeded_draws(client):
    settings = sweep.RunSettings(duration=DURATION)
    band = sweep.preload_study(client, 3, seed=5, settings=settings, n_times=71, progress=False)
    assert band.samples.shape == (3, 71), band.rows
    rover = load_rover()
    assert [r["draws"] for r in band.rows] == [sweep.preload_draw(rover, 5, k) for k in range(3)]
    assert np.max(band.std) > 0.0                       # different preloads, different drops
    assert not np.allclose(band.samples[0], band.samples[1])
    np.testing.assert_allclose(band.mean, band.samples.mean(axis=0))
    data = band.as_dict()
    np.testing.assert_allclose(np.array(data["upper_3sigma_m"]) - data["mean_m"], 3 * band.std, atol=1e-12)


def test_sweep_command_uses_an_existing_scheduler(client, tmp_path, capsys):
    import json

    from archimede_sim.cli import main

    address = client.scheduler.address
    out = tmp_path / "sweep"
    argv = ["sweep", "--study", "both", "--sharpness", "1e4", "--damping", "0.14", "--samples", "2",
            "--duration", str(DURATION), "--scheduler", address, "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    data = json.loads((out / "sweep.json").read_text())
    assert data["settings"]["scheduler"] == address
    assert data["grid"]["runs"][0]["ok"] and data["preload"]["ok"] == 2
    assert sorted(p.name for p in out.iterdir()) == ["preload_band.png", "rms_map.png", "sweep.json",
                                                     "wall_time_map.png"]
    assert "lowest RMS" in capsys.readouterr().out
