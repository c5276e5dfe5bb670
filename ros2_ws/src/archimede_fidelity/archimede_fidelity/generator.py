"""Concealed-effect drop recordings, for the blind proof: made with effects the catalog never wrote.

Two simulators make them:
  "own"     the project's Kane model, the effect written here independently of the catalog and of
            archimede_sim.model.extensions' physics, in forms more realistic than the catalog's: a
            payload as a box with its own inertia, axle play as a Hertzian gap, backlash as a soft
            dead zone, hinge friction with a Stribeck peak, a progressive tyre, a hub with its own
            damping and friction, a slipping drive clutch, each preload off by its own factor;
  "mujoco"  an independent multibody simulator (archimede_fidelity.rig) with its own contact,
            friction, spring form and effects.
Every case has a random magnitude, noise per channel, a random hang before the release, a random
camera rate and phase, a spread of the set-up within its tolerance, offsets of the filmed points,
every channel; and two calibration recordings of the same rig with nothing changed (each with its
own set-up and noise), as a lab would make them. The answer (effect, magnitudes, the catalog names that would
count as right) is written apart, in a file the diagnosis never reads.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from archimede_fidelity import rig
from archimede_fidelity.recording import Recording, Scenario, write_recording

# effect -> the catalog candidates that name it (the first is the natural one)
RIGHT = {
    "none": (),
    "payload": ("payload",),
    "axle_play": ("drive_train_play",),
    "backlash": ("s_structure_backlash",),
    "cable": ("preload_rate_softening",),
    "hinge_friction": ("module_joint_friction",),
    "damping": ("module_damping",),
    "preloads": ("preload_scale",),
    "soft_floor": ("ground_contact",),
    "tyre": ("tyre_compliance",),
    "steer_hub": ("steer_hub_compliance",),
    "leg_flex": ("leg_module_compliance",),
    "weak_drive": ("drive_torque_limit",),
    "low_friction": ("ground_friction",),
}
# the rig has a form for every effect; the own simulator for all but the cable, a state of its own
# (rig.py) that a compiled force term (an Extension) does not carry
MUJOCO_EFFECTS = rig.EFFECTS
OWN_EFFECTS = tuple(e for e in MUJOCO_EFFECTS if e != "cable")
DURATION = 1.0  # s after the release
# m x stiffness factor: the rig's soil reaches its full impedance over 0.06-0.4 m for the factors
# drawn (0.2-0.03); measured on the rig, that sinks its rest 6-24 mm, as the Kane model's softer
# floor sinks 7-30 mm for the same factors (a 0.3 m drop)
SOIL_WIDTH = 0.012
TOLERANCE = {"G_z": 1.5e-3, "pitch": 5e-3, "roll": 5e-3}
OTHER_ATTITUDE = "skewed"  # the second set-up of every case (archimede_sim's Table 2 attitudes)


@dataclass(frozen=True)
class Case:
    name: str
    simulator: str
    effect: str
    magnitudes: dict
    seed: int


def _own_effect(effect: str, p: dict, rover):
    """(extensions, overrides) of the effect on the Kane model: C written here, not the catalog's."""
    from archimede_description import WHEELS
    from archimede_sim.model.extensions import Extension

    if effect == "none":
        return (), {}
    if effect == "payload":
        m, dx, dy, dz = p["mass"], p["dx"], p["dy"], p["dz"]
        a, b, c = p["box"]
        ch = rover.chassis
        # leg axes (x right, y forward): offset (fwd dx, left dy) is (-dy, dx); box about its centre
        rx, ry = -dy, dx
        over = {
            "chassis.mass": ch.mass + m,
            "chassis.inertia.xx": ch.inertia.xx + m * (b * b + c * c) / 12 + m * (ry * ry + dz * dz),
            "chassis.inertia.yy": ch.inertia.yy + m * (a * a + c * c) / 12 + m * (rx * rx + dz * dz),
            "chassis.inertia.zz": ch.inertia.zz + m * (a * a + b * b) / 12 + m * (rx * rx + ry * ry),
        }
        body = (
            f"    const double cy = cos(q[3]), sy = sin(q[3]), cp = cos(q[4]), sp = sin(q[4]);\n"
            f"    const double cr = cos(q[5]), sr = sin(q[5]);\n"
            f"    /* R = Rz Ry Rx; world weight W = (0, 0, -mg); body-frame weight R^T W */\n"
            f"    const double R20 = -sp, R21 = cp * sr, R22 = cp * cr;\n"
            f"    const double W = {m * rover.ground.gravity!r};\n"
            f"    const double f0 = -W * R20, f1 = -W * R21, f2 = -W * R22;\n"
            f"    const double r0 = {dx!r}, r1 = {dy!r}, r2 = {dz!r};\n"
            f"    (void)cy; (void)sy;\n"
            f"    Q[3] += r1 * f2 - r2 * f1;\n    Q[4] += r2 * f0 - r0 * f2;\n    Q[5] += r0 * f1 - r1 * f0;"
        )
        return (Extension("gen_payload", body),), over
    if effect == "axle_play":
        body = (
            f"    for (int k = 0; k < 4; k++) {{\n"
            f"        const double th = q[19 + k], om = u[19 + k], pen = fabs(th) - {p['gap']!r};\n"
            f"        double tau = -0.002 * om;\n"
            f"        if (pen > 0.0) {{\n"
            f"            const double s = th > 0 ? 1.0 : -1.0;\n"
            f"            tau += -s * {p['stiffness']!r} * pow(pen, 1.5) * (1.0 + {p['hc']!r} * s * om);\n"
            f"        }}\n"
            f"        Q[19 + k] += tau;\n    }}"
        )
        return (Extension("gen_axle_play", body, replaces=("drive_motors",)),), {}
    if effect == "backlash":
        # the model's spring replaced by the same spring on a softly dead-zoned angle
        body = (
            f"    for (int j = 0; j < 8; j++) {{\n"
            f"        const double b = q[7 + j], g = {p['gap']!r};\n"
            f"        const double e = b - g * tanh(b / g);\n"
            f"        const double a = 2.0 * m0[j] / M_PI;\n"
            f"        Q[7 + j] += (a * atan(sharpness[j] * b) + k_spring[j] * b)\n"
            f"                    - (a * atan(sharpness[j] * e) + k_spring[j] * e);\n    }}"
        )
        return (Extension("gen_backlash", body),), {}
    if effect == "hinge_friction":
        body = (
            f"    for (int j = 0; j < 8; j++) {{\n"
            f"        const double w = u[7 + j];\n"
            f"        const double mag = {p['torque']!r} * (1.0 + 0.5 * exp(-(w / 0.02) * (w / 0.02)));\n"
            f"        Q[7 + j] -= mag * tanh(w / 0.01) + 0.002 * w;\n    }}"
        )
        return (Extension("gen_hinge_friction", body),), {}
    if effect == "damping":
        return (), {"s_structure.damping": rover.s_structure.damping * p["factor"]}
    if effect == "preloads":
        pre = rover.s_structure.preload
        names = [(w, tau) for w in WHEELS for tau in ("tau_1", "tau_2")]
        return (), {
            f"s_structure.preload.{w}.{tau}.m0": getattr(pre[w], tau).m0 * f
            for (w, tau), f in zip(names, p["factors"], strict=True)
        }
    if effect == "soft_floor":
        g = rover.ground
        return (), {
            "ground.stiffness": g.stiffness * p["stiffness_factor"],
            "ground.damping": g.damping * p["damping_factor"],
        }
    if effect == "tyre":
        # a progressive tyre, f = k1 d + k3 d^3, in series with the ground: bisection on the split
        contact = (
            f"    if (pen <= 0.0) return pen;\n"
            f"    double lo = 0.0, hi = pen;\n"
            f"    for (int it = 0; it < 60; it++) {{\n"
            f"        const double x = 0.5 * (lo + hi), d = pen - x;\n"
            f"        if (kg * pow(x, sigma) > {p['k1']!r} * d + {p['k3']!r} * d * d * d) hi = x; else "
            f"lo = x;\n"
            f"    }}\n"
            f"    const double x = 0.5 * (lo + hi), d = pen - x;\n"
            f"    const double kt = {p['k1']!r} + 3.0 * {p['k3']!r} * d * d, kx = kg * sigma * pow(x, "
            f"sigma - 1.0);\n"
            f"    *dpen *= kt / (kt + kx);\n"
            f"    pen = x;"
        )
        return (Extension("gen_tyre", "", contact=contact),), {}
    if effect == "steer_hub":
        body = (
            f"    for (int k = 0; k < 4; k++) {{\n"
            f"        const double a = q[15 + k], w = u[15 + k];\n"
            f"        Q[15 + k] += -{p['stiffness']!r} * a - {p['hub_damping']!r} * w - 0.01 * tanh(w / "
            f"0.05);\n    }}"
        )
        return (Extension("gen_steer_hub", body, replaces=("steer_motors",)),), {}
    if effect == "leg_flex":
        # series link spring, linear plus a stiffening cubic, solved by bisection
        body = (
            f"    for (int j = 0; j < 8; j++) {{\n"
            f"        const double b = q[7 + j], a = 2.0 * m0[j] / M_PI;\n"
            f"        double lo = b < 0 ? b : 0.0, hi = b < 0 ? 0.0 : b;\n"
            f"        for (int it = 0; it < 60; it++) {{\n"
            f"            const double s = 0.5 * (lo + hi), d = b - s;\n"
            f"            const double spring = a * atan(sharpness[j] * s) + k_spring[j] * s;\n"
            f"            const double link = {p['stiffness']!r} * d + {p['cubic']!r} * d * d * d;\n"
            f"            if (link - spring > 0.0) lo = s; else hi = s;  /* link - spring falls with s */\n"
            f"        }}\n"
            f"        const double s = 0.5 * (lo + hi);\n"
            f"        Q[7 + j] += (a * atan(sharpness[j] * b) + k_spring[j] * b) - (a * "
            f"atan(sharpness[j] * s) + k_spring[j] * s);\n"
            f"    }}"
        )
        return (Extension("gen_leg_flex", body),), {}
    if effect == "weak_drive":
        body = (
            f"    for (int k = 0; k < 4; k++)\n        Q[19 + k] -= {p['torque']!r} * tanh(u[19 + k] / 0.03);"
        )
        return (Extension("gen_weak_drive", body, replaces=("drive_motors",)),), {}
    if effect == "low_friction":
        f = rover.friction
        return (), {
            "friction.mu_static": f.mu_static * p["factor"],
            "friction.mu_kinetic": f.mu_kinetic * p["factor"],
        }
    raise ValueError(f"effect: {effect!r} has no form in the own simulator")


def _magnitudes(effect: str, rng) -> dict:
    """A random magnitude of the effect, within what a rig could have and a drop could show."""
    u = rng.uniform
    sign = rng.choice([-1.0, 1.0])
    table = {
        "none": lambda: {},
        "payload": lambda: {
            "mass": u(0.15, 0.45),
            "dx": u(-0.04, 0.04),
            "dy": u(-0.03, 0.03),
            "dz": u(0.0, 0.04),
            "box": [u(0.05, 0.12), u(0.05, 0.12), u(0.02, 0.06)],
        },
        "axle_play": lambda: {"gap": u(0.08, 0.4), "stiffness": u(2.0, 20.0), "hc": u(0.05, 0.3)},
        "backlash": lambda: {"gap": u(0.006, 0.03)},
        "cable": lambda: {"time_constant": u(0.01, 0.04)},
        "hinge_friction": lambda: {"torque": u(0.08, 0.3)},
        "damping": lambda: {"factor": float(np.exp(sign * u(math.log(2.5), math.log(5.0))))},
        "preloads": lambda: {
            "factors": list(u(0.65, 0.8) * u(0.95, 1.05, 8))
            if sign < 0
            else list(u(1.2, 1.4) * u(0.95, 1.05, 8))
        },
        "soft_floor": lambda: {"stiffness_factor": u(0.03, 0.2), "damping_factor": u(0.5, 2.0)},
        "tyre": lambda: {"k1": u(1.0e4, 4.0e4), "k3": u(1e8, 1e9), "tyre_damping": u(20.0, 80.0)},
        "steer_hub": lambda: {"stiffness": u(0.3, 2.0), "hub_damping": u(0.005, 0.03)},
        "leg_flex": lambda: {
            "stiffness": u(8.0, 30.0),
            "cubic": u(0.0, 3000.0),
            "flex_damping": u(0.005, 0.03),
        },
        "weak_drive": lambda: {"torque": u(0.15, 0.6)},
        "low_friction": lambda: {"factor": u(0.3, 0.5)},
    }
    return table[effect]()


def case_magnitudes(effect: str, seed: int) -> dict:
    """The magnitudes make_case draws for a case of this effect and seed (its stream's first draw):
    for studies of the same changes without making the case (archimede_fidelity.transfer)."""
    return _magnitudes(effect, np.random.default_rng(seed))


def _mujoco_params(effect: str, p: dict, rover) -> dict:
    """The magnitudes in the rig's own terms (archimede_fidelity.rig)."""
    if effect == "preloads":
        return {"preload_factors": p["factors"]}
    if effect == "damping":
        return {"damping": rover.s_structure.damping * p["factor"]}
    if effect == "hinge_friction":
        return {"frictionloss": p["torque"]}
    if effect == "soft_floor":  # a soil that stiffens over a depth inversely as soft
        return {"soil_width": SOIL_WIDTH / p["stiffness_factor"], "dampratio": p["damping_factor"]}
    if effect == "tyre":
        return {"stiffness": p["k1"], "tyre_damping": p["tyre_damping"]}
    if effect == "steer_hub":
        return {"steer_kp": p["stiffness"]}
    if effect == "weak_drive":
        return {"drive_limit": p["torque"]}
    if effect == "low_friction":
        return {"mu": rover.friction.mu_static * p["factor"]}
    return dict(p)


def simulate(simulator: str, effect: str, p: dict, initial: dict[str, float], rover):
    """(t, channels in the simulator's names) of one drop from rest at `initial`."""
    if simulator == "own":
        from archimede_sim.studies.scenarios import run_drop

        exts, over = _own_effect(effect, p, rover)
        r = run_drop(duration=DURATION, extensions=exts, overrides=over or None, initial=initial)
        return r.t, r.channels
    if simulator == "mujoco":
        return rig.drop(rover, initial, DURATION, effect, _mujoco_params(effect, p, rover))
    raise ValueError(f"simulator: must be 'own' or 'mujoco', got {simulator!r}")


def film(
    t_sim, sim: dict[str, np.ndarray], rng, nominal: dict[str, float], attitude: str = "horizontal"
) -> Recording:
    """The drop as a camera and an IMU would give it: a random rate and phase, a hang before the
    release, offsets of the filmed points, noise per channel."""
    from archimede_fidelity.recording import CHANNELS

    rate = float(rng.choice([100.0, 110.0, 120.0, 200.0, 240.0]))
    hang = rng.uniform(0.05, 0.3)
    t0 = rng.uniform(-1.0, 1.0)  # the recording's own clock origin
    frame = 1.0 / rate
    times = np.arange(-hang + rng.uniform(0, frame), t_sim[-1] - 1e-9, frame)
    noise = {
        "left_pin_z": rng.uniform(1e-4, 4e-4),
        "right_pin_z": rng.uniform(1e-4, 4e-4),
        "G_z": rng.uniform(1e-4, 4e-4),
        "pitch": rng.uniform(3e-4, 1.5e-3),
        "roll": rng.uniform(3e-4, 1.5e-3),
    }
    offsets = {
        "left_pin_z": rng.uniform(-0.008, 0.008),
        "right_pin_z": rng.uniform(-0.008, 0.008),
        "G_z": rng.uniform(-0.003, 0.003),
        "pitch": 0.0,
        "roll": 0.0,
    }
    channels = {}
    for name, sim_name in CHANNELS.items():
        z = np.interp(np.maximum(times, 0.0), t_sim, sim[sim_name])  # hanging still before the release
        channels[name] = z + offsets[name] + rng.normal(0.0, noise[name], times.size)
    scen = Scenario(attitude, {k: (v, TOLERANCE[k]) for k, v in nominal.items()}, {}, rate, "generated")
    return Recording(times + t0, channels, scen)


def nominal_release(attitude: str) -> dict[str, float]:
    """A set-up's nominal release state (G_z, pitch, roll; REP 103), before its set-up spread: the
    simulator's Table 2 attitude (its chi is the negative of the REP 103 pitch)."""
    from archimede_sim.studies.scenarios import DROP_ATTITUDES

    z, chi, psi = DROP_ATTITUDES[attitude]
    return {"G_z": z, "pitch": -chi, "roll": psi}


def make_case(name: str, simulator: str, effect: str, seed: int, rover) -> tuple[Recording, Recording, dict]:
    """(recording, two calibration recordings, a second recording, answer) of one concealed-effect case."""
    rng = np.random.default_rng(seed)
    nominal = nominal_release("horizontal")
    p = _magnitudes(effect, rng)

    def spread():
        return {k: v + rng.uniform(-TOLERANCE[k], TOLERANCE[k]) for k, v in nominal.items()}

    init = spread()
    t, ch = simulate(simulator, effect, p, init, rover)
    rec = film(t, ch, rng, nominal)
    cals, init_cals = [], []
    for _ in range(2):
        init_cals.append(spread())
        tc, chc = simulate(simulator, "none", {}, init_cals[-1], rover)
        cals.append(film(tc, chc, rng, nominal))
    init_2 = spread()
    t2, ch2 = simulate(simulator, effect, p, init_2, rover)
    second = film(t2, ch2, rng, nominal)
    answer = {
        "case": name,
        "simulator": simulator,
        "effect": effect,
        "magnitudes": p,
        "right": list(RIGHT[effect]),
        "initial": init,
        "calibration_initial": init_cals,
        "second_initial": init_2,
        "seed": seed,
    }
    return rec, cals, second, answer


def other_set_up(
    simulator: str, effect: str, p: dict, seed: int, rover, attitude: str = OTHER_ATTITUDE
) -> tuple[Recording, list[Recording], dict]:
    """The same rig and change dropped in another set-up (the skewed attitude loads the legs
    unevenly, so look-alikes show differently), with two calibration drops in that set-up:
    (recording, calibrations, their release states). Its own random stream, so the case's first
    set-up stays what it was."""
    rng = np.random.default_rng([seed, 1])
    nominal = nominal_release(attitude)

    def spread():
        return {k: v + rng.uniform(-TOLERANCE[k], TOLERANCE[k]) for k, v in nominal.items()}

    init = spread()
    rec = film(*simulate(simulator, effect, p, init, rover), rng, nominal, attitude)
    cals, inits = [], [init]
    for _ in range(2):
        inits.append(spread())
        cals.append(film(*simulate(simulator, "none", {}, inits[-1], rover), rng, nominal, attitude))
    return rec, cals, {"initial": inits[0], "calibration_initial": inits[1:]}


def write_case(
    folder: Path,
    answers: Path,
    name: str,
    simulator: str,
    effect: str,
    seed: int,
    rover,
    *,
    other_set_up_too: bool = True,
) -> Path:
    """The case's recording and calibrations under folder/name/, and (other_set_up_too) the same
    in the skewed set-up (recording_skewed.csv, calibration_skewed.csv, calibration2_skewed.csv);
    under answers/ (apart) its answer and a further recording of the same effect (the first
    set-up, another spread and noise) for checking a fitted model on data no fit saw."""
    from archimede_description.outputs import write_text

    rec, cals, second, answer = make_case(name, simulator, effect, seed, rover)
    case = Path(folder) / name
    write_recording(case / "recording.csv", rec)
    write_recording(case / "calibration.csv", cals[0])
    write_recording(case / "calibration2.csv", cals[1])
    if other_set_up_too:
        rec_b, cals_b, inits = other_set_up(simulator, effect, answer["magnitudes"], seed, rover)
        write_recording(case / f"recording_{OTHER_ATTITUDE}.csv", rec_b)
        write_recording(case / f"calibration_{OTHER_ATTITUDE}.csv", cals_b[0])
        write_recording(case / f"calibration2_{OTHER_ATTITUDE}.csv", cals_b[1])
        answer[OTHER_ATTITUDE] = inits
    write_recording(Path(answers) / f"{name}.second.csv", second)
    write_text(Path(answers) / f"{name}.json", json.dumps(answer, indent=2) + "\n")
    return case


def plan(n: int, seed: int) -> list[tuple[str, str, str, int]]:
    """n cases, half from each simulator, every effect once per simulator before any repeats, the
    rest no-effect cases, in a shuffled order: (name, simulator, effect, seed)."""
    rng = np.random.default_rng(seed)
    out = []
    for k, sim in enumerate(("own", "mujoco")):
        effects = [e for e in (OWN_EFFECTS if sim == "own" else MUJOCO_EFFECTS) if e != "none"]
        count = n // 2 + (n % 2 if k == 0 else 0)
        picks = list(rng.permutation(effects))[:count]
        picks += ["none"] * (count - len(picks))
        out += [(sim, e) for e in picks]
    order = rng.permutation(len(out))
    return [(f"case{i:02d}", out[j][0], out[j][1], int(rng.integers(0, 2**31))) for i, j in enumerate(order)]
