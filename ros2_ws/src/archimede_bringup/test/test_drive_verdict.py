"""`drive --report --ground-truth` fails when what it shows did not happen (the demo's closed-loop
step stands on it): a rover that did not move, did not turn, or whose odometry disagrees."""

import pytest

from archimede_bringup.drive import Pose2D, report, verdict

COMMAND = {"vx": 0.2, "vy": 0.0, "wz": 0.1, "duration": 3.0}


def _summary(truth_end: Pose2D, odom_end: Pose2D) -> dict:
    origin = Pose2D(0.0, 0.0, 0.0)
    return report(COMMAND, (origin, odom_end), (origin, truth_end))


def test_a_drive_that_did_what_was_commanded_passes():
    assert verdict(COMMAND, _summary(Pose2D(0.59, 0.09, 0.3), Pose2D(0.60, 0.09, 0.305)), 3.0) == []


@pytest.mark.parametrize("truth, odom, complaint", [
    # the stack never drove:
    (Pose2D(0.00002, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0), "moved 0.000 m of the 0.600 m"),
    (Pose2D(0.59, 0.0, 0.0), Pose2D(0.59, 0.0, 0.0), "turned 0.000 rad of the 0.300 rad"),
    (Pose2D(0.59, 0.09, 0.3), Pose2D(0.30, 0.05, 0.3), "odometry says 0.304 m"),
    (Pose2D(0.59, 0.09, 0.3), Pose2D(0.60, 0.09, 0.5), "odometry says 0.500 rad"),
])
def test_what_did_not_happen_is_named(truth, odom, complaint):
    problems = verdict(COMMAND, _summary(truth, odom), 3.0)
    assert any(complaint in p for p in problems), problems


def test_the_commanded_motion_is_over_the_simulated_time():
    """A stack on a slow machine lives fewer simulated seconds: 0.3 m in 1.5 simulated s is a drive."""
    summary = _summary(Pose2D(0.29, 0.02, 0.15), Pose2D(0.29, 0.02, 0.15))
    assert verdict(COMMAND, summary, 1.5) == []
    assert verdict(COMMAND, summary, 3.0) != []
