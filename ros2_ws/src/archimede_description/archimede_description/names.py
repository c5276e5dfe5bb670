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

# The passive joints, named as the simulator's coordinates: the bogie angle phi (the right bogie
# turns by +phi, the left by -phi), then per wheel the two S-structure joints (bogie -> module 1,
# module 1 -> module 2). Only a simulator measures them; the URDF and /tf use these names.
BOGIE_JOINT = "phi"


def leg_joint(wheel: str, index: int) -> str:
    """Name of S-structure joint 1 (bogie -> module 1) or 2 (module 1 -> module 2) of a leg."""
    return f"beta_{wheel}_{index}"


PASSIVE_JOINTS: tuple[str, ...] = (BOGIE_JOINT,) + tuple(leg_joint(w, i) for w in WHEELS for i in (1, 2))

FRAME_ODOM = "odom"
FRAME_BASE = "base_link"
FRAME_CHASSIS = "chassis"  # the chassis' centre of mass, base_link's axes
