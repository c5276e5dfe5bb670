"""The Archimede rover description: wheel and joint names, and the one validated rover file.

Everything else in the stack sits above this package; it imports nothing from them.
"""

from archimede_description.names import (
    DRIVE_JOINTS,
    JOINT_NAMES,
    STEER_JOINTS,
    WHEELS,
    drive_joint,
    steer_joint,
)
from archimede_description.rover import (
    DescriptionError,
    Rover,
    default_description_path,
    load_rover,
    with_overrides,
)

__all__ = [
    "DRIVE_JOINTS",
    "JOINT_NAMES",
    "STEER_JOINTS",
    "WHEELS",
    "DescriptionError",
    "Rover",
    "default_description_path",
    "drive_joint",
    "load_rover",
    "steer_joint",
    "with_overrides",
]
