"""What the live view draws, without ROS: link transforms from joint positions, paths, attitude.

The robot state publisher's job (robot_state_publisher is not on PyPI): the steer and wheel
joints come from the driver's /joint_states (what the motors measure), the passive joints (the
bogie, the eight S-structure joints) from the simulator's /ground_truth/joint_states when one
runs; a joint nobody reports stays at 0, and the view says which are missing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from archimede_description import topics
from archimede_description.frames import Pose
from archimede_description.names import DRIVE_JOINTS, PASSIVE_JOINTS, STEER_JOINTS
from archimede_description.robot import RobotModel

MOTOR_JOINTS = frozenset(STEER_JOINTS + DRIVE_JOINTS)
GROUND_TRUTH_PREFIX = "ground_truth/"  # the simulator's twin of the link tree in /tf
TOPICS = {
    "description": topics.ROBOT_DESCRIPTION, "tf": topics.TF, "tf_static": topics.TF_STATIC,
    "joints": "/view/joint_states", "attitude": "/view/attitude",
    "odom_path": "/view/odom_path", "ground_truth_path": "/view/ground_truth_path",
}
PATH_STEP_M = 0.01  # a path grows by a pose once the rover moved this far...
PATH_STEP_RAD = math.radians(2.0)  # ...or turned this much


class JointBoard:
    """The latest position and velocity of every joint, by who is trusted to report it."""

    def __init__(self, model: RobotModel):
        self.model = model
        self.order = tuple(j.name for j in model.movable())  # the view's joint order
        self.position = {name: 0.0 for name in self.order}
        self.velocity = {name: 0.0 for name in self.order}
        self.reported: set[str] = set()
        self.refused = 0  # samples with a non-finite value or mismatched arrays

    def _take(self, names, positions, velocities, allowed: frozenset[str]) -> None:
        if len(positions) != len(names) or (len(velocities) not in (0, len(names))):
            self.refused += 1
            return
        for k, name in enumerate(names):
            if name not in allowed or name not in self.position:
                continue
            p = float(positions[k])
            v = float(velocities[k]) if velocities else 0.0
            if not (math.isfinite(p) and math.isfinite(v)):
                self.refused += 1
                continue
            self.position[name], self.velocity[name] = p, v
            self.reported.add(name)

    def motors(self, names, positions, velocities) -> None:
        """The driver's /joint_states: steer and wheel joints."""
        self._take(names, positions, velocities, MOTOR_JOINTS)

    def passive(self, names, positions, velocities) -> None:
        """The simulator's /ground_truth/joint_states: bogie and leg joints (its steer and wheel
        values are the simulated shafts; the driver's readings of them win)."""
        self._take(names, positions, velocities, frozenset(PASSIVE_JOINTS))

    def missing(self) -> list[str]:
        return [n for n in self.order if n not in self.reported]

    def poses(self) -> list[tuple[str, str, Pose]]:
        """(parent, child, child in parent) of every non-fixed joint, at the latest positions."""
        q = self.model.positions(self.position)
        return [(j.parent, j.child, j.pose(q[j.name])) for j in self.model.joints if j.kind != "fixed"]


def fixed_poses(model: RobotModel) -> list[tuple[str, str, Pose]]:
    """(parent, child, pose) of the fixed joints: /tf_static."""
    return [(j.parent, j.child, j.pose()) for j in model.joints if j.kind == "fixed"]


def roll_pitch_yaw(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """Z-Y-X Euler angles of a quaternion [rad]: roll about x, pitch about y, yaw about z."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


@dataclass
class _Sample:
    x: float
    y: float
    z: float
    yaw: float


class PathTrail:
    """A path of poses, one added per PATH_STEP of motion, the oldest dropped beyond `length`."""

    def __init__(self, length: int):
        if length < 2:
            raise ValueError(f"a path needs at least 2 poses, got {length}")
        self.length = length
        self.poses: list[tuple[float, float, float, tuple[float, float, float, float]]] = []
        self._last: _Sample | None = None
        self.changed = False

    def add(self, position: tuple[float, float, float],
            orientation: tuple[float, float, float, float]) -> None:
        if not all(math.isfinite(c) for c in (*position, *orientation)):
            return
        yaw = roll_pitch_yaw(*orientation)[2]
        last = self._last
        if last is not None and math.hypot(position[0] - last.x, position[1] - last.y) < PATH_STEP_M \
                and abs(math.remainder(yaw - last.yaw, 2 * math.pi)) < PATH_STEP_RAD:
            return
        self._last = _Sample(*position, yaw)
        self.poses.append((*position, orientation))
        del self.poses[:-self.length]
        self.changed = True
