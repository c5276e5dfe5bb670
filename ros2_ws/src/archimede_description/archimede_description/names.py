"""Wheel order and joint names, defined once for the whole stack.

The authors' own code used three different wheel orders (kinematics fl, fr, bl, br; actuators
br, fr, bl, fl; simulator fr, br, fl, bl); here every array indexed by wheel uses WHEELS.
"""

WHEELS: tuple[str, ...] = ("fl", "fr", "rl", "rr")


def steer_joint(wheel: str) -> str:
    """Name of the steering joint of a wheel (JointState, URDF): steer_fl, ..."""
    return f"steer_{wheel}"


def drive_joint(wheel: str) -> str:
    """Name of the wheel-spin joint of a wheel: wheel_fl, ..."""
    return f"wheel_{wheel}"


STEER_JOINTS: tuple[str, ...] = tuple(steer_joint(w) for w in WHEELS)
DRIVE_JOINTS: tuple[str, ...] = tuple(drive_joint(w) for w in WHEELS)
JOINT_NAMES: tuple[str, ...] = STEER_JOINTS + DRIVE_JOINTS

FRAME_ODOM = "odom"
FRAME_BASE = "base_link"
