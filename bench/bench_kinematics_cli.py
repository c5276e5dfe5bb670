"""`archimede kinematics solve --batch` against one process per command.

Both measured in this run through the same entry point, so the figure is the per-command cost
of a batch relative to starting a process for each command.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _results import publish

RESULTS = Path(__file__).resolve().parent / "results" / "bench_kinematics_cli.json"
BATCH = 5000
SINGLE = 5
CMD = [sys.executable, "-m", "archimede_bringup.cli", "kinematics", "solve"]


def main() -> dict:
    rng = np.random.default_rng(2)
    modes = ["CAR_LIKE", "GENERAL_ACKERMANN", "PARALLEL", "SYMMETRIC_ACKERMANN"]
    twists = rng.uniform(-0.4, 0.4, size=(BATCH, 3))
    items = [{"mode": modes[k % 4], "vx": float(vx), "vy": float(vy), "wz": float(wz)}
             for k, (vx, vy, wz) in enumerate(twists)]
    lines = "".join(json.dumps(item) + "\n" for item in items)
    start = time.perf_counter()
    done = subprocess.run([*CMD, "--batch"], input=lines, capture_output=True, text=True, check=True)
    batch_s = time.perf_counter() - start
    assert len(done.stdout.splitlines()) == BATCH
    single = []
    for k in range(SINGLE):
        start = time.perf_counter()
        subprocess.run([*CMD, "--mode", modes[k % 4], "--vx", "0.2", "--wz", "0.3"], capture_output=True,
                       check=True)
        single.append(time.perf_counter() - start)
    per_process = float(np.median(single))
    figures = {"batch_commands": BATCH, "batch_s": batch_s, "batch_commands_per_s": BATCH / batch_s,
               "one_process_per_command_s": per_process,
               "speedup_batch_vs_process_per_command": per_process / (batch_s / BATCH)}
    publish(RESULTS, figures)
    return figures


if __name__ == "__main__":
    main()
