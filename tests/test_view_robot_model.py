"""The URDF the view draws is the simulator's rover: same links, same joints, same places.

The URDF text is parsed back (as robot_state_publisher or Foxglove would read it), posed at random
joint values by its own joint origins and axes, and compared with the compiled Kane model's wheel
centres, steer frames and every body's centre of mass at the same coordinates.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from archimede_description import WHEELS, load_rover
from archimede_description.frames import Pose, axis_angle, matmul, rpy_matrix
from archimede_description.names import PASSIVE_JOINTS
from archimede_description.robot import urdf_text
from archimede_sim.model import derive
from archimede_sim.model.runtime import Model
from archimede_sim.plant.engine import rotation_zyx
from archimede_sim.studies.terrain import Terrain

# Body order of the model's mass_centres(): chassis, then per side (left, right) its bogie and
# each of its legs' module 1, module 2, wheel.
BODIES = ["chassis", "bogie_left", "module1_fl", "module2_fl", "wheel_fl", "module1_rl", "module2_rl",
          "wheel_rl", "bogie_right", "module1_fr", "module2_fr", "wheel_fr", "module1_rr", "module2_rr",
          "wheel_rr"]


def _floats(text: str) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split())


def _pose_urdf(text: str, q: dict[str, float]) -> tuple[dict[str, Pose], dict[str, tuple]]:
    """Link poses in base_link from the URDF text alone, and each link's inertial origin."""
    root = ET.fromstring(text)
    joints = root.findall("joint")
    values = dict(q)
    for j in joints:
        mimic = j.find("mimic")
        if mimic is not None:
            values[j.get("name")] = values.get(mimic.get("joint"), 0.0) * float(mimic.get("multiplier"))
    poses = {"base_link": Pose()}
    pending = list(joints)
    while pending:
        for j in list(pending):
            parent, child = j.find("parent").get("link"), j.find("child").get("link")
            if parent not in poses:
                continue
            o = j.find("origin")
            fixed = Pose(rpy_matrix(_floats(o.get("rpy"))), _floats(o.get("xyz")))
            angle = values.get(j.get("name"), 0.0) if j.get("type") != "fixed" else 0.0
            axis = _floats(j.find("axis").get("xyz")) if j.find("axis") is not None else (1.0, 0.0, 0.0)
            poses[child] = poses[parent] @ Pose(matmul(fixed.rotation, axis_angle(axis, angle)),
                                                fixed.translation)
            pending.remove(j)
    inertial = {link.get("name"): _floats(link.find("inertial/origin").get("xyz"))
                for link in root.findall("link") if link.find("inertial") is not None}
    return poses, inertial


def test_passive_joint_names_are_the_simulators_coordinates():
    assert list(PASSIVE_JOINTS) == list(derive.COORDINATES[6:15])


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_urdf_poses_match_the_kane_model(seed):
    rover = load_rover()
    model = Model(rover, Terrain.flat())
    q = np.random.default_rng(seed).uniform(-0.6, 0.6, derive.N_DOF)
    named = {name: float(q[i]) for i, name in enumerate(derive.COORDINATES) if i >= 6}
    poses, inertial = _pose_urdf(urdf_text(rover), named)
    chassis = poses["chassis"]
    r_world = rotation_zyx(q[3], q[4], q[5])

    def world(p):  # a base_link point in the simulator's world, through the chassis frame
        local = np.array(chassis.rotation).T @ (np.array(p) - np.array(chassis.translation))
        return r_world @ local + q[0:3]

    wheels = model.wheel_kinematics(q)
    for k, w in enumerate(WHEELS):
        assert world(poses[f"wheel_{w}"].translation) == pytest.approx(wheels[k, 0:3], abs=1e-12)
        steer_axes = wheels[k, 3:12].reshape(3, 3)  # columns: the steer frame's axes (x right, y forward)
        ours = r_world @ np.array(chassis.rotation).T @ np.array(poses[f"steer_{w}"].rotation)
        assert ours[:, 0] == pytest.approx(steer_axes[:, 1], abs=1e-12)  # REP 103 x: forward
        assert ours[:, 1] == pytest.approx(-steer_axes[:, 0], abs=1e-12)  # y: left
        assert ours[:, 2] == pytest.approx(steer_axes[:, 2], abs=1e-12)
    centres = model.mass_centres(q)
    for i, body in enumerate(BODIES):
        assert world(poses[body].point(inertial[body])) == pytest.approx(centres[i], abs=1e-12), body


def test_a_wrong_joint_value_is_seen():
    """The comparison can fail: the URDF posed with one leg joint off does not match the model."""
    rover = load_rover()
    model = Model(rover, Terrain.flat())
    q = np.zeros(derive.N_DOF)
    poses, _ = _pose_urdf(urdf_text(rover), {"beta_fl_2": 0.05})
    chassis = poses["chassis"]
    wheel = np.array(poses["wheel_fl"].translation) - np.array(chassis.translation)
    ours = np.array(chassis.rotation).T @ wheel
    assert np.abs(ours - model.wheel_kinematics(q)[0, 0:3]).max() > 1e-3
