"""The rover as a tree of links and joints, built from the rover description, and its URDF.

Why here: the URDF is one more view of the one rover file, so it is generated from it (never
written by hand) at the bottom of the stack, where the viewer's state publisher, a full ROS
install's robot_state_publisher and anyone reading `/robot_description` get the same tree.

The tree follows the simulator's Kane model link for link (docs/sim-model.md): chassis, a bogie
per side hinged about the lateral axis, per leg module 1 and module 2 on the two S-structure
joints, then the steering joint through the wheel centre and the wheel's axle. The chassis, the
steer and the wheel links use REP 103 axes (x forward, y left, z up); the bogie and module links
keep the axes their data were measured in ("leg axes": x to the rover's right, y forward), so
their offsets and inertias are used as they stand in the file. Joint names are the simulator's
coordinate names (names.PASSIVE_JOINTS) and the driver's (steer_fl .., wheel_fl ..).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

from archimede_description.frames import (
    Pose,
    Vector,
    axis_angle,
    matmul,
    matrix_rpy,
    rot_x,
    rot_z,
    rpy_matrix,
)
from archimede_description.names import (
    BOGIE_JOINT,
    FRAME_BASE,
    FRAME_CHASSIS,
    WHEELS,
    drive_joint,
    leg_joint,
    steer_joint,
)

# Which side and end each wheel is at: (+1 right / -1 left, +1 front / -1 rear), as the Kane
# model's leg axes count them.
WHEEL_SIDES = {"fl": (-1, 1), "fr": (1, 1), "rl": (-1, -1), "rr": (1, -1)}
SIDES = {"left": -1, "right": 1}
BOGIE_MIMIC = f"{BOGIE_JOINT}_left"  # the left bogie turns by -phi (the coupling lever)
LEG_AXES = (0.0, 0.0, -math.pi / 2)  # rpy of leg axes in REP 103 axes


@dataclass(frozen=True)
class Origin:
    xyz: Vector = (0.0, 0.0, 0.0)
    rpy: Vector = (0.0, 0.0, 0.0)

    def pose(self) -> Pose:
        return Pose(rpy_matrix(self.rpy), self.xyz)


@dataclass(frozen=True)
class Inertial:
    mass: float
    origin: Origin
    # ixx, iyy, izz, ixy, ixz, iyz about the centre of mass, in the origin's axes
    inertia: tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class Visual:
    shape: str  # box (size x y z), cylinder (radius, length along z)
    size: tuple[float, ...]
    origin: Origin
    material: str


@dataclass(frozen=True)
class Link:
    name: str
    inertial: Inertial | None = None
    visuals: tuple[Visual, ...] = ()


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str  # fixed, revolute, continuous
    parent: str
    child: str
    origin: Origin
    axis: Vector = (1.0, 0.0, 0.0)
    limits: tuple[float, float, float, float] | None = None  # lower, upper [rad], effort [N m], velocity
    mimic: tuple[str, float] | None = None  # (joint, multiplier)

    def pose(self, position: float = 0.0) -> Pose:
        """The child frame in the parent's at this joint position [rad]."""
        fixed = self.origin.pose()
        if self.kind == "fixed" or position == 0.0:
            return fixed
        return Pose(matmul(fixed.rotation, axis_angle(self.axis, position)), fixed.translation)


MATERIALS = {"body": "0.8 0.8 0.8 1", "leg": "0.2 0.4 0.8 1", "tyre": "0.1 0.1 0.1 1", "marker": "1 0.5 0 1"}


@dataclass(frozen=True)
class RobotModel:
    name: str
    links: tuple[Link, ...]
    joints: tuple[Joint, ...]

    @property
    def root(self) -> str:
        return self.links[0].name

    def movable(self) -> tuple[Joint, ...]:
        """Joints that take a position (mimic joints follow theirs)."""
        return tuple(j for j in self.joints if j.kind != "fixed" and j.mimic is None)

    def positions(self, known: dict[str, float]) -> dict[str, float]:
        """Every non-fixed joint's position: known ones, mimics from theirs, the rest at 0."""
        out = {j.name: float(known.get(j.name, 0.0))
               for j in self.joints if j.kind != "fixed" and j.mimic is None}
        for j in self.joints:
            if j.mimic is not None:
                out[j.name] = out.get(j.mimic[0], 0.0) * j.mimic[1]
        return out

    def link_poses(self, known: dict[str, float] | None = None) -> dict[str, Pose]:
        """Every link's frame in the root's, at these joint positions (others at 0)."""
        q = self.positions(known or {})
        poses = {self.root: Pose()}
        for j in self.joints:  # parents come before children (built in that order)
            poses[j.child] = poses[j.parent] @ j.pose(q.get(j.name, 0.0))
        return poses

    def urdf(self) -> str:
        return _urdf(self)


def _along(d: Vector) -> Vector:
    """rpy turning z onto the direction of d (for a cylinder or box drawn along a segment)."""
    n = math.sqrt(sum(c * c for c in d))
    x, y, z = (c / n for c in d)
    return (-math.asin(max(-1.0, min(1.0, y))), math.atan2(x, z), 0.0)


def _bar(start: Vector, end: Vector, thickness: float, material: str) -> Visual:
    d = tuple(e - s for s, e in zip(start, end, strict=True))
    length = math.sqrt(sum(c * c for c in d))
    mid = tuple((s + e) / 2.0 for s, e in zip(start, end, strict=True))
    return Visual("box", (thickness, thickness, length), Origin(mid, _along(d)), material)


def _inertia(it, mirror_x: bool = False, mirror_y: bool = False) -> tuple[float, ...]:
    """A measured inertia in a mirrored body: the products across a mirrored axis change sign
    (the same rule the simulator applies)."""
    sx, sy = (-1 if mirror_x else 1), (-1 if mirror_y else 1)
    return (it.xx, it.yy, it.zz, it.xy * sx * sy, it.xz * sx, it.yz * sy)


def robot_model(rover) -> RobotModel:
    """The rover's link tree from its description (all lengths, masses and limits from `rover`)."""
    g, b = rover.geometry, rover.bogie
    bar = g.wheel_width / 4.0  # drawing thickness of bogies and modules
    links: list[Link] = [Link(FRAME_BASE)]
    joints: list[Joint] = []
    chassis_box = Visual("box", (2.0 * b.hinge_length, 2.0 * b.offset_x, 2.0 * b.hinge_height),
                         Origin(), "body")
    links.append(Link(FRAME_CHASSIS, Inertial(rover.chassis.mass, Origin(rpy=LEG_AXES),
                                              _inertia(rover.chassis.inertia)), (chassis_box,)))
    joints.append(Joint("chassis", "fixed", FRAME_BASE, FRAME_CHASSIS, Origin()))  # placed below
    for side, sx in SIDES.items():
        bogie = f"bogie_{side}"
        links.append(Link(bogie, Inertial(b.mass, Origin((0.0, 0.0, b.cm_distance)),
                                          _inertia(b.inertia, mirror_x=sx < 0)),
                          (_bar((0.0, -b.hinge_length, -b.hinge_height),
                                (0.0, b.hinge_length, -b.hinge_height), bar, "leg"),
                           _bar((0.0, 0.0, 0.0), (0.0, 0.0, -b.hinge_height), bar, "leg"))))
        joints.append(Joint(BOGIE_JOINT if sx > 0 else BOGIE_MIMIC, "continuous", FRAME_CHASSIS, bogie,
                            Origin((0.0, -sx * b.offset_x, 0.0), LEG_AXES), (1.0, 0.0, 0.0),
                            mimic=None if sx > 0 else (BOGIE_JOINT, -1.0)))
        for w in WHEELS:
            wx, wy = WHEEL_SIDES[w]
            if wx != sx:
                continue
            _leg(rover, w, wx, wy, bogie, bar, links, joints)
    model = RobotModel(rover.name or "archimede", tuple(links), tuple(joints))
    # base_link: the centre of the four wheel contact points with every joint at 0, chassis axes.
    poses = model.link_poses()
    centres = [poses[f"wheel_{w}"].translation for w in WHEELS]
    contact = tuple(sum(c[i] for c in centres) / len(centres) for i in range(3))
    offset = (-contact[0], -contact[1], -(contact[2] - g.wheel_radius))
    joints[0] = Joint("chassis", "fixed", FRAME_BASE, FRAME_CHASSIS, Origin(offset))
    return RobotModel(model.name, tuple(links), tuple(joints))


def _leg(rover, w: str, sx: int, sy: int, bogie: str, bar: float, links: list, joints: list) -> None:
    g, b, wh = rover.geometry, rover.bogie, rover.wheel
    m1, m2 = rover.modules.module_1, rover.modules.module_2
    mod1, mod2, steer, wheel = f"module1_{w}", f"module2_{w}", f"steer_{w}", f"wheel_{w}"
    centre = (sx * wh.offset[0], sy * wh.offset[1], wh.offset[2])  # in module 2
    links.append(Link(mod1, Inertial(m1.mass, Origin((sx * m1.com[0], sy * m1.com[1], m1.com[2])),
                                     _inertia(m1.inertia, sx < 0, sy < 0)),
                      (_bar((0.0, 0.0, 0.0), (0.0, sy * m1.length, 0.0), bar, "leg"),)))
    joints.append(Joint(leg_joint(w, 1), "continuous", bogie, mod1,
                        Origin((0.0, sy * b.hinge_length, -b.hinge_height), (-sy * b.inclination, 0.0, 0.0))))
    links.append(Link(mod2, Inertial(m2.mass, Origin((sx * m2.com[0], sy * m2.com[1], m2.com[2])),
                                     _inertia(m2.inertia, sx < 0, sy < 0)),
                      (_bar((0.0, 0.0, 0.0), centre, bar, "leg"),)))
    joints.append(Joint(leg_joint(w, 2), "continuous", mod1, mod2, Origin((0.0, sy * m1.length, 0.0))))
    # The steering axis is vertical at rest (the module's inclination undone) and passes through
    # the wheel centre; the steer frame turns back from leg axes to REP 103.
    hub = matrix_rpy(matmul(rot_x(sy * b.inclination), rot_z(math.pi / 2)))
    limit = rover.steering.limits[w]
    motors = rover.motors
    links.append(Link(steer))
    joints.append(Joint(steer_joint(w), "revolute", mod2, steer, Origin(centre, hub), (0.0, 0.0, 1.0),
                        (limit.lower, limit.upper, motors.model("steer").stall_torque,
                         rover.steering.max_rate)))
    tyre = Visual("cylinder", (g.wheel_radius, g.wheel_width), Origin(rpy=(math.pi / 2, 0.0, 0.0)), "tyre")
    spoke = Visual("box", (2.0 * g.wheel_radius, g.wheel_width * 1.1, bar), Origin(), "marker")
    links.append(Link(wheel, Inertial(wh.mass, Origin(rpy=LEG_AXES), _inertia(wh.inertia)), (tyre, spoke)))
    joints.append(Joint(drive_joint(w), "continuous", steer, wheel, Origin(), (0.0, 1.0, 0.0),
                        (-math.inf, math.inf, motors.model("drive").stall_torque,
                         rover.steering.max_wheel_rate)))


def _f(v: float) -> str:
    return repr(float(v))


def _vec(v) -> str:
    return " ".join(_f(c) for c in v)


def _origin(o: Origin) -> str:
    return f'<origin xyz="{_vec(o.xyz)}" rpy="{_vec(o.rpy)}"/>'


def _urdf(model: RobotModel) -> str:
    out = ['<?xml version="1.0"?>',
           "<!-- Generated from the Archimede rover description (archimede_description.robot);",
           "     do not edit: change the rover file and regenerate. -->",
           f"<robot name={quoteattr(model.name)}>"]
    for name, rgba in MATERIALS.items():
        out.append(f'  <material name="{name}"><color rgba="{rgba}"/></material>')
    for link in model.links:
        out.append(f"  <link name={quoteattr(link.name)}>")
        if link.inertial is not None:
            i = link.inertial
            ixx, iyy, izz, ixy, ixz, iyz = i.inertia
            out += ["    <inertial>", f"      {_origin(i.origin)}", f'      <mass value="{_f(i.mass)}"/>',
                    f'      <inertia ixx="{_f(ixx)}" ixy="{_f(ixy)}" ixz="{_f(ixz)}" iyy="{_f(iyy)}" '
                    f'iyz="{_f(iyz)}" izz="{_f(izz)}"/>', "    </inertial>"]
        for v in link.visuals:
            geometry = (f'<box size="{_vec(v.size)}"/>' if v.shape == "box"
                        else f'<cylinder radius="{_f(v.size[0])}" length="{_f(v.size[1])}"/>')
            out += ["    <visual>", f"      {_origin(v.origin)}", f"      <geometry>{geometry}</geometry>",
                    f'      <material name="{v.material}"/>', "    </visual>"]
        out.append("  </link>")
    for j in model.joints:
        out.append(f"  <joint name={quoteattr(j.name)} type=\"{j.kind}\">")
        out += [f'    <parent link="{j.parent}"/>', f'    <child link="{j.child}"/>',
                f"    {_origin(j.origin)}"]
        if j.kind != "fixed":
            out.append(f'    <axis xyz="{_vec(j.axis)}"/>')
        if j.limits is not None:
            lower, upper, effort, velocity = j.limits
            bounds = f'lower="{_f(lower)}" upper="{_f(upper)}" ' if j.kind == "revolute" else ""
            out.append(f'    <limit {bounds}effort="{_f(effort)}" velocity="{_f(velocity)}"/>')
        if j.mimic is not None:
            out.append(f'    <mimic joint="{j.mimic[0]}" multiplier="{_f(j.mimic[1])}"/>')
        out.append("  </joint>")
    out.append("</robot>")
    return "\n".join(out) + "\n"


def urdf_text(rover=None) -> str:
    """The URDF of a rover (default: the description in use)."""
    if rover is None:
        from archimede_description.rover import load_rover

        rover = load_rover()
    return robot_model(rover).urdf()
