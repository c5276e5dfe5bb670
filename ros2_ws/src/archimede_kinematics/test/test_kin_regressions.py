"""Known pitfalls of existing four-wheel-steering code, one case each."""

from __future__ import annotations

import math

import pytest

from archimede_kinematics.ik import InverseKinematics, Limit
from archimede_kinematics.model import Twist, default_model
from archimede_kinematics.modes import Mode, parse_mode

MODEL = default_model()
IK = InverseKinematics(MODEL)


def test_car_like_turn_on_the_spot_has_finite_rates_and_pivots_on_the_rear_axle():
    # The authors' library replaced vx == 0 by 1e9 in car-like mode.
    sol = IK.solve(Mode.CAR_LIKE, Twist(0.0, 0.0, 0.4))
    assert all(math.isfinite(r) and abs(r) <= MODEL.max_wheel_rate for r in sol.rate)
    assert sol.icr == pytest.approx((-MODEL.half_wheelbase, 0.0))
    assert sol.realised.wz == pytest.approx(0.4)
    assert sol.steer[2] == pytest.approx(0.0) and sol.steer[3] == pytest.approx(0.0)  # rear straight


def test_all_zero_command_stops_and_keeps_the_steering():
    hold = (-0.3, 0.4, 0.2, -0.1)
    for mode in Mode:
        sol = IK.solve(mode, Twist(), hold=hold)
        assert sol.rate == (0.0, 0.0, 0.0, 0.0)
        assert sol.steer == hold
        assert sol.icr is None and not sol.modified


def test_a_held_steering_outside_the_stops_is_brought_inside():
    sol = IK.solve(Mode.GENERAL_ACKERMANN, Twist(), hold=(3.0, -3.0, 3.0, -3.0))
    assert sol.steer == (MODEL.upper[0], MODEL.lower[1], MODEL.upper[2], MODEL.lower[3])


def test_command_exactly_on_a_limit_is_realised_unmodified():
    # Car-like left turn whose ICR puts fl exactly on its upper end-stop.
    a, h = MODEL.half_wheelbase, MODEL.half_track
    radius = h + 2 * a / math.tan(MODEL.upper[0])
    wz = 0.1
    sol = IK.solve(Mode.CAR_LIKE, Twist(radius * wz, 0.0, wz))
    assert sol.feasible and not sol.modified and sol.limit == Limit.NONE
    assert sol.steer[0] == pytest.approx(MODEL.upper[0], abs=1e-12)
    assert sol.steer[0] <= MODEL.upper[0]
    # A hair beyond: the ICR stops on the limit, and the report names fl's upper stop.
    sol = IK.solve(Mode.CAR_LIKE, Twist(radius * wz * 0.999, 0.0, wz))
    assert not sol.feasible and sol.modified
    assert (sol.limiting_wheel, sol.limit) == ("fl", Limit.STEER_UPPER)
    assert sol.steer[0] == pytest.approx(MODEL.upper[0], abs=1e-9) and sol.steer[0] <= MODEL.upper[0]
    assert sol.icr[1] == pytest.approx(radius, rel=1e-6)


@pytest.mark.parametrize("mode", list(Mode))
def test_reversing_direction_reverses_the_wheels_without_turning_them_round(mode):
    cmd = Twist(0.15, 0.05, 0.2)
    fwd = IK.solve(mode, cmd)
    back = IK.solve(mode, Twist(-cmd.vx, -cmd.vy, -cmd.wz))
    assert back.steer == pytest.approx(fwd.steer, abs=1e-12)
    assert back.rate == pytest.approx(tuple(-r for r in fwd.rate), abs=1e-12)


def test_in_place_rotation_about_the_centre():
    sol = IK.solve(Mode.IN_PLACE, Twist(0.3, 0.2, 0.5))
    assert sol.icr == pytest.approx((0.0, 0.0))
    assert sol.limit == Limit.MODE and "linear.x" in sol.reason and "linear.y" in sol.reason
    speeds = {round(abs(r), 12) for r in sol.rate}
    assert len(speeds) == 1


def test_lateral_puts_every_wheel_across():
    sol = IK.solve(Mode.LATERAL, Twist(0.0, 0.2, 0.0))
    assert all(abs(abs(s) - math.pi / 2) < 1e-12 for s in sol.steer)
    assert sol.realised.vy == pytest.approx(0.2) and sol.feasible


def test_parallel_never_rotates_and_reports_a_dropped_yaw_rate():
    sol = IK.solve(Mode.PARALLEL, Twist(0.2, 0.05, 0.3))
    assert sol.realised.wz == 0.0 and sol.icr is None
    assert len(set(sol.steer)) == 1
    assert sol.modified and not sol.feasible and "angular.z" in sol.reason


def test_symmetric_ackermann_icr_on_the_centre_line():
    sol = IK.solve(Mode.SYMMETRIC_ACKERMANN, Twist(0.2, 0.0, 0.1))
    assert sol.icr[0] == pytest.approx(0.0, abs=1e-12)
    assert sol.steer[0] == pytest.approx(-sol.steer[2]) and sol.steer[1] == pytest.approx(-sol.steer[3])


def test_inner_ackermann_icr_on_the_front_axle_and_outer_stays_outward():
    inner = IK.solve(Mode.INNER_ACKERMANN, Twist(0.2, 0.0, 0.1))
    assert inner.icr[0] == pytest.approx(MODEL.half_wheelbase)
    assert inner.steer[0] == pytest.approx(0.0) and inner.steer[1] == pytest.approx(0.0)
    outer = IK.solve(Mode.OUTER_ACKERMANN, Twist(0.0, 0.0, 0.3))  # a pivot: not outward
    assert abs(outer.icr[1]) >= MODEL.half_track * (1 - 1e-9)
    assert not outer.feasible and outer.modified


def test_non_finite_twist_is_an_error_naming_the_field():
    with pytest.raises(ValueError, match="angular.z"):
        IK.solve(Mode.GENERAL_ACKERMANN, Twist(0.1, 0.0, math.nan))


def test_mode_names_parse_and_bad_names_list_the_choices():
    assert parse_mode("general-ackermann") == Mode.GENERAL_ACKERMANN
    assert parse_mode("3") == Mode.PARALLEL and parse_mode(5) == Mode.IN_PLACE
    with pytest.raises(ValueError, match="CAR_LIKE"):
        parse_mode("drift")


def test_core_enums_match_the_messages():
    from archimede_msgs.msg import DriveCommand, KinematicsStatus

    for mode in Mode:
        assert getattr(DriveCommand, mode.name) == mode.value
    for limit in Limit:
        assert getattr(KinematicsStatus, f"LIMIT_{limit.name}") == limit.value


def test_the_core_does_not_import_ros():
    import subprocess
    import sys

    code = ("import sys, archimede_kinematics.ik, archimede_kinematics.controller, "
            "archimede_kinematics.odometry; bad = [m for m in sys.modules if m.startswith(('rclpy', "
            "'archimede_msgs'))]; print(bad); sys.exit(1 if bad else 0)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0


def test_wheels_tied_for_fastest_land_exactly_on_the_rate_limit():
    # Found by the batch test: scaling by max/|fastest| left a tied wheel one ulp over the limit.
    import numpy as np

    rng = np.random.default_rng(11)
    for mode in Mode:
        for vx, vy, wz in rng.uniform(-1.0, 1.0, size=(300, 3)):
            sol = IK.solve(mode, Twist(float(vx), float(vy), float(wz)))
            assert max(abs(r) for r in sol.rate) <= MODEL.max_wheel_rate


def _narrow_rover(limit: float):
    from archimede_description import load_rover, with_overrides
    from archimede_kinematics.model import model_from_rover

    keys = {}
    for w in ("fl", "fr", "rl", "rr"):
        keys[f"steering.limits.{w}.lower"] = -limit
        keys[f"steering.limits.{w}.upper"] = limit
    return model_from_rover(with_overrides(load_rover(), keys))


def test_when_no_heading_fits_at_all_the_rover_stops_and_says_which_wheel():
    model = _narrow_rover(1.0)  # no wheel reaches 90 degrees: LATERAL is impossible
    sol = InverseKinematics(model).solve(Mode.LATERAL, Twist(0.0, 0.2, 0.0), hold=(0.3, 0.3, 0.3, 0.3))
    assert sol.rate == (0.0,) * 4 and sol.steer == (0.3, 0.3, 0.3, 0.3)
    assert not sol.feasible and sol.modified and "stopped" in sol.reason
    assert sol.limiting_wheel == "fl" and sol.limit in (Limit.STEER_LOWER, Limit.STEER_UPPER)


def test_another_rover_description_is_honoured_everywhere():
    import numpy as np

    model = _narrow_rover(0.4)
    ik = InverseKinematics(model)
    rng = np.random.default_rng(5)
    for mode in Mode:
        for vx, vy, wz in rng.uniform(-0.5, 0.5, size=(100, 3)):
            sol = ik.solve(mode, Twist(float(vx), float(vy), float(wz)))
            assert all(model.lower[i] <= sol.steer[i] <= model.upper[i] for i in range(4))
            t = sol.realised
            for i in range(4):  # still one rigid-body motion: no wheel slides sideways
                ux, uy = model.wheel_velocity(i, t.vx, t.vy, t.wz)
                assert abs(-math.sin(sol.steer[i]) * ux + math.cos(sol.steer[i]) * uy) < 1e-9


@pytest.mark.parametrize("twist", [Twist(0.0, 0.25, -0.25), Twist(0.3, 0.0, 1.2), Twist(0.0, 0.4, 0.0)])
def test_mirror_symmetric_commands_report_the_same_whatever_their_size(twist):
    # Found by hypothesis: fl and fr overrun equally and round-off picked a different one per scale.
    for mode in Mode:
        small = IK.solve(mode, twist)
        big = IK.solve(mode, Twist(twist.vx * 9, twist.vy * 9, twist.wz * 9))
        assert big.steer == pytest.approx(small.steer, abs=1e-12)
        assert big.limiting_wheel == small.limiting_wheel or big.limit == Limit.WHEEL_RATE


def test_rate_scaling_never_turns_a_near_straight_rotation_into_a_translation():
    """Found by hypothesis: the straight-line test used the twist before rate scaling."""
    slow = IK.solve(Mode.CAR_LIKE, Twist(0.25, 0.0, 1e-12))
    fast = IK.solve(Mode.CAR_LIKE, Twist(0.75, 0.0, 3e-12))
    assert fast.limit == Limit.WHEEL_RATE
    assert (slow.icr is None) == (fast.icr is None)
