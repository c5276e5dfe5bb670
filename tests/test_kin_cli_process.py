"""`./archimede kinematics` as a user runs it: one process, and thousands of commands in one batch."""

from __future__ import annotations

import json
import subprocess

import numpy as np

from archimede_kinematics.model import default_model


def test_solve_and_batch_through_the_dispatcher(repo_root):
    exe = str(repo_root / "archimede")
    one = subprocess.run([exe, "kinematics", "solve", "--mode", "IN_PLACE", "--wz", "0.5"],
                         capture_output=True, text=True, timeout=60)
    assert one.returncode == 0, one.stderr
    assert json.loads(one.stdout)["icr"] == [0.0, 0.0] or np.allclose(json.loads(one.stdout)["icr"], 0.0)

    bad = subprocess.run([exe, "kinematics", "solve", "--vx", "nan"], capture_output=True, text=True,
                         timeout=60)
    assert bad.returncode != 0 and "vx" in bad.stderr

    rng = np.random.default_rng(3)
    modes = ["CAR_LIKE", "SYMMETRIC_ACKERMANN", "GENERAL_ACKERMANN", "PARALLEL", "LATERAL", "IN_PLACE",
             "OUTER_ACKERMANN", "INNER_ACKERMANN"]
    items = [{"mode": modes[k % len(modes)], "vx": float(v[0]), "vy": float(v[1]), "wz": float(v[2])}
             for k, v in enumerate(rng.uniform(-1, 1, size=(2000, 3)))]
    text = "".join(json.dumps(i) + "\n" for i in items)
    batch = subprocess.run([exe, "kinematics", "solve", "--batch"], input=text, capture_output=True,
                           text=True, timeout=120)
    assert batch.returncode == 0, batch.stderr
    results = [json.loads(line) for line in batch.stdout.splitlines()]
    assert len(results) == len(items)
    model = default_model()
    for item, res in zip(items, results, strict=True):
        assert res["mode"] == item["mode"]
        for i, w in enumerate(model.wheels):
            assert model.lower[i] <= res["wheels"][w]["steer"] <= model.upper[i]
            assert abs(res["wheels"][w]["rate"]) <= model.max_wheel_rate
