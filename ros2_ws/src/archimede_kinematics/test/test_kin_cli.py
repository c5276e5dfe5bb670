"""`archimede kinematics` in-process: the JSON schema, batch mode, errors, and the plot."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest

from archimede_kinematics import cli
from archimede_kinematics.model import default_model

MODEL = default_model()


def _solve(capsys, *args):
    code = cli.main(["solve", *args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_solve_prints_one_object_with_the_documented_keys(capsys):
    code, out, _ = _solve(capsys, "--mode", "CAR_LIKE", "--vx", "0.2", "--wz", "0.1")
    assert code == 0
    result = json.loads(out)
    assert set(result) >= {"wheels", "icr", "feasible", "modified", "limiting_wheel", "reason"}
    assert list(result["wheels"]) == ["fl", "fr", "rl", "rr"]
    for i, w in enumerate(MODEL.wheels):
        wheel = result["wheels"][w]
        assert (wheel["x"], wheel["y"]) == MODEL.positions[i]
        assert MODEL.lower[i] <= wheel["steer"] <= MODEL.upper[i]
    assert result["icr"] == pytest.approx([-MODEL.half_wheelbase, 2.0])
    assert result["feasible"] is True and result["limiting_wheel"] is None


def test_pure_translation_has_a_null_icr(capsys):
    _, out, _ = _solve(capsys, "--mode", "PARALLEL", "--vx", "0.2")
    assert json.loads(out)["icr"] is None


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_non_finite_input_exits_non_zero_with_the_reason(capsys, value):
    code, out, err = _solve(capsys, f"--vy={value}")
    assert code != 0 and out == "" and "vy" in err and "finite" in err


def test_unknown_mode_lists_the_choices(capsys):
    code, _, err = _solve(capsys, "--mode", "drift", "--vx", "0.1")
    assert code != 0 and "GENERAL_ACKERMANN" in err


def test_batch_answers_each_line_and_flags_bad_ones(capsys, monkeypatch):
    lines = [json.dumps({"mode": m, "vx": 0.1 * k, "vy": 0.05, "wz": 0.2}) for k, m in
             enumerate(["CAR_LIKE", "PARALLEL", "LATERAL", "IN_PLACE", "GENERAL_ACKERMANN"])]
    lines.insert(2, '{"mode": "PARALLEL", "vx": "fast"}')
    lines.insert(4, "not json")
    monkeypatch.setattr("sys.stdin", io.StringIO("\n".join(lines) + "\n"))
    code = cli.main(["solve", "--batch"])
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert code == 1 and len(out) == 7
    assert "error" in out[2] and "vx" in out[2]["error"] and "error" in out[4]
    good = [o for o in out if "error" not in o]
    assert [o["mode"] for o in good] == ["CAR_LIKE", "PARALLEL", "LATERAL", "IN_PLACE", "GENERAL_ACKERMANN"]
    assert all(math.isfinite(o["wheels"]["fl"]["rate"]) for o in good)


def _pixels_of(path, colour: str) -> int:
    """How many pixels of the PNG at path are drawn in `colour` (a matplotlib colour name)."""
    from matplotlib.colors import to_rgb
    from matplotlib.image import imread

    image = imread(path)[..., :3]
    return int(np.count_nonzero(np.all(np.abs(image - to_rgb(colour)) < 0.02, axis=-1)))


def test_plot_draws_the_icr_and_the_wheel_velocities(tmp_path, capsys):
    """A turn draws its ICR (purple) and the wheels' velocity arrows (blue); a pure translation has
    no ICR to draw."""
    turn, straight = tmp_path / "turn.png", tmp_path / "straight.png"
    assert cli.main(["plot", "--mode", "CAR_LIKE", "--vx", "0.2", "--wz", "0.4", "--out", str(turn)]) == 0
    assert cli.main(["plot", "--mode", "PARALLEL", "--vx", "0.2", "--vy", "0.1", "--out", str(straight)]) == 0
    assert _pixels_of(turn, "tab:purple") > 20 and _pixels_of(turn, "tab:blue") > 20
    assert _pixels_of(straight, "tab:purple") == 0 and _pixels_of(straight, "tab:blue") > 20
