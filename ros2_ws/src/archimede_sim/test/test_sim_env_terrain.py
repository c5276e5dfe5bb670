"""Terrain grids: bilinear height and normal, edge clamping, the JSON forms and their errors."""

import json
import math

import numpy as np
import pytest

from archimede_description import load_rover
from archimede_sim.studies.terrain import (
    Terrain,
    TerrainError,
    dumps_terrain,
    load_terrain,
    shipped_terrains,
    source_terrain_dir,
    terrain_from_dict,
    terrain_path,
)


def _plane(a=0.3, b=-0.2, c=0.05):
    x = -1.0 + 0.25 * np.arange(9)
    y = -0.5 + 0.5 * np.arange(4)
    gx, gy = np.meshgrid(x, y)
    return Terrain((-1.0, -0.5), (0.25, 0.5), a * gx + b * gy + c), (a, b, c)


def test_bilinear_reproduces_a_plane_and_its_normal():
    terrain, (a, b, c) = _plane()
    rng = np.random.default_rng(1)
    x = rng.uniform(-1.0, 1.0, 200)
    y = rng.uniform(-0.5, 1.0, 200)
    np.testing.assert_allclose(terrain.height(x, y), a * x + b * y + c, atol=1e-12)
    expected = np.array([-a, -b, 1.0]) / math.sqrt(a * a + b * b + 1.0)
    np.testing.assert_allclose(terrain.normal(x, y), np.tile(expected, (200, 1)), atol=1e-12)
    assert terrain.normal(0.1, 0.2).shape == (3,)


def test_outside_the_grid_heights_clamp_to_the_edge_and_the_normal_flattens_across_it():
    terrain, (a, b, c) = _plane()
    # Beyond x_max = 1.0 the height stays at the edge value; the slope along y remains.
    assert terrain.height(5.0, 0.5) == pytest.approx(a * 1.0 + b * 0.5 + c)
    n = terrain.normal(5.0, 0.5)
    assert n[0] == 0.0
    np.testing.assert_allclose(n, np.array([0.0, -b, 1.0]) / math.hypot(b, 1.0))
    # Beyond a corner: the corner's height, normal straight up.
    assert terrain.height(-9.0, -9.0) == pytest.approx(a * -1.0 + b * -0.5 + c)
    np.testing.assert_allclose(terrain.normal(-9.0, -9.0), [0.0, 0.0, 1.0])


def test_flat_is_level_everywhere():
    flat = Terrain.flat(z=0.2)
    assert flat.height(np.array([-100.0, 0.0, 3.0]), np.array([50.0, 0.0, -7.0])).tolist() == [0.2] * 3
    np.testing.assert_array_equal(flat.normal(1.0, 2.0), [0.0, 0.0, 1.0])
    assert flat.heights.flags.c_contiguous and flat.heights.dtype == np.float64
    with pytest.raises(ValueError):
        flat.heights[0, 0] = 1.0  # frozen: heights are read-only


def test_grid_json_round_trip(tmp_path):
    terrain, _ = _plane()
    path = tmp_path / "plane.json"
    path.write_text(dumps_terrain(terrain, "a tilted plane"))
    loaded = load_terrain(path)
    assert loaded.origin == terrain.origin and loaded.spacing == terrain.spacing
    np.testing.assert_allclose(loaded.heights, terrain.heights, atol=1e-6)
    assert json.loads(path.read_text())["description"] == "a tilted plane"


@pytest.mark.parametrize("method", ["linear", "cubic", "thin_plate"])
def test_control_points_interpolate_a_plane(method):
    pts = [[x, y, 0.1 * x - 0.05 * y + 0.02] for x in (-1.0, 0.0, 1.0) for y in (-1.0, 0.0, 1.0)]
    terrain = terrain_from_dict({"type": "control_points", "points": pts, "spacing": [0.1, 0.25],
                                 "bounds": [-1.0, 1.0, -1.0, 1.0], "method": method})
    assert terrain.shape == (9, 21)
    x, y = np.meshgrid(np.linspace(-1, 1, 7), np.linspace(-1, 1, 5))
    np.testing.assert_allclose(terrain.height(x, y), 0.1 * x - 0.05 * y + 0.02, atol=1e-6)


def _grid_doc(**changes):
    doc = {"type": "grid", "origin": [0.0, 0.0], "spacing": [0.1, 0.1],
           "heights": [[0.0] * 12 for _ in range(5)]}
    doc.update(changes)
    return doc


@pytest.mark.parametrize(("doc", "message"), [
    (_grid_doc(heights=[[0.0] * 12, [0.0] * 12, [0.0] * 12, [0.0] * 10]),
     "heights[3]: row has 10 values, expected 12"),
    (_grid_doc(heights=[[0.0] * 12, [0.0] * 11 + [float("nan")]]), "heights[1][11]: must be finite"),
    (_grid_doc(spacing=[0.1, 0.0]), "spacing: dy must be positive"),
    (_grid_doc(spacing=[-0.1, 0.1]), "spacing: dx must be positive"),
    (_grid_doc(origin=[0.0]), "origin: must be a pair"),
    (_grid_doc(origin=[0.0, "a"]), "origin[1]: must be a number"),
    (_grid_doc(colour="red"), "colour: unknown key"),
    (_grid_doc(type="mesh"), "type: must be one of ['grid', 'control_points']"),
    ({"origin": [0, 0]}, "type: missing"),
    ({k: v for k, v in _grid_doc().items() if k != "spacing"}, "spacing: missing"),
    ({"type": "control_points", "points": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "spacing": [0.1, 0.1],
      "bounds": [0, 1, 0, 1], "method": "spline"}, "method: must be one of"),
    ({"type": "control_points", "points": [[0, 0, 0], [1, 0, 0], [0, 1]], "spacing": [0.1, 0.1],
      "bounds": [0, 1, 0, 1], "method": "linear"}, "points[2]: must be [x, y, z]"),
    ({"type": "control_points", "points": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "spacing": [0.3, 0.1],
      "bounds": [0, 1, 0, 1], "method": "linear"}, "spacing[0]: 0.3 does not divide"),
    ({"type": "control_points", "points": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "spacing": [0.1, 0.1],
      "bounds": [0, 1, 0, 1], "method": "linear"}, "bounds: grid node (1, 0.1) lies outside"),
])
def test_bad_documents_fail_naming_the_field(doc, message):
    with pytest.raises(TerrainError) as err:
        terrain_from_dict(doc)
    assert str(err.value).startswith(message)


def test_load_terrain_names_the_file(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_grid_doc(spacing=[0.1, -1.0])))
    with pytest.raises(TerrainError, match=r"^spacing: .*bad\.json"):
        load_terrain(path)
    path.write_text("{not json")
    with pytest.raises(TerrainError, match="not valid JSON"):
        load_terrain(path)
    with pytest.raises(TerrainError, match="no shipped terrain named 'moon'"):
        terrain_path("moon")


def test_shipped_files_equal_a_fresh_generation_and_stay_small():
    for name, (terrain, description) in shipped_terrains().items():
        path = source_terrain_dir() / f"{name}.json"
        assert path.read_text() == dumps_terrain(terrain, description), f"regenerate {path.name}"
        assert path.stat().st_size < 300_000
        load_terrain(path)


def test_the_obstacle_is_the_papers_trapezoid_under_the_right_wheels_only():
    rover = load_rover()
    obstacle = load_terrain(terrain_path("trapezoid_obstacle"))
    y_right, y_left = -rover.geometry.track / 2, rover.geometry.track / 2
    x = np.linspace(-1.0, 3.0, 4001)
    profile = obstacle.height(x, y_right)
    assert profile.max() == pytest.approx(0.1, abs=1e-6)
    top = x[profile > 0.1 - 1e-6]
    assert top[-1] - top[0] == pytest.approx(0.3, abs=0.01)   # flat top 0.3 m along x
    base = x[profile > 1e-6]
    run = 0.1 / math.tan(math.radians(20))
    assert base[-1] - base[0] == pytest.approx(0.3 + 2 * run, abs=0.01)
    rising = (x > base[0] + 0.02) & (x < top[0] - 0.02)
    slope = np.degrees(np.arctan(-obstacle.normal(x[rising], y_right)[:, 0] / obstacle.normal(
        x[rising], y_right)[:, 2]))
    np.testing.assert_allclose(slope, 20.0, atol=0.01)
    # It lies ahead of the rover's start (front wheels at x = wheelbase/2) and clear of the left wheels.
    assert base[0] > rover.geometry.wheelbase / 2 + rover.geometry.wheel_radius
    assert np.all(obstacle.height(x, y_left) == 0.0)
    # Across the track it covers the right wheel's whole width.
    half = rover.geometry.wheel_width / 2
    assert np.all(obstacle.height(1.3, np.linspace(y_right - half, y_right + half, 9)) == pytest.approx(0.1))


def test_the_ramp_climbs_at_its_angle():
    ramp = load_terrain(terrain_path("ramp"))
    assert ramp.height(0.0, 0.0) == 0.0
    n = ramp.normal(1.5, 0.3)
    assert math.degrees(math.acos(n[2])) == pytest.approx(10.0, abs=1e-3)
    assert ramp.height(50.0, 3.0) == pytest.approx(0.3)


def test_the_default_obstacle_run_covers_the_whole_negotiation():
    """The paper's plots run until both right wheels are back on level ground: so does the default run
    (the fastest speed has the shortest default duration)."""
    from archimede_sim.studies.scenarios import drop_model, run_obstacle

    rover = load_rover()
    obstacle = load_terrain(terrain_path("trapezoid_obstacle"))
    y_right = -rover.geometry.track / 2
    x = np.linspace(0.0, 3.0, 3001)
    trailing_foot = x[obstacle.height(x, y_right) > 1e-6][-1]
    result = run_obstacle(2.0)
    model, _ = drop_model()
    wheels = np.array([model.wheel_kinematics(s)[:, 0] for s in result.states])  # centre x, fl fr rl rr
    down = np.nonzero(wheels[:, 3] > trailing_foot + rover.geometry.wheel_radius)[0]
    assert down.size and result.t[-1] - result.t[down[0]] > 0.1  # rear right down, and for a while
    assert np.all(wheels[-1, [1, 3]] > trailing_foot)
    # the right pin back where it started once both right wheels are on the level ground
    assert abs(result.channels["Br_z"][-1] - result.channels["Br_z"][0]) < 0.01
