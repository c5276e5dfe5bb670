"""Odometry: least-squares twist with a slip residual, and the integrated pose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from archimede_kinematics.ik import InverseKinematics
from archimede_kinematics.model import Twist, default_model
from archimede_kinematics.modes import Mode
from archimede_kinematics.odometry import PoseIntegrator, TwistEstimator, WheelOdometry, planar_to_6x6

MODEL = default_model()
IK = InverseKinematics(MODEL)


def test_consistent_wheels_give_their_twist_and_no_residual():
    sol = IK.solve(Mode.GENERAL_ACKERMANN, Twist(0.1, 0.05, 0.2))
    fit = TwistEstimator(MODEL).fit(sol.steer, sol.rate)
    assert fit.twist.as_tuple() == pytest.approx(sol.realised.as_tuple(), abs=1e-12)
    assert fit.residual_rms < 1e-12


def test_a_slipping_wheel_raises_the_residual_and_the_covariance():
    est = TwistEstimator(MODEL)
    sol = IK.solve(Mode.GENERAL_ACKERMANN, Twist(0.2, 0.0, 0.0))
    clean = est.fit(sol.steer, sol.rate)
    rates = list(sol.rate)
    rates[0] *= 1.5  # fl spins faster than the ground moves
    slip = est.fit(sol.steer, rates)
    assert slip.residual_rms > 0.01 * MODEL.radius
    assert np.trace(slip.covariance) > 10 * np.trace(clean.covariance)


def test_a_full_circle_returns_to_the_start_and_grows_the_pose_covariance():
    pose = PoseIntegrator()
    cov = np.diag([1e-4, 1e-4, 1e-4])
    wz, steps = 0.5, 400
    dt = 2 * math.pi / wz / steps
    for _ in range(steps):
        pose.update(Twist(0.3, 0.0, wz), cov, dt)
    assert (pose.x, pose.y) == pytest.approx((0.0, 0.0), abs=1e-9)
    assert abs(pose.yaw) < 1e-9
    assert np.all(np.linalg.eigvalsh(pose.covariance) > 0)
    six = planar_to_6x6(pose.covariance)
    assert six[0] == pytest.approx(pose.covariance[0, 0]) and six[35] == pytest.approx(pose.covariance[2, 2])


def test_straight_line_integrates_along_the_heading():
    pose = PoseIntegrator()
    pose.yaw = math.pi / 2
    pose.update(Twist(1.0, 0.0, 0.0), np.zeros((3, 3)), 2.0)
    assert (pose.x, pose.y) == pytest.approx((0.0, 2.0), abs=1e-12)


def test_non_finite_measurements_are_refused():
    with pytest.raises(ValueError, match="finite"):
        TwistEstimator(MODEL).fit([0.0, 0.0, math.nan, 0.0], [1.0] * 4)


def _spin_up(odom: WheelOdometry, sol, late: float, gap: float, with_travel: bool) -> None:
    """From rest, the wheels jump to `sol`'s rates `late` s after a reading and are read again
    `gap` s after it: the encoders turned for gap - late seconds."""
    zero = [0.0] * 4
    odom.update(sol.steer, zero, 0.0, zero if with_travel else None)
    travel = [r * (gap - late) for r in sol.rate]
    odom.update(sol.steer, sol.rate, gap, travel if with_travel else None)


def test_the_encoders_give_an_interval_travel_exactly_however_sparse_the_readings():
    """A busy host reads the wheels 0.2 s apart while they spin up: the rates' trapezoid books half
    the interval at full speed, the encoders what the wheels turned."""
    sol = IK.solve(Mode.GENERAL_ACKERMANN, Twist(0.2, 0.0, 0.0))
    exact = 0.2 * (0.2 - 0.01)
    by_travel, by_rates = WheelOdometry(MODEL), WheelOdometry(MODEL)
    _spin_up(by_travel, sol, 0.01, 0.2, with_travel=True)
    _spin_up(by_rates, sol, 0.01, 0.2, with_travel=False)
    assert by_travel.pose.x == pytest.approx(exact, rel=1e-9)
    assert by_rates.pose.x == pytest.approx(0.2 * 0.1, rel=1e-9)  # the fallback: trapezoid


def test_an_in_place_turn_read_sparsely_is_booked_by_its_encoders():
    sol = IK.solve(Mode.IN_PLACE, Twist(0.0, 0.0, 0.3))
    odom = WheelOdometry(MODEL)
    _spin_up(odom, sol, 0.05, 0.15, with_travel=True)
    assert odom.pose.yaw == pytest.approx(0.3 * 0.10, rel=1e-9)


def test_an_encoder_reset_between_readings_falls_back_to_the_rates():
    """A rebooted drive motor reports its position within one turn again: a jump no wheel can turn
    in the interval is not travel."""
    sol = IK.solve(Mode.GENERAL_ACKERMANN, Twist(0.2, 0.0, 0.0))
    odom = WheelOdometry(MODEL)
    odom.update(sol.steer, sol.rate, 0.0, [10.0] * 4)
    odom.update(sol.steer, sol.rate, 0.01, [10.0 - 2 * math.pi] * 4)
    assert odom.pose.x == pytest.approx(0.2 * 0.01, rel=1e-9)


def test_positions_that_stand_still_while_the_rates_turn_are_not_travel():
    """A source that fills the wheels' positions with zeros (no encoder) and their rates with
    motion: the rates are believed."""
    sol = IK.solve(Mode.GENERAL_ACKERMANN, Twist(0.2, 0.0, 0.0))
    odom = WheelOdometry(MODEL)
    for k in range(11):
        odom.update(sol.steer, sol.rate, 0.05 * k, [0.0] * 4)
    assert odom.pose.x == pytest.approx(0.2 * 0.5, rel=1e-9)


@pytest.mark.parametrize("travel", [[0.0, 0.0, math.nan, 0.0], [0.0, 0.0, 0.0], [math.inf] * 4])
def test_bad_encoder_angles_are_refused_and_move_nothing(travel):
    sol = IK.solve(Mode.GENERAL_ACKERMANN, Twist(0.2, 0.0, 0.0))
    odom = WheelOdometry(MODEL)
    odom.update(sol.steer, sol.rate, 0.0, [0.0] * 4)
    with pytest.raises(ValueError, match="wheel travel"):
        odom.update(sol.steer, sol.rate, 0.1, travel)
    assert odom.pose.x == 0.0
