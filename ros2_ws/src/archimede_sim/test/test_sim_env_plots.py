"""Figures are real PNGs, written atomically (nothing left behind beside them)."""

import numpy as np

from archimede_sim.plots import plot_band, plot_grid_map, plot_run

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _png_size(path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def test_run_figure_with_a_reference(tmp_path):
    t = np.linspace(0.0, 1.0, 200)
    channels = {"Bl_z": 0.2 + 0.01 * np.cos(9 * t), "Br_z": 0.2 + 0.01 * np.sin(9 * t), "G_z": 0.25 + 0 * t,
                "pitch": 0.03 * t, "roll": -0.01 * t}
    path = plot_run(tmp_path / "out" / "plot.png", t, channels, title="test",
                    reference=(t[::10], channels["Bl_z"][::10] + 0.001), marker_offset=0.006)
    width, height = _png_size(path)
    assert width > 500 and height > 500
    assert sorted(p.name for p in path.parent.iterdir()) == ["plot.png"]


def test_study_figures_mark_failed_cells(tmp_path):
    rms = np.array([[1e-3, np.nan], [2e-3, 3e-3]])
    grid = plot_grid_map(tmp_path / "rms.png", [1e2, 1e4], [0.01, 0.14], rms, label="RMS", unit="mm",
                         scale=1e3, best=(1e2, 0.01))
    t = np.linspace(0, 1, 50)
    band = plot_band(tmp_path / "band.png", t, 0.2 + 0 * t, 0.001 + 0 * t, samples=[0.2 + 0.001 * t])
    for path in (grid, band):
        assert _png_size(path)[0] > 300
    assert sorted(p.name for p in tmp_path.iterdir()) == ["band.png", "rms.png"]
