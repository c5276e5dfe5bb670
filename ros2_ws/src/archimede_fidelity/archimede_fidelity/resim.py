"""A recorded drive, re-simulated: its commands through the simulator again, from its own start.

  set-up      the recording's (archimede_sim.plant.scenario_record, from its metadata): its terrain, its
              rover description and fitted model, where the rover started; a recording without
              one (of the rover itself) is refused unless a terrain is given (`terrain`): then that
              ground at the odometry's origin and the description in use, and the report says so;
              a terrain given with a recorded set-up replaces its ground (a what-if, said too);
  start       estimated from the recording: the pose of its first ground-truth sample (else its
              first odometry), the steering angles of its first joint reading, at rest; the rover
              settles there, the driver configures the motors, and the first recorded moment is
              reached after PREROLL_S of holding still (a recording that starts in motion is said to);
  commands    `bus` (default): the recorded /cmd_vel (or /drive_command) into the kinematics core
              and on through the driver core and the bus, as the live loop runs; `motors`: the
              recorded /wheel_commands straight into the motors (drive_loop.MODES);
  clock       the stack's (header stamps: simulated time for the simulated stack); commands that
              carry no stamp are placed by their log times mapped onto it (drive_log).
The run is the simulator's public interfaces only (archimede_sim.plant.fitted.build_engine, plant), the
driver's and the kinematics' cores, and the fitted model a candidate adds (`extra`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from archimede_description import STEER_JOINTS, topics
from archimede_fidelity.drive_log import Drive, Series
from archimede_fidelity.drive_loop import (
    DRIVER_HZ,
    KINEMATICS_HZ,
    MODES,
    SAMPLE_HZ,
    Command,
    DriveLoop,
    Pose2,
)
from archimede_sim.model.extensions import Variant
from archimede_sim.plant.scenario_record import METADATA_NAME as SCENARIO_METADATA

PREROLL_S = 0.5  # s of standing still, the driver holding, before the first recorded moment
MOVING_SPEED = 0.02  # m/s (or rad/s about z): faster at the first sample is "starts in motion"
LATE_POSE_S = 0.1  # s: a start pose sampled this long after the first recorded state is said to be


class ResimError(ValueError):
    """A recording that cannot be re-simulated this way; the message says why and what would do."""


@dataclass
class Resim:
    source: str
    mode: str
    outputs: dict[str, Series | None]
    start: float  # stack time of the first recorded moment
    end: float
    initial: dict
    setup: dict
    model: str
    rates: dict[str, float]
    wall_s: float
    cpu_s: float
    notes: list[str] = field(default_factory=list)
    refused: int = 0


def _rate(series: Series | None, default: float) -> float:
    """The rate a recorded topic came at (its median interval), within 1-1000 Hz, else the default."""
    if series is None or len(series) < 5:
        return default
    dt = float(np.median(np.diff(series.t)))
    return min(max(1.0 / dt, 1.0), 1000.0) if dt > 0 else default


def commands(drive: Drive, mode: str) -> list[Command]:
    if mode == "bus":
        if drive.commands is None:
            raise ResimError(
                f"{drive.source}: no recorded commands (/cmd_vel or /drive_command) to drive "
                "the kinematics with"
                + (
                    "; it has /wheel_commands: --mode motors replays those"
                    if drive.wheel_commands is not None
                    else ""
                )
            )
        v = drive.commands.values
        return [
            Command(
                float(t),
                "twist",
                (float(v["vx"][k]), float(v["vy"][k]), float(v["wz"][k]), float(v["mode"][k])),
            )
            for k, t in enumerate(drive.commands.t)
        ]
    if drive.wheel_commands is None:
        raise ResimError(
            f"{drive.source}: no recorded /wheel_commands to put into the motors"
            + ("; --mode bus drives from its commands" if drive.commands is not None else "")
        )
    from archimede_description import WHEELS

    v = drive.wheel_commands.values
    return [
        Command(
            float(t),
            "wheels",
            tuple(float(v[f"steer_{w}"][k]) for w in WHEELS)
            + tuple(float(v[f"rate_{w}"][k]) for w in WHEELS),
        )
        for k, t in enumerate(drive.wheel_commands.t)
    ]


def _first(series: Series | None, start: float) -> dict[str, float] | None:
    if series is None or not len(series):
        return None
    k = int(np.searchsorted(series.t, start))
    k = min(k, len(series) - 1)
    return {"time": float(series.t[k])} | {n: float(v[k]) for n, v in series.values.items()}


def initial_state(drive: Drive) -> dict:
    """Where the rover was at the first recorded moment, and where that came from."""
    start, _ = drive.state_span
    truth, odom = _first(drive.ground_truth, start), _first(drive.odom, start)
    pose_source = "ground truth" if truth else ("odometry" if odom else "the odometry's origin")
    base = truth or odom or {}
    pose = Pose2(
        base.get("x", 0.0), base.get("y", 0.0), base.get("z", 0.0) if truth else 0.0, base.get("yaw", 0.0)
    )
    odom_pose = Pose2(odom["x"], odom["y"], 0.0, odom["yaw"]) if odom else pose
    steer, steer_source = [0.0] * 4, "centred (no joint reading)"
    joints = drive.joint_states
    if joints is not None and len(joints):
        k = min(int(np.searchsorted(joints.t, start)), len(joints) - 1)
        angles = [joints.values.get(f"{j}.position", np.full(len(joints), math.nan))[k] for j in STEER_JOINTS]
        if all(math.isfinite(a) for a in angles):
            steer, steer_source = [float(a) for a in angles], "the first joint reading"
    speed = max(abs(base.get("vx", 0.0)), abs(base.get("vy", 0.0)), abs(base.get("wz", 0.0)))
    return {
        "time": start,
        "pose": pose,
        "pose_source": pose_source,
        "pose_time": base.get("time", start),
        "odom": odom_pose,
        "steer": steer,
        "steer_source": steer_source,
        "moving": speed > MOVING_SPEED,
        "speed": speed,
    }


def start_notes(init: dict) -> list[str]:
    """What the report says of the estimated start: a recording that starts in motion, or whose
    pose is known only from a sample well after its first recorded moment (its ground truth or
    odometry began late: the rover may have moved before it)."""
    notes = []
    late = init["pose_time"] - init["time"]
    if late > LATE_POSE_S:
        notes.append(
            f"the start pose is the {init['pose_source']} {late:.2f} s after the recording's first state: "
            "anything the rover did before that is not in the re-simulation's start"
        )
    if init["moving"]:
        notes.append(
            f"the recording starts in motion ({init['speed']:.3f} m/s or rad/s): re-simulated "
            "from rest at its first pose"
        )
    return notes


def resimulate(
    drive: Drive,
    *,
    mode: str = "bus",
    model=None,
    extra: Variant | None = None,
    rover=None,
    terrain=None,
    terrain_name: str = "",
) -> Resim:
    """The drive run again (see the module docstring). `model`: a fitted model to run instead of the
    recording's own; `extra`: a Variant added on top of it (a candidate's); `terrain` (a Terrain,
    named `terrain_name`): the ground to run on instead of the recording's (needed without one)."""
    from archimede_description import load_rover
    from archimede_sim.plant.engine import MOTOR_Q
    from archimede_sim.plant.fitted import FittedModel, build_engine

    if mode not in MODES:
        raise ResimError(f"mode must be one of {MODES}, got {mode!r}")
    wall0, cpu0 = time.perf_counter(), time.process_time()
    notes = []
    cmds = commands(drive, mode)
    scen = drive.scenario
    init = initial_state(drive)
    start, end = drive.state_span
    if scen is not None:
        rover = rover or scen.rover
        origin = scen.start_xy
        base_model = model if model is not None else scen.model
        setup = {"source": f"the recording's {drive.scenario_source}", **scen.summary()}
        if terrain is None:
            terrain = scen.terrain
        else:
            setup["terrain"], setup["terrain_sha256"] = terrain_name or terrain.name, None
            setup["recorded_terrain"] = scen.terrain_name
            notes.append(
                f"re-simulated on {terrain_name or terrain.name!r} instead of the recorded terrain "
                f"{scen.terrain_name!r}"
            )
    elif terrain is None:
        raise ResimError(
            f"{drive.source}: no simulator set-up recorded (no {SCENARIO_METADATA!r} metadata, no "
            f"{topics.SIM_SCENARIO} message): the terrain to re-simulate on is not known; give one "
            "(--terrain flat, a shipped terrain's name or a terrain file)"
        )
    else:
        rover = rover or load_rover()
        origin = (0.0, 0.0)
        base_model = model if model is not None else FittedModel()
        setup = {
            "source": "none recorded: the given terrain at the odometry's origin, the description in use",
            "terrain": terrain_name or terrain.name,
            "rover_digest": None,
        }
        notes.append(
            f"the recording carries no simulator set-up: re-simulated on {terrain_name or terrain.name!r}"
        )
    notes += start_notes(init)
    fitted = (
        base_model
        if extra is None
        else FittedModel.from_variant(
            _latency_variant(base_model).plus(base_model.variant).plus(extra), base_model.source
        )
    )
    pose = init["pose"]
    engine = build_engine(
        range(1, 9),
        fitted,
        rover=rover,
        terrain=terrain,
        start_xy=(origin[0] + pose.x, origin[1] + pose.y),
        start_yaw=pose.yaw,
    )
    engine.x[MOTOR_Q][:4] = init["steer"]  # steering as recorded (the driver holds it where it stands)
    rates = {
        "driver_hz": _rate(drive.joint_states, DRIVER_HZ),
        "kinematics_hz": KINEMATICS_HZ,
        "truth_hz": _rate(drive.ground_truth, SAMPLE_HZ),
    }
    # the stack (kinematics, driver) runs the description; the model's overrides are the plant's only
    loop = DriveLoop(
        rover,
        engine,
        mode=mode,
        offset=start - PREROLL_S - engine.time,
        kinematics_mode=drive.kinematics_mode,
        odom_start=init["odom"],
        truth_start=pose,
        driver_hz=rates["driver_hz"],
        kinematics_hz=rates["kinematics_hz"],
        sample_hz=rates["truth_hz"],
    )
    loop.configure(PREROLL_S)
    try:
        outputs = loop.run([c for c in cmds if c.t <= end], end)
    except FloatingPointError as exc:
        raise ResimError(f"{drive.source}: the simulation failed ({exc})") from None
    if loop.refused:
        notes.append(
            f"{loop.refused} command(s) refused by the kinematics or the driver, as their nodes would"
        )
    initial = {
        "time": init["time"],
        "pose": vars(pose),
        "pose_source": init["pose_source"],
        "pose_time": init["pose_time"],
        "steer": init["steer"],
        "steer_source": init["steer_source"],
        "moving": init["moving"],
        "world": {"x": origin[0] + pose.x, "y": origin[1] + pose.y, "yaw": pose.yaw},
    }
    return Resim(
        drive.source,
        mode,
        outputs,
        start,
        end,
        initial,
        setup,
        fitted.describe(),
        rates,
        time.perf_counter() - wall0,
        time.process_time() - cpu0,
        notes,
        loop.refused,
    )


def terrain_named(spec: str | None):
    """The Terrain a --terrain option names (None when not given); ResimError naming it when it
    cannot be had."""
    if spec is None:
        return None
    from archimede_sim.studies.terrain import TerrainError, terrain_from_spec

    try:
        return terrain_from_spec(spec)
    except (TerrainError, OSError) as exc:
        raise ResimError(f"--terrain {spec!r}: {exc}") from None


def _latency_variant(model) -> Variant:
    """The model's latency back as the pseudo-override a fit varies (so an extra one replaces it)."""
    from archimede_sim.plant.fitted import LATENCY

    return Variant() if not model.latency else Variant(overrides={LATENCY: model.latency})
