"""M(q) and F(q, u) against an independent implementation: MuJoCo on an equivalent MJCF model.

The MJCF is built here from the rover description alone (not from the derivation). MuJoCo's free
joint velocity is [world linear velocity, body angular velocity], the same as the model's first six
generalised speeds; the two bogie hinges are mapped to phi (right) and -phi (left). So
M = T^T M_mj T and F = -T^T qfrc_bias at random states.
"""

import math

import numpy as np
import pytest

from archimede_description import WHEELS, load_rover
from archimede_sim.model.runtime import NDOF, NX, Model
from archimede_sim.studies.terrain import Terrain

mujoco = pytest.importorskip("mujoco")

SIGNS = {"fl": (-1, 1), "fr": (1, 1), "rl": (-1, -1), "rr": (1, -1)}  # (right +1, front +1)


def _quat_x(angle):
    return f"{math.cos(angle / 2)} {math.sin(angle / 2)} 0 0"


def _inertia(it, sx=1, sy=1):
    """fullinertia "xx yy zz xy xz yz" of a body mirrored by sx (x -> -x) and sy (y -> -y)."""
    return f"{it.xx} {it.yy} {it.zz} {it.xy * sx * sy} {it.xz * sx} {it.yz * sy}"


def _mjcf(rover):
    b, m1, m2, w = rover.bogie, rover.modules.module_1, rover.modules.module_2, rover.wheel
    c = rover.chassis.inertia
    # chassis inertia is given in leg axes (x right, y forward): in REP 103 body axes xx <-> yy
    chassis = f"{c.yy} {c.xx} {c.zz} {-c.xy} {c.yz} {-c.xz}"
    legs = {"l": "", "r": ""}
    for wheel in WHEELS:
        sx, sy = SIGNS[wheel]
        side = "r" if sx > 0 else "l"
        legs[side] += f"""
          <body name="m1_{wheel}" pos="0 {sy * b.hinge_length} {-b.hinge_height}"
                quat="{_quat_x(-sy * b.inclination)}">
            <joint name="beta1_{wheel}" type="hinge" axis="1 0 0"/>
            <inertial pos="{sx * m1.com[0]} {sy * m1.com[1]} {m1.com[2]}" mass="{m1.mass}"
                      fullinertia="{_inertia(m1.inertia, sx, sy)}"/>
            <body name="m2_{wheel}" pos="0 {sy * m1.length} 0">
              <joint name="beta2_{wheel}" type="hinge" axis="1 0 0"/>
              <inertial pos="{sx * m2.com[0]} {sy * m2.com[1]} {m2.com[2]}" mass="{m2.mass}"
                        fullinertia="{_inertia(m2.inertia, sx, sy)}"/>
              <body name="wheel_{wheel}" pos="{sx * w.offset[0]} {sy * w.offset[1]} {w.offset[2]}"
                    quat="{_quat_x(sy * b.inclination)}">
                <joint name="steer_{wheel}" type="hinge" axis="0 0 1"/>
                <joint name="spin_{wheel}" type="hinge" axis="-1 0 0"/>
                <inertial pos="0 0 0" mass="{w.mass}" fullinertia="{_inertia(w.inertia)}"/>
              </body>
            </body>
          </body>"""
    bogies = ""
    for side, sx in (("l", -1), ("r", 1)):
        # leg axes: x right = -y_B, y forward = x_B: a -90 degree turn about z
        bogies += f"""
        <body name="bogie_{side}" pos="0 {-sx * b.offset_x} 0"
              quat="{math.cos(-math.pi / 4)} 0 0 {math.sin(-math.pi / 4)}">
          <joint name="phi_{side}" type="hinge" axis="1 0 0"/>
          <inertial pos="0 0 {b.cm_distance}" mass="{b.mass}" fullinertia="{_inertia(b.inertia, sx)}"/>
          {legs[side]}
        </body>"""
    return f"""<mujoco>
  <option gravity="0 0 {-rover.ground.gravity}"/>
  <compiler angle="radian"/>
  <worldbody>
    <body name="chassis">
      <freejoint name="base"/>
      <inertial pos="0 0 0" mass="{rover.chassis.mass}" fullinertia="{chassis}"/>
      {bogies}
    </body>
  </worldbody>
</mujoco>"""


def _quat_zyx(yaw, pitch, roll):
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    return [cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr]


def test_mass_matrix_and_bias_forces_match_mujoco():
    rover = load_rover()
    mj = mujoco.MjModel.from_xml_string(_mjcf(rover))
    data = mujoco.MjData(mj)
    model = Model(rover, Terrain.flat(-50.0, half_size=1.0), joint_damping=np.zeros(8))
    # our speed index -> (mujoco dof, sign)
    T = np.zeros((mj.nv, NDOF))
    T[0:6, 0:6] = np.eye(6)
    T[mj.joint("phi_r").dofadr[0], 6] = 1.0
    T[mj.joint("phi_l").dofadr[0], 6] = -1.0
    qmap = []  # (mujoco qpos index, our q index, sign)
    for k, w in enumerate(WHEELS):
        for name, idx in ((f"beta1_{w}", 7 + 2 * k), (f"beta2_{w}", 8 + 2 * k), (f"steer_{w}", 15 + k),
                          (f"spin_{w}", 19 + k)):
            T[mj.joint(name).dofadr[0], idx] = 1.0
            qmap.append((mj.joint(name).qposadr[0], idx))
    ss = rover.s_structure
    m0 = np.array([getattr(ss.preload[w], t).m0 for w in WHEELS for t in ("tau_1", "tau_2")])
    rng = np.random.default_rng(2024)
    for _ in range(10):
        x = np.zeros(NX)
        x[:NDOF] = rng.normal(0.0, 0.4, NDOF)
        x[2] = 1.0
        x[NDOF:] = rng.normal(0.0, 1.0, NDOF)
        M, f = model.mass_and_force(x)
        beta = x[7:15]
        f[7:15] -= -(2 * m0 / np.pi) * np.arctan(ss.sharpness * beta) - ss.stiffness * beta  # springs out

        qpos = np.zeros(mj.nq)
        qpos[0:3] = x[0:3]
        qpos[3:7] = _quat_zyx(*x[3:6])
        qpos[mj.joint("phi_r").qposadr[0]] = x[6]
        qpos[mj.joint("phi_l").qposadr[0]] = -x[6]
        for adr, idx in qmap:
            qpos[adr] = x[idx]
        data.qpos[:] = qpos
        data.qvel[:] = T @ x[NDOF:]
        mujoco.mj_forward(mj, data)
        full = np.zeros((mj.nv, mj.nv))
        mujoco.mj_fullM(mj, data, full)
        assert np.allclose(T.T @ full @ T, M, rtol=1e-9, atol=1e-12)
        assert np.allclose(-T.T @ data.qfrc_bias, f, rtol=1e-8, atol=1e-10)
