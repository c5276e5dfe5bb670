"""Driving modes as the core sees them, without importing the message package.

The integer values equal the archimede_msgs/DriveCommand constants (a test checks that), so the
node can pass a message's `mode` straight through while the core stays free of ROS.
"""

from __future__ import annotations

from enum import IntEnum

from archimede_description.inputs import shown


class Mode(IntEnum):
    CAR_LIKE = 0
    SYMMETRIC_ACKERMANN = 1
    GENERAL_ACKERMANN = 2
    PARALLEL = 3
    LATERAL = 4
    IN_PLACE = 5
    OUTER_ACKERMANN = 6
    INNER_ACKERMANN = 7


def parse_mode(text: str | int) -> Mode:
    """A mode from its name (any case, '-' or '_') or its integer; ValueError names the choices."""
    if isinstance(text, int) and not isinstance(text, bool):
        try:
            return Mode(text)
        except ValueError:
            pass
    elif isinstance(text, str):
        key = text.strip().upper().replace("-", "_")
        if key.isascii() and key.isdigit() and len(key) <= 3:
            return parse_mode(int(key))
        if key in Mode.__members__:
            return Mode[key]
    choices = ", ".join(m.name for m in Mode)
    raise ValueError(f"unknown mode {shown(text)} (choose from {choices})")
