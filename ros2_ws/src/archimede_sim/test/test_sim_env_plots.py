"""Figures draw what they are given (read back from the PNG's pixels), written atomically (nothing
left behind beside them)."""

import numpy as np
from matplotlib.colors import to_rgb
from matplotlib.image import imread

from archimede_sim.studies.plots import plot_band, plot_grid_map, plot_run


def _pixels(path, colour) -> int:
    """How many pixels of the PNG are drawn in `colour` (any matplotlib colour)."""
    image = imread(path)[..., :3]
    return int(np.count_nonzero(np.all(np.abs(image - to_rgb(colour)) < 0.02, axis=-1)))


T = np.linspace(0.0, 1.0, 200)
CHANNELS = {"Bl_z": 0.2 + 0.01 * np.cos(9 * T), "Br_z": 0.2 + 0.01 * np.sin(9 * T), "G_z": 0.25 + 0 * T,
            "pitch": 0.03 * T, "roll": -0.01 * T}


def test_run_figure_draws_every_channel_the_reference_and_the_marker(tmp_path):
    bare = plot_run(tmp_path / "bare.png", T, CHANNELS)
    path = plot_run(tmp_path / "out" / "plot.png", T, CHANNELS, title="test",
                    reference=(T[::10], CHANNELS["Bl_z"][::10] + 0.001), marker_offset=0.006)
    assert imread(path).shape[:2] == (720, 840)  # 7 x 6 in at 120 dpi
    # B_l, B_r, G on top and pitch, roll below, in the colour cycle's first three colours
    for colour in ("C0", "C1", "C2"):
        assert _pixels(bare, colour) > 100, colour
    # the marker's grey line and the reference's black dots come on top of the bare figure
    assert _pixels(path, "0.55") > _pixels(bare, "0.55") + 300
    assert _pixels(path, "k") > _pixels(bare, "k") + 100
    assert sorted(p.name for p in path.parent.iterdir()) == ["plot.png"]


def test_study_figures_mark_failed_cells_and_draw_the_samples(tmp_path):
    rms = np.array([[1e-3, 2.5e-3], [2e-3, 3e-3]])
    whole = plot_grid_map(tmp_path / "whole.png", [1e2, 1e4], [0.01, 0.14], rms, label="RMS", unit="mm",
                          scale=1e3)
    rms[0, 1] = np.nan
    failed = plot_grid_map(tmp_path / "rms.png", [1e2, 1e4], [0.01, 0.14], rms, label="RMS", unit="mm",
                           scale=1e3, best=(1e2, 0.01))
    # a failed run's cell is left blank (white), a quarter of the map
    assert _pixels(failed, "w") > _pixels(whole, "w") + 10000
    t = np.linspace(0, 1, 50)
    plain = plot_band(tmp_path / "plain.png", t, 0.2 + 0 * t, 0.001 + 0 * t)
    band = plot_band(tmp_path / "band.png", t, 0.2 + 0 * t, 0.001 + 0 * t, samples=[0.2 + 0.001 * t])
    assert _pixels(band, "0.7") > _pixels(plain, "0.7") + 100  # the samples, in grey
    assert _pixels(band, "C0") > 100  # the mean
    (tmp_path / "whole.png").unlink()
    (tmp_path / "plain.png").unlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["band.png", "rms.png"]
