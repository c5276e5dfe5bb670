"""An independent drop rig: the rover in MuJoCo, built from the rover description alone.

Why a second simulator: the fidelity tool must be proven on recordings made with effects it never
wrote, by a simulator whose model form it does not share, as a real rig never matches a model's
form. This one shares no code with archimede_sim's model, its extensions or the catalog:
  - MuJoCo's own multibody dynamics, its soft contact of cylinder wheels on a plane (solref /
    solimp, not eq. 7) and its own friction cone (not Makkar's law);
  - the S-structures as a preload that saturates linearly (a stiff lock spring up to the preload,
    then the linear spring), not eq. 1's atan;
  - the bogie differential as an equality constraint between two hinges;
  - servo-held steer and drive joints (position and velocity actuators with torque limits);
  - effects in realistic forms: a payload as a welded body with its own inertia, axle play as a
    Hertzian gap contact, backlash as a soft dead zone, a series-elastic cable as a true state,
    hinge friction as MuJoCo's frictionloss, tyres as sprung and damped hub slides, a flexible
    module as a sprung hinge half way along it, a weak drive as an actuator force limit.
Outputs at 1 ms: the channels of a recording (archimede_fidelity.recording.CHANNELS).
"""

from __future__ import annotations

import math

import numpy as np

SIGNS = {"fl": (-1, 1), "fr": (1, 1), "rl": (-1, -1), "rr": (1, -1)}  # (right +1, front +1)
WHEELS = ("fl", "fr", "rl", "rr")
# s: the S-structures' lock spring (eq. 1's slope at zero, 7800-13300 N m/rad) is applied explicitly,
# so the step must resolve it: at 2e-4 s the module joints chattered at the step rate (their angle's
# step-to-step change flipped sign at 56-68 % of steps, out of lock 54-84 % of the rest) and the legs
# folded 12 % further at impact than a converged run; at 1e-4 s they rest in lock and the peak fold is
# within 1 % of a 2.5e-5 s run (test_fid_independence)
TIMESTEP = 1e-4
OUTPUT = 1e-3
CONTACT_TIMECONST = 0.004  # s: MuJoCo's contact stiffness, as stiff as the time step allows (2 steps)
# The floor outranks the tyres (MJCF priority), so its solref / solimp / friction are the contact's:
# without it MuJoCo averages them with the tyre geoms' defaults, which halved every floor change.

EFFECTS = (
    "none",
    "payload",
    "axle_play",
    "backlash",
    "cable",
    "hinge_friction",
    "damping",
    "preloads",
    "soft_floor",
    "tyre",
    "steer_hub",
    "leg_flex",
    "weak_drive",
    "low_friction",
)


def _quat_x(angle):
    return f"{math.cos(angle / 2)} {math.sin(angle / 2)} 0 0"


def _inertia(it, sx=1, sy=1):
    return f"{it.xx} {it.yy} {it.zz} {it.xy * sx * sy} {it.xz * sx} {it.yz * sy}"


def quat_zyx(yaw, pitch, roll):
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    return [
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    ]


def mjcf(rover, effect: str = "none", p: dict | None = None) -> str:
    """The rover's MJCF with `effect` built in (parameters `p`)."""
    p = p or {}
    b, m1, m2, w = rover.bogie, rover.modules.module_1, rover.modules.module_2, rover.wheel
    c = rover.chassis.inertia
    R, half = rover.geometry.wheel_radius, rover.geometry.wheel_width / 2
    chassis = f"{c.yy} {c.xx} {c.zz} {-c.xy} {c.yz} {-c.xz}"  # leg axes (x right, y forward) -> body axes
    damping = p.get("damping", rover.s_structure.damping)
    friction = p.get("frictionloss", 0.0)
    mu = p.get("mu", rover.friction.mu_static)  # MuJoCo takes the larger of the two geoms' frictions
    legs = {"l": "", "r": ""}
    for wheel in WHEELS:
        sx, sy = SIGNS[wheel]
        side = "r" if sx > 0 else "l"
        slides = ""
        if effect == "tyre":
            kt, ct = p["stiffness"], p["tyre_damping"]
            slides = (
                f'<joint name="tyre_y_{wheel}" type="slide" axis="0 1 0" stiffness="{kt}" damping="{ct}"/>'
                f'<joint name="tyre_z_{wheel}" type="slide" axis="0 0 1" stiffness="{kt}" damping="{ct}"/>'
            )
        wheel_body = f"""
                <body name="wheel_{wheel}" pos="{{wpos}}" quat="{_quat_x(sy * b.inclination)}">
                  {slides}
                  <joint name="steer_{wheel}" type="hinge" axis="0 0 1" damping="0.01"/>
                  <joint name="spin_{wheel}" type="hinge" axis="-1 0 0"/>
                  <inertial pos="0 0 0" mass="{w.mass}" fullinertia="{_inertia(w.inertia)}"/>
                  <geom name="tyre_{wheel}" type="cylinder" size="{R} {half}" quat="0.70710678 0 0.70710678 0"
                        contype="1" conaffinity="0" condim="3" friction="{mu} 0.005 0.0001"/>
                </body>"""
        wpos = (sx * w.offset[0], sy * w.offset[1], w.offset[2])
        if effect == "leg_flex":  # a sprung hinge half way to the wheel, about the module's own axis
            mid = tuple(v / 2 for v in wpos)
            inner = wheel_body.replace("{wpos}", " ".join(str(v / 2) for v in wpos))
            wheel_part = f"""
              <body name="flex_{wheel}" pos="{mid[0]} {mid[1]} {mid[2]}">
                <joint name="flex_{wheel}" type="hinge" axis="1 0 0" stiffness="{p["stiffness"]}"
                    damping="{p["flex_damping"]}"/>
                <inertial pos="0 0 0" mass="0.002" diaginertia="1e-6 1e-6 1e-6"/>
                {inner}
              </body>"""
        else:
            wheel_part = wheel_body.replace("{wpos}", " ".join(str(v) for v in wpos))
        legs[side] += f"""
          <body name="m1_{wheel}" pos="0 {sy * b.hinge_length} {-b.hinge_height}"
              quat="{_quat_x(-sy * b.inclination)}">
            <joint name="beta1_{wheel}" type="hinge" axis="1 0 0" damping="{damping}"
                frictionloss="{friction}"/>
            <inertial pos="{sx * m1.com[0]} {sy * m1.com[1]} {m1.com[2]}" mass="{m1.mass}"
                fullinertia="{_inertia(m1.inertia, sx, sy)}"/>
            <body name="m2_{wheel}" pos="0 {sy * m1.length} 0">
              <joint name="beta2_{wheel}" type="hinge" axis="1 0 0" damping="{damping}"
                  frictionloss="{friction}"/>
              <inertial pos="{sx * m2.com[0]} {sy * m2.com[1]} {m2.com[2]}" mass="{m2.mass}"
                  fullinertia="{_inertia(m2.inertia, sx, sy)}"/>
              {wheel_part}
            </body>
          </body>"""
    bogies = ""
    for side, sx in (("l", -1), ("r", 1)):
        bogies += f"""
        <body name="bogie_{side}" pos="0 {-sx * b.offset_x} 0"
            quat="{math.cos(-math.pi / 4)} 0 0 {math.sin(-math.pi / 4)}">
          <joint name="phi_{side}" type="hinge" axis="1 0 0"/>
          <inertial pos="0 0 {b.cm_distance}" mass="{b.mass}" fullinertia="{_inertia(b.inertia, sx)}"/>
          {legs[side]}
        </body>"""
    payload = ""
    if effect == "payload":
        m, (a, bb, cc) = p["mass"], p["box"]
        ixx, iyy, izz = m * (bb * bb + cc * cc) / 12, m * (a * a + cc * cc) / 12, m * (a * a + bb * bb) / 12
        payload = (
            f'<body name="payload" pos="{p["dx"]} {p["dy"]} {p["dz"]}">'
            f'<inertial pos="0 0 0" mass="{m}" diaginertia="{ixx} {iyy} {izz}"/></body>'
        )
    stall = rover.motors.model("steer").stall_torque
    drive_limit = p.get("drive_limit", rover.motors.model("drive").stall_torque)
    steer_kp = p.get("steer_kp", 20.0)
    actuators = ""
    for wheel in WHEELS:
        actuators += (
            f'<position name="steer_{wheel}" joint="steer_{wheel}" kp="{steer_kp}" kv="0.05" '
            f'forcelimited="true" forcerange="{-stall} {stall}"/>'
        )
        if effect != "axle_play":
            actuators += (
                f'<velocity name="drive_{wheel}" joint="spin_{wheel}" kv="3" forcelimited="true" '
                f'forcerange="{-drive_limit} {drive_limit}"/>'
            )
    # A soft floor is a soil: its impedance rises from almost nothing at first touch to MuJoCo's
    # stiff contact over `soil_width` of sinkage, so the wheels sink progressively (mm, not the
    # micrometres a longer time constant alone gives a constraint held at impedance 0.99).
    soil = p.get("soil_width")
    solimp = f"0.001 0.99 {soil} 0.5 1" if soil else "0.95 0.99 0.001"
    dampratio = p.get("dampratio", 1.0)
    return f"""<mujoco>
  <option timestep="{TIMESTEP}" gravity="0 0 {-rover.ground.gravity}" integrator="implicitfast"
      cone="elliptic"/>
  <compiler angle="radian"/>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="3 3 0.1" contype="0" conaffinity="1" condim="3" priority="1"
          friction="{mu} 0.005 0.0001" solref="{CONTACT_TIMECONST} {dampratio}" solimp="{solimp}"/>
    <body name="chassis">
      <freejoint name="base"/>
      <inertial pos="0 0 0" mass="{rover.chassis.mass}" fullinertia="{chassis}"/>
      {payload}
      {bogies}
    </body>
  </worldbody>
  <equality><joint joint1="phi_l" joint2="phi_r" polycoef="0 -1 0 0 0"/></equality>
  <actuator>{actuators}</actuator>
</mujoco>"""


def _euler_zyx(quat):
    w, x, y, z = quat
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    return pitch, roll


def drop(
    rover, initial: dict[str, float], duration: float, effect: str = "none", p: dict | None = None,
    joints: bool = False,
):
    """A drop from rest at `initial` (G_z, pitch, roll; REP 103), `duration` s: (t, channels); with
    `joints`, also "beta": the eight module-joint angles (fl1, fl2, fr1, ..., rr2) at every step."""
    import mujoco

    if effect not in EFFECTS:
        raise ValueError(f"effect: must be one of {EFFECTS}, got {effect!r}")
    p = dict(p or {})
    model = mujoco.MjModel.from_xml_string(mjcf(rover, effect, p))
    data = mujoco.MjData(model)
    data.qpos[0:3] = (0.0, 0.0, initial["G_z"])
    data.qpos[3:7] = quat_zyx(0.0, initial["pitch"], initial["roll"])
    mujoco.mj_forward(model, data)
    ss = rover.s_structure
    m0 = np.array([getattr(ss.preload[wh], tau).m0 for wh in WHEELS for tau in ("tau_1", "tau_2")])
    m0 = m0 * np.asarray(p.get("preload_factors", np.ones(8)))
    lock = (
        2.0 * m0 * ss.sharpness / math.pi
    )  # the lock spring's slope: eq. 1's at zero, then a hard saturation
    k = ss.stiffness
    beta_q = np.array([model.joint(f"beta{i}_{wh}").qposadr[0] for wh in WHEELS for i in (1, 2)])
    beta_v = np.array([model.joint(f"beta{i}_{wh}").dofadr[0] for wh in WHEELS for i in (1, 2)])
    spin_q = np.array([model.joint(f"spin_{wh}").qposadr[0] for wh in WHEELS])
    spin_v = np.array([model.joint(f"spin_{wh}").dofadr[0] for wh in WHEELS])
    cable = np.zeros(8)  # the cable's transmitted preload torque (effect "cable"): a state of its own
    bodies = {n: model.body(n).id for n in ("chassis", "bogie_l", "bogie_r")}
    n_out = int(round(duration / OUTPUT))
    per = int(round(OUTPUT / TIMESTEP))
    out = {name: np.empty(n_out + 1) for name in ("Bl_z", "Br_z", "G_z", "pitch", "roll")}

    def record(i):
        out["G_z"][i] = data.xpos[bodies["chassis"], 2]
        out["Bl_z"][i] = data.xpos[bodies["bogie_l"], 2]
        out["Br_z"][i] = data.xpos[bodies["bogie_r"], 2]
        out["pitch"][i], out["roll"][i] = _euler_zyx(data.xquat[bodies["chassis"]])

    record(0)
    steps = []
    for i in range(1, n_out + 1):
        for _ in range(per):
            beta = data.qpos[beta_q]
            if joints:
                steps.append(beta.copy())
            if effect == "backlash":  # a soft dead zone: the spring sees beta less the gap, smoothly
                g = p["gap"]
                beta = beta - g * np.tanh(beta / g)
            target = np.clip(lock * beta, -m0, m0)
            if effect == "cable":  # the preload follows through an elastic cable with its own lag
                cable += (target - cable) * (TIMESTEP / p["time_constant"])
                target = cable
            torque = -target - k * beta
            data.qfrc_applied[:] = 0.0
            data.qfrc_applied[beta_v] = torque
            if effect == "axle_play":  # the held motor shaft meets the wheel across a Hertzian gap
                th, om = data.qpos[spin_q], data.qvel[spin_v]
                pen = np.maximum(np.abs(th) - p["gap"], 0.0)
                data.qfrc_applied[spin_v] = (
                    -np.sign(th) * p["stiffness"] * pen**1.5 * (1 + p["hc"] * np.sign(th) * om) - 0.002 * om
                )
            mujoco.mj_step(model, data)
        if not np.all(np.isfinite(data.qpos)):
            raise FloatingPointError(f"the MuJoCo rig went non-finite at t = {i * OUTPUT:.3f} s ({effect})")
        record(i)
    if joints:
        out["beta"] = np.array(steps)
    return np.arange(n_out + 1) * OUTPUT, out
