"""Concealed-effect drive recordings, for the blind proof of the fidelity tool on drives.

Each case is a scripted course driven through the stack's /cmd_vel path: teleop-like twists at a
random 10-20 Hz with jitter (straight runs, turns, an in-place rotation, stops; on the paper's
obstacle terrain half the time, the right wheels climbing it) into the kinematics core, its wheel
commands into the driver core over the in-process bus, the simulated motors and rover
(drive_loop, the path resim runs), with an effect written here, independently of the drive
catalog and of archimede_sim.model.extensions' physics, in a form of its own:

  soft_soil     the ground's normal law replaced by a Bekker law F = k z^n of its own (a contact
                hook written here, n and k drawn) and traction building up over a wider slip
                (the friction law's slip scales widened, by one factor each)
  worn_tyres    wheels a few per cent smaller or larger (the description's radii, both)
  rolling_drag  a drag on each wheel of its own form: Coulomb with a Stribeck bump, plus viscous
  weak_motors   the motors' stall torque far lower (a current limit)
  slow_motors   their no-load speed lower (a sagging battery)
  latency       the kinematics' wheel commands delayed on their way to the driver (a queue in the
                loop, not the motors' seam the catalog's latency acts in)
  low_traction  the friction coefficients lower (both by one factor)
  none          nothing changed
Then the sensors as a rover has them: joint speed and effort noise on the encoder's own
quantisation, IMU noise and bias, a tracker's ground truth with noise; stamps as the stack's,
log times on a recorder's wall clock of their own (a drift, delivery delays), /clock recorded.
The recording is written with the stack's recording writer, the simulator's set-up in its
metadata as the recorder writes it, with the description AS DESCRIBED (the effect is not in it).
The answer (effect, magnitudes, the catalog names that count as right) and a second recording of
the same effect on another course go to a separate folder the diagnosis never reads.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from archimede_description import topics
from archimede_fidelity.drive_log import Series, TopicInfo
from archimede_fidelity.drive_loop import Command, DriveLoop

RIGHT = {
    "none": (),
    "soft_soil": ("soil_sinkage", "soil_shear"),
    "worn_tyres": ("wheel_radius",),
    "rolling_drag": ("rolling_resistance",),
    "weak_motors": ("motor_torque",),
    "slow_motors": ("motor_speed",),
    "latency": ("latency",),
    "low_traction": ("ground_friction",),
}
EFFECTS = tuple(RIGHT)
WALL_EPOCH = 1.8e9  # s: the generated recorder's wall clock starts about here
WRITER = "archimede_fidelity.drive_generator"
TOPIC_TYPES = {
    topics.CMD_VEL: "geometry_msgs/msg/Twist",
    topics.WHEEL_COMMANDS: "archimede_msgs/msg/WheelCommands",
    topics.JOINT_STATES: "sensor_msgs/msg/JointState",
    topics.ODOM: "nav_msgs/msg/Odometry",
    topics.GROUND_TRUTH_ODOM: "nav_msgs/msg/Odometry",
    topics.IMU: "sensor_msgs/msg/Imu",
    topics.CLOCK: "rosgraph_msgs/msg/Clock",
}


def magnitudes(effect: str, rng) -> dict:
    """A random magnitude of the effect, within what a rover could have and a drive could show."""
    u = rng.uniform
    table = {
        "none": lambda: {},
        "soft_soil": lambda: {"n": u(0.8, 1.3), "sinkage": u(0.006, 0.02), "slip_factor": u(20.0, 80.0)},
        "worn_tyres": lambda: {"scale": float(rng.choice([-1.0, 1.0])) * u(0.03, 0.06) + 1.0},
        "rolling_drag": lambda: {"coulomb": u(0.04, 0.15), "viscous": u(0.005, 0.03)},
        "weak_motors": lambda: {"scale": u(0.03, 0.08)},
        "slow_motors": lambda: {"scale": u(0.5, 0.75)},
        "latency": lambda: {"delay": u(0.04, 0.15)},
        "low_traction": lambda: {"factor": u(0.3, 0.6)},
    }
    return table[effect]()


def _effect(effect: str, p: dict, rover):
    """(extensions, overrides, command delay) of the effect: C written here, not the catalog's."""
    from archimede_sim.model.extensions import Extension

    if effect in ("none", "latency"):
        return (), {}, (p["delay"] if effect == "latency" else 0.0)
    if effect == "soft_soil":
        weight = _weight(rover) / 4.0
        k = weight / p["sinkage"] ** p["n"]  # the static wheel sinks p["sinkage"] (in the contact's measure)
        contact = (
            f"    if (pen <= 0.0) return pen;\n"
            f"    /* the force of a Bekker soil, k pen^n, through the model's law kg x^sigma: x from it */\n"
            f"    const double f = {k!r} * pow(pen, {p['n']!r});\n"
            f"    const double x = pow(f / kg, 1.0 / sigma);\n"
            f"    *dpen *= ({p['n']!r} / sigma) * x / pen;\n"
            f"    pen = x;"
        )
        f = rover.friction
        over = {
            "friction.v_static": f.v_static * p["slip_factor"],
            "friction.v_kinetic": f.v_kinetic * p["slip_factor"],
        }
        return (Extension("gen_bekker_soil", "", contact=contact),), over, 0.0
    if effect == "worn_tyres":
        g = rover.geometry
        return (
            (),
            {
                "geometry.wheel_radius": g.wheel_radius * p["scale"],
                "geometry.rolling_radius": g.rolling_radius * p["scale"],
            },
            0.0,
        )
    if effect == "rolling_drag":
        body = (
            f"    for (int k = 0; k < 4; k++) {{\n"
            f"        const double w = u[19 + k];\n"
            f"        const double bump = 1.0 + 0.6 * exp(-(w / 0.3) * (w / 0.3));\n"
            f"        Q[19 + k] -= {p['coulomb']!r} * bump * tanh(w / 0.02) + {p['viscous']!r} * w;\n"
            f"    }}"
        )
        return (Extension("gen_rolling_drag", body),), {}, 0.0
    if effect == "weak_motors":
        return (), {rover.motors.override_key("drive", "stall_torque"):
                    rover.motors.model("drive").stall_torque * p["scale"]}, 0.0
    if effect == "slow_motors":
        return (), {rover.motors.override_key("drive", "no_load_speed"):
                    rover.motors.model("drive").no_load_speed * p["scale"]}, 0.0
    if effect == "low_traction":
        f = rover.friction
        return (
            (),
            {
                "friction.mu_static": f.mu_static * p["factor"],
                "friction.mu_kinetic": f.mu_kinetic * p["factor"],
            },
            0.0,
        )
    raise ValueError(f"effect: {effect!r} is not one the drive generator has")


def _weight(rover) -> float:
    legs = rover.modules.module_1.mass + rover.modules.module_2.mass + rover.wheel.mass
    return (rover.chassis.mass + 2 * rover.bogie.mass + 4 * legs) * rover.ground.gravity


def course(rng, obstacle: bool) -> list[tuple[float, float, float, float]]:
    """(duration, vx, vy, wz) pieces of a drive: a straight start, a turn, an in-place rotation,
    a last straight (over the obstacle on that terrain), stops between."""
    u = rng.uniform
    side = float(rng.choice([-1.0, 1.0]))
    pieces = [
        (0.4, 0.0, 0.0, 0.0),
        (u(1.5, 2.5), u(0.15, 0.3), 0.0, 0.0),
        (u(1.5, 2.5), u(0.12, 0.25), 0.0, side * u(0.15, 0.35)),
        (0.4, 0.0, 0.0, 0.0),
        (u(1.0, 1.8), 0.0, 0.0, -side * u(0.3, 0.6)),  # not-rover-data: s, m/s, rad/s
        (0.4, 0.0, 0.0, 0.0),
        (u(3.0, 4.0) if obstacle else u(1.5, 2.5), u(0.2, 0.3), 0.0, 0.0),
    ]
    return pieces


def _commands(pieces, rng, start: float) -> tuple[list[Command], float]:
    """Teleop at a random 10-20 Hz with jitter, each piece's twist, a stop sent at the end."""
    rate = rng.uniform(10.0, 20.0)
    out, t = [], start
    for duration, vx, vy, wz in pieces:
        end = t + duration
        while t < end:
            out.append(Command(t, "twist", (vx, vy, wz, -1.0)))
            t += (1.0 / rate) * rng.uniform(0.7, 1.3)
        t = end
    out.append(Command(t, "twist", (0.0, 0.0, 0.0, -1.0)))
    return out, t + 1.0


def drive(effect: str, p: dict, seed: int, rover, *, obstacle: bool):
    """The course driven with the effect: (commands, the loop's outputs, set-up)."""
    from archimede_description import with_overrides
    from archimede_sim.plant.engine import SimEngine
    from archimede_sim.studies.terrain import Terrain, load_terrain, terrain_path

    rng = np.random.default_rng(seed)
    exts, over, delay = _effect(effect, p, rover)
    terrain = load_terrain(terrain_path("trapezoid_obstacle")) if obstacle else Terrain.flat()
    start = (rng.uniform(-0.35, -0.15), rng.uniform(-0.02, 0.02)) if obstacle else (0.0, 0.0)
    engine = SimEngine(
        range(1, 9),
        rover=with_overrides(rover, over) if over else rover,
        terrain=terrain,
        start_xy=start,
        extensions=exts,
    )
    t0 = rng.uniform(1.0, 4.0)  # the stack had run that long when the drive started (stack clock)
    loop = DriveLoop(rover, engine, offset=t0 - engine.time, command_delay=delay)
    loop.configure(0.5)
    cmds, end = _commands(course(rng, obstacle), rng, loop.now + 0.2)
    outputs = loop.run(cmds, end)
    setup = {"terrain": terrain, "spec": "trapezoid_obstacle" if obstacle else "flat", "start": start}
    return cmds, outputs, setup, float(t0)


def _noisy(outputs, rng) -> dict[str, Series]:
    """The sensors as a rover has them (see the module docstring)."""
    out = {}
    js = outputs["joint_states"]
    v = {k: a.copy() for k, a in js.values.items()}
    for name in v:
        if name.endswith(".velocity"):
            v[name] += rng.normal(0.0, 0.01, v[name].size)
        elif name.endswith(".effort"):
            v[name] += rng.normal(0.0, 0.004, v[name].size)
    out["joint_states"] = Series(js.t.copy(), v)
    imu = outputs["imu"]
    v = {k: a.copy() for k, a in imu.values.items()}
    for name, sigma, bias in (
        ("wx", 0.003, 0.002),
        ("wy", 0.003, 0.002),
        ("wz", 0.003, 0.002),
        ("ax", 0.04, 0.02),
        ("ay", 0.04, 0.02),
        ("az", 0.04, 0.02),
        ("roll", 1e-3, 0.0),
        ("pitch", 1e-3, 0.0),
    ):
        v[name] += rng.normal(0.0, sigma, v[name].size) + rng.uniform(-bias, bias)
    out["imu"] = Series(imu.t.copy(), v)
    gt = outputs["ground_truth"]
    v = {k: a.copy() for k, a in gt.values.items()}
    for name, sigma in (
        ("x", 1e-3),
        ("y", 1e-3),
        ("z", 1e-3),
        ("yaw", 2e-3),
        ("pitch", 1e-3),
        ("roll", 1e-3),
        ("vx", 5e-3),
        ("vy", 5e-3),
        ("wz", 5e-3),
    ):
        v[name] += rng.normal(0.0, sigma, v[name].size)
    out["ground_truth"] = Series(gt.t.copy(), v)
    out["odom"] = outputs["odom"]  # the kinematics integrated the readings as they were
    out["wheel_commands"] = outputs["wheel_commands"]
    return out


def write_recording(path: Path, cmds, outputs, setup, rover, rng, t0: float) -> Path:
    """The drive as the recorder would have written it (see the module docstring)."""
    from mcap_ros2._dynamic import serialize_dynamic

    from archimede_description.bag.qos import Qos, to_yaml
    from archimede_description.bag.schema import ros2msg_text
    from archimede_description.bag.writer import RecordingWriter, Topic, library
    from archimede_fidelity.resim_bag import messages
    from archimede_sim.plant import scenario_record

    drift = 1.0 + rng.uniform(-0.2, 0.2)  # wall seconds per stack second (a lockstepped sim runs slower)
    wall0 = WALL_EPOCH + rng.uniform(0.0, 1e6)

    def wall(stack_t, delay=0.002):
        return wall0 + (np.asarray(stack_t, float) - t0) * drift + rng.uniform(0.0, delay, np.size(stack_t))

    writer = RecordingWriter(path, library=library(WRITER))
    infos, encoders = {}, {}
    try:
        for topic, type_name in TOPIC_TYPES.items():
            info = TopicInfo(type_name, "ros2msg", ros2msg_text(type_name).encode(), to_yaml([Qos()]), "")
            infos[topic] = info
            writer.add_topic(Topic(topic, type_name, info.schema_data, info.offered_qos_profiles))
            encoders[topic] = serialize_dynamic(type_name, info.schema_data.decode())[type_name]
        text = scenario_record.document(
            terrain=setup["terrain"],
            spec=setup["spec"],
            start_xy=setup["start"],
            integrator="ros34pw2",
            lockstep_s=0.0,
            rover=rover,
            model=None,
        )
        writer.add_metadata(scenario_record.METADATA_NAME, scenario_record.metadata(text))
        stream = []
        for name, topic in (
            ("joint_states", topics.JOINT_STATES),
            ("wheel_commands", topics.WHEEL_COMMANDS),
            ("odom", topics.ODOM),
            ("ground_truth", topics.GROUND_TRUTH_ODOM),
            ("imu", topics.IMU),
        ):
            msgs = messages(name, outputs[name])
            logs = wall([t for t, _ in msgs])
            stream += [(lg, topic, m) for lg, (_, m) in zip(logs, msgs, strict=True)]
        cmd_t = np.array([c.t for c in cmds])
        for lg, c in zip(wall(cmd_t, 0.004), cmds, strict=True):
            vx, vy, wz, _ = c.values
            stream.append(
                (
                    lg,
                    topics.CMD_VEL,
                    {"linear": {"x": vx, "y": vy, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": wz}},
                )
            )
        span = outputs["joint_states"].t
        for t in np.arange(span[0] - 0.3, span[-1] + 0.01, 0.005 * drift):  # /clock at 200 Hz of wall time
            ns = int(round(t * 1e9))
            stream.append(
                (float(wall(t)[0]), topics.CLOCK, {"clock": {"sec": ns // 10**9, "nanosec": ns % 10**9}})
            )
        for lg, topic, m in sorted(stream, key=lambda s: s[0]):
            writer.write(topic, encoders[topic](m), int(round(lg * 1e9)))
    finally:
        writer.close()
    return path


def make_case(effect: str, seed: int, rover) -> tuple[tuple, tuple, dict]:
    """(recording parts, a second recording's parts, answer) of one concealed-effect drive."""
    rng = np.random.default_rng(seed)
    p = magnitudes(effect, rng)
    obstacle = bool(rng.random() < 0.5)
    first = drive(effect, p, int(rng.integers(0, 2**31)), rover, obstacle=obstacle)
    second = drive(effect, p, int(rng.integers(0, 2**31)), rover, obstacle=not obstacle)
    answer = {
        "effect": effect,
        "magnitudes": p,
        "right": list(RIGHT[effect]),
        "seed": seed,
        "obstacle": obstacle,
        "simulator": "own",
    }
    return first, second, answer


def write_case(folder: Path, answers: Path, name: str, effect: str, seed: int, rover) -> Path:
    """folder/name/recording.mcap; under answers/ (apart) name.json and name.second.mcap."""
    from archimede_description.outputs import write_text

    if effect not in EFFECTS:
        raise ValueError(f"effect: {effect!r} is not a drive effect; known: {', '.join(EFFECTS)}")
    first, second, answer = make_case(effect, seed, rover)
    rng = np.random.default_rng(seed + 1)
    case = Path(folder) / name
    case.mkdir(parents=True, exist_ok=True)
    Path(answers).mkdir(parents=True, exist_ok=True)
    for path, (cmds, outputs, setup, t0) in (
        (case / "recording.mcap", first),
        (Path(answers) / f"{name}.second.mcap", second),
    ):
        if path.exists():
            path.unlink()
        write_recording(path, cmds, _noisy(outputs, rng), setup, rover, rng, t0)
    write_text(Path(answers) / f"{name}.json", json.dumps(answer, indent=2) + "\n")
    return case


def plan(n: int, seed: int) -> list[tuple[str, str, int]]:
    """n cases, every effect once before any repeats, the rest no-effect, shuffled: (name, effect, seed)."""
    rng = np.random.default_rng(seed)
    effects = [e for e in EFFECTS if e != "none"]
    nothing = max(1, n // 8)  # a few cases with nothing changed
    picks: list[str] = []
    while len(picks) < n - nothing:
        picks += [str(e) for e in rng.permutation(effects)]
    picks = picks[: n - nothing] + ["none"] * nothing
    order = rng.permutation(n)
    return [(f"drive{i:02d}", str(picks[j]), int(rng.integers(0, 2**31))) for i, j in enumerate(order)]
