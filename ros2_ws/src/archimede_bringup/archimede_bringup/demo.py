"""`archimede demo`: run what the stack can do end to end, one named step after another.

Each step is an `archimede` subcommand run as its own process, as a user would run it, writing
into its own folder under --out; a step may keep other subcommands running beside it (the stack,
a recorder), stopped with Ctrl-C's signal when it ends. The first failing step stops the demo and
is named.
"""

from __future__ import annotations

import argparse
import json
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from archimede_bringup.launcher import stop_group
from archimede_description.outputs import output_folder


@dataclass(frozen=True)
class Step:
    name: str
    what: str
    argv: tuple[str, ...]  # arguments of `archimede`; "{out}" becomes the step's folder
    beside: tuple[tuple[str, ...], ...] = ()  # commands running while argv runs, started first


STOP_TIMEOUT_S = 20.0  # for a command beside a step to exit after SIGINT


STEPS: tuple[Step, ...] = (
    Step("description", "validate the rover description in use",
         ("describe", "--check", "{description}")),
    Step("kinematics", "draw every driving mode for one twist, within the steering limits",
         ("kinematics", "plot", "--all-modes", "--vx", "0.2", "--vy", "0.1", "--wz", "0.3",
          "--out", "{out}/modes.png")),
    Step("kinematics-limit", "a turn tighter than the end-stops allow: the ICR moves, the limit is named",
         ("kinematics", "solve", "--mode", "SYMMETRIC_ACKERMANN", "--vx", "0.2", "--wz", "0.45")),
    Step("launcher", "start the kinematics node as a process for 3 s and stop it cleanly",
         ("up", "kinematics", "--duration", "3")),
    Step("fake-hardware", "fake OpenCR bus on a pseudo-terminal, the real driver on it, and the "
         "kinematics, for 6 s", ("up", "fake", "--duration", "6")),
    Step("sim-drop-authors", "Kane model, horizontal drop in the authors' configuration, against the "
         "real prototype", ("sim", "drop", "--attitude", "horizontal", "--authors-config",
                            "--duration", "1.2",
                            "--reference", "{sim_reference}", "--out", "{out}")),
    Step("sim-drop-nominal", "the same drop with the nominal model (friction on, motors holding)",
         ("sim", "drop", "--attitude", "horizontal", "--duration", "1.2",
          "--reference", "{sim_reference}", "--out", "{out}")),
    Step("fidelity", "where the nominal drop differs from the prototype's, which physics the model "
         "left out, fitted round by round", ("sim", "fidelity", "--reference", "{sim_reference}", "--quiet",
                                           "--out", "{out}")),
    Step("sim-obstacle", "drive over the paper's trapezoid obstacle at 1 m/s",
         ("sim", "obstacle", "--speed", "1", "--out", "{out}")),
    Step("closed-loop", "teleoperate the simulated rover over /cmd_vel through the real driver and a "
         "pty bus, recording every topic to MCAP: odometry against ground truth",
         ("drive", "--vx", "0.2", "--wz", "0.1", "--duration", "3", "--wait", "60", "--report",
          "--ground-truth", "--out", "{out}/drive.json"),
         beside=(("record", "-a", "-o", "{out}/closed-loop.mcap"), ("up", "sim"))),
    Step("recording", "read the closed loop's recording back: topics, types, counts",
         ("bag", "info", "{demo}/closed-loop/closed-loop.mcap")),
    Step("recording-check", "validate the recording against the MCAP ros2 profile and rosbag2's needs",
         ("bag", "check", "{demo}/closed-loop/closed-loop.mcap")),
    # fails when nothing could be compared or the re-simulated rover ends 5 cm or more from where the
    # recorded one did (it ends within about a centimetre: the same simulator, the loop's timing apart)
    Step("resim", "the closed loop's recorded drive re-simulated on its recorded terrain, its commands "
         "through the kinematics and driver cores and the bus again, and compared per channel and segment",
         ("resim", "{demo}/closed-loop/closed-loop.mcap", "--out", "{out}", "--tolerance", "0.05")),
)


def _placeholders(folder: Path) -> dict[str, str]:
    from archimede_description import default_description_path
    from archimede_sim.studies.reference import default_reference

    return {"out": str(folder), "demo": str(folder.parent), "description": str(default_description_path()),
            "sim_reference": str(default_reference())}


def _archimede(argv: list[str], log, prefix: str) -> tuple[subprocess.Popen, object]:
    """Start `archimede argv` in its own process group; its output goes to the terminal and log."""
    proc = subprocess.Popen([sys.executable, "-m", "archimede_bringup.cli", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)

    def pump():
        for line in proc.stdout:
            log.write(f"{prefix}{line}")
            print(f"  {prefix}{line.rstrip()}", flush=True)

    thread = threading.Thread(target=pump, daemon=True)
    thread.start()
    return proc, thread


def _stop(proc: subprocess.Popen) -> int:
    """Stop a command beside a step as the launcher stops its processes (launcher.stop_group)."""
    def wait(grace: float) -> None:
        try:
            proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            pass

    stop_group(proc, (STOP_TIMEOUT_S, 5.0, 5.0), wait)
    return proc.wait()


def run_step(step: Step, out: Path) -> tuple[int, float]:
    folder = out / step.name
    shutil.rmtree(folder, ignore_errors=True)  # a step's outputs are its own run's only
    folder.mkdir(parents=True, exist_ok=True)
    values = _placeholders(folder)
    start = time.monotonic()
    with open(folder / "log.txt", "w") as log:
        beside = [_archimede([a.format(**values) for a in argv], log, f"[{step.name}:{argv[0]}] ")
                  for argv in step.beside]
        try:
            proc, pump = _archimede([a.format(**values) for a in step.argv], log, f"[{step.name}] ")
            code = proc.wait()
            pump.join()
        finally:
            # in reverse start order: the stack stops before the recorder that records it
            stopped = [(argv[0], _stop(p), t)
                       for argv, (p, t) in reversed(list(zip(step.beside, beside, strict=True)))]
        for name, beside_code, thread in stopped:
            thread.join(timeout=5.0)
            if beside_code not in (0, -signal.SIGINT, 130) and code == 0:
                print(f"  [{step.name}] '{name}' beside the step exited with code {beside_code}", flush=True)
                code = 1
    return code, time.monotonic() - start


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="archimede demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=output_folder("--out"), default="out/demo",
                        help="folder for every step's output")
    parser.add_argument("--only", action="append", choices=[s.name for s in STEPS],
                        help="run only this step (repeatable)")
    parser.add_argument("--list", action="store_true", help="list the steps and exit")
    args = parser.parse_args(argv)
    if args.list:
        for step in STEPS:
            print(f"{step.name:<14} {step.what}")
        return 0
    out = Path(args.out)
    summary = []
    for step in STEPS:
        if args.only and step.name not in args.only:
            continue
        print(f"[demo] {step.name}: {step.what}", flush=True)
        code, seconds = run_step(step, out)
        summary.append({"step": step.name, "exit_code": code, "seconds": round(seconds, 2),
                        "folder": str(out / step.name)})
        if code != 0:
            print(f"[demo] FAILED at step: {step.name} (exit code {code}; log in {out / step.name}/log.txt)",
                  file=sys.stderr)
            (out / "summary.json").write_text(json.dumps(summary, indent=2))
            return 1
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"[demo] all {len(summary)} steps passed; outputs in {out}/")
    return 0
