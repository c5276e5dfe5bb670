"""Where a re-simulation starts, and what its report says of it, from the recording alone."""

from __future__ import annotations

import numpy as np

from archimede_description import STEER_JOINTS
from archimede_fidelity.drive_log import Drive, Series
from archimede_fidelity.resim import LATE_POSE_S, initial_state, start_notes


def _drive(truth_from: float, speed: float = 0.0) -> Drive:
    t = np.arange(0.0, 3.0, 0.01)
    joints = Series(t, {f"{j}.position": np.zeros(t.size) for j in STEER_JOINTS})
    tt = t[t >= truth_from]
    zeros = np.zeros(tt.size)
    truth = Series(tt, {"x": speed * tt, "y": zeros, "z": zeros + 0.2, "yaw": zeros, "pitch": zeros,
                        "roll": zeros, "vx": zeros + speed, "vy": zeros, "wz": zeros})
    return Drive(source="synthetic", command_topic=None, commands=None, wheel_commands=None,
                 joint_states=joints, odom=None, imu=None, ground_truth=truth, kinematics_mode=None,
                 scenario=None, scenario_source="none", time_base="stamps",
                 log_to_stack=(np.zeros(0), np.zeros(0)))


def test_a_ground_truth_that_begins_with_the_recording_starts_it_silently():
    init = initial_state(_drive(0.0))
    assert init["pose_time"] == init["time"] == 0.0 and start_notes(init) == []


def test_a_ground_truth_that_begins_late_is_said_to_and_by_how_much():
    """The recorder heard the simulator's truth only 1.87 s after the driver's first reading (the
    demo's recording before sim serve put its node up first): the start pose came from a rover
    already driving, 4 cm down the road, and the report said nothing of it."""
    init = initial_state(_drive(1.87, speed=0.2))
    assert init["pose_time"] - init["time"] > LATE_POSE_S
    late, moving = start_notes(init)
    assert "ground truth 1.87 s after the recording's first state" in late
    assert "starts in motion (0.200" in moving
