"""The URDF generated from the rover description: a valid tree whose numbers come from the file."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import pytest

from archimede_description import JOINT_NAMES, WHEELS, load_rover, with_overrides
from archimede_description.frames import matrix_rpy, quaternion, rpy_matrix
from archimede_description.names import PASSIVE_JOINTS
from archimede_description.robot import robot_model, urdf_text


def _parse(text: str):
    root = ET.fromstring(text)
    links = [link.get("name") for link in root.findall("link")]
    joints = {j.get("name"): j for j in root.findall("joint")}
    return root, links, joints


def test_urdf_is_one_tree_rooted_at_base_link():
    _, links, joints = _parse(urdf_text(load_rover()))
    assert len(set(links)) == len(links)
    children = [j.find("child").get("link") for j in joints.values()]
    parents = {j.find("parent").get("link") for j in joints.values()}
    assert sorted(children) == sorted(set(links) - {"base_link"})  # every link but the root has one parent
    assert parents <= set(links)


def test_urdf_names_every_driver_and_simulator_joint():
    _, _, joints = _parse(urdf_text(load_rover()))
    for name in JOINT_NAMES + PASSIVE_JOINTS:
        assert name in joints, name
    assert joints["phi_left"].find("mimic").get("joint") == "phi"
    assert float(joints["phi_left"].find("mimic").get("multiplier")) == -1.0


def test_steer_limits_are_the_descriptions():
    rover = load_rover()
    _, _, joints = _parse(urdf_text(rover))
    for w in WHEELS:
        limit = joints[f"steer_{w}"].find("limit")
        assert float(limit.get("lower")) == rover.steering.limits[w].lower
        assert float(limit.get("upper")) == rover.steering.limits[w].upper


def test_base_link_sits_at_the_contact_centre_and_follows_the_file():
    """Wheel centres sit a wheel radius above base_link, around it; a longer wheel offset moves them."""
    rover = load_rover()
    poses = robot_model(rover).link_poses()
    centres = [poses[f"wheel_{w}"].translation for w in WHEELS]
    for i in range(2):
        assert abs(sum(c[i] for c in centres)) < 1e-12
    for c in centres:
        assert c[2] == pytest.approx(rover.geometry.wheel_radius)
    longer = with_overrides(rover, {"wheel.offset": [rover.wheel.offset[0], rover.wheel.offset[1] + 0.05,
                                                     rover.wheel.offset[2]]})
    moved = robot_model(longer).link_poses()
    base = poses["wheel_fl"].translation[0] - poses["wheel_rl"].translation[0]
    grown = moved["wheel_fl"].translation[0] - moved["wheel_rl"].translation[0]
    # the offset is along module 2, which leans by the bogie's inclination
    assert grown - base == pytest.approx(2 * 0.05 * math.cos(rover.bogie.inclination))


def test_a_joint_position_moves_only_its_subtree():
    model = robot_model(load_rover())
    rest = model.link_poses()
    bent = model.link_poses({"beta_fl_1": 0.3})
    assert bent["wheel_fl"].translation != pytest.approx(rest["wheel_fl"].translation)
    for w in ("fr", "rl", "rr"):
        assert bent[f"wheel_{w}"].translation == pytest.approx(rest[f"wheel_{w}"].translation)
    # the coupled bogies: +phi on the right is -phi on the left, so the two sides pitch opposite
    # ways, the left at +phi as the right at -phi
    up, down = model.link_poses({"phi": 0.2}), model.link_poses({"phi": -0.2})
    assert (up["wheel_fl"].translation[2] - rest["wheel_fl"].translation[2]) * (
        up["wheel_fr"].translation[2] - rest["wheel_fr"].translation[2]) < 0.0
    assert up["wheel_fl"].translation[2] == pytest.approx(down["wheel_fr"].translation[2], abs=1e-12)


@pytest.mark.parametrize("rpy", [(0.1, -0.2, 0.3), (-1.0, 1.2, -2.9), (3.0, 0.0, 0.0)])
def test_rpy_and_quaternion_round_trip(rpy):
    r = rpy_matrix(rpy)
    assert sum(rpy_matrix(matrix_rpy(r)), ()) == pytest.approx(sum(r, ()))
    x, y, z, w = quaternion(r)
    assert math.isclose(x * x + y * y + z * z + w * w, 1.0)
    assert w >= 0.0
