"""The drive loop: steer-before-drive, timeout, rejection, mode changes, wind-up."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from archimede_kinematics.controller import CommandError, ControllerConfig, DriveController
from archimede_kinematics.ik import Limit
from archimede_kinematics.model import Twist, default_model
from archimede_kinematics.modes import Mode

MODEL = default_model()
DT = 0.02


def _run(ctl, twist, start, steps):
    outs = []
    for k in range(steps):
        now = start + k * DT
        ctl.command(twist, now)
        outs.append(ctl.tick(now))
    return outs


def test_large_steering_change_holds_the_wheels_until_the_steering_arrives():
    ctl = DriveController(MODEL, Mode.PARALLEL)
    ctl.tick(0.0)
    outs = _run(ctl, Twist(0.0, 0.2, 0.0), DT, 60)  # crab sideways: steering moves ~90 deg
    first = outs[0]
    assert all(r == 0.0 for r in first.rate) and first.limit == Limit.STEER_RATE
    prev = (0.0,) * 4
    for out in outs:
        change = max(abs(a - b) for a, b in zip(out.steer, prev, strict=True))
        assert change <= MODEL.max_steer_rate * DT + 1e-12
        prev = out.steer
    assert outs[-1].rate == pytest.approx(outs[-1].solution.rate)  # arrived: full speed
    assert outs[-1].steer == pytest.approx(outs[-1].solution.steer)


@settings(max_examples=25, deadline=None)
@given(st.sampled_from([Mode.GENERAL_ACKERMANN, Mode.PARALLEL]), st.sampled_from([-1, 1]),
       st.floats(-0.3, 0.3), st.floats(0.05, 0.4), st.integers(2, 5))
def test_repeated_turns_never_wind_the_steering_up(mode, direction, wz, speed, turns):
    ctl = DriveController(MODEL, mode)
    now, settled = 0.0, []
    for _ in range(turns):
        for k in range(36):  # the command heading goes once round
            heading = direction * 2 * math.pi * k / 36
            now += DT
            ctl.command(Twist(speed * math.cos(heading), speed * math.sin(heading), wz), now)
            out = ctl.tick(now)
            for i in range(4):
                assert MODEL.lower[i] <= out.steer[i] <= MODEL.upper[i]
        for _ in range(40):  # settle on the starting command
            now += DT
            ctl.command(Twist(speed, 0.0, wz), now)
            out = ctl.tick(now)
        settled.append(out.steer)
    for steer in settled[1:]:
        assert steer == pytest.approx(settled[0], abs=1e-12)


def test_timeout_stops_the_wheels_and_holds_the_steering():
    ctl = DriveController(MODEL, Mode.GENERAL_ACKERMANN, ControllerConfig(cmd_timeout=0.5))
    outs = _run(ctl, Twist(0.1, 0.05, 0.2), 0.0, 50)
    moving = outs[-1]
    assert any(r != 0.0 for r in moving.rate)
    late = ctl.tick(50 * DT + 0.6)
    assert late.rate == (0.0,) * 4 and late.steer == moving.steer and "timeout" in late.reason


def test_bad_commands_are_rejected_by_field_and_stop_the_rover():
    ctl = DriveController(MODEL, Mode.GENERAL_ACKERMANN)
    moving = _run(ctl, Twist(0.1, 0.0, 0.0), 0.0, 10)[-1]
    for bad, field in ((Twist(math.nan, 0, 0), "linear.x"), (Twist(0, math.inf, 0), "linear.y"),
                       (Twist(0, 0, 1e6), "angular.z")):
        with pytest.raises(CommandError) as err:
            ctl.command(bad, 1.0)
        assert err.value.field == field
        out = ctl.tick(1.0)
        assert out.rate == (0.0,) * 4 and out.steer == moving.steer and field in out.reason


def test_mode_change_at_speed_is_refused_and_allowed_when_stopped():
    ctl = DriveController(MODEL, Mode.GENERAL_ACKERMANN)
    _run(ctl, Twist(0.2, 0.0, 0.0), 0.0, 10)
    ok, message = ctl.request_mode(Mode.LATERAL, 0.2)
    assert not ok and "refused" in message and ctl.mode == Mode.GENERAL_ACKERMANN
    ctl.command(Twist(), 0.3)
    ctl.tick(0.3)
    ok, _ = ctl.request_mode(Mode.LATERAL, 0.32)
    assert ok and ctl.mode == Mode.LATERAL


def test_mode_change_at_speed_ramps_when_configured():
    ctl = DriveController(MODEL, Mode.GENERAL_ACKERMANN, ControllerConfig(mode_change_ramp=0.2))
    _run(ctl, Twist(0.2, 0.0, 0.0), 0.0, 10)
    ok, message = ctl.request_mode(Mode.PARALLEL, 0.2)
    assert ok and "ramping" in message and ctl.mode == Mode.GENERAL_ACKERMANN
    outs = _run(ctl, Twist(0.2, 0.0, 0.0), 0.2, 12)
    ramp = [abs(out.rate[0]) for out in outs if out.mode == Mode.GENERAL_ACKERMANN]
    assert len(ramp) >= 5 and all(later < earlier for earlier, later in zip(ramp, ramp[1:], strict=False))
    assert ramp[-1] < 0.3 * ramp[0]
    assert ctl.mode == Mode.PARALLEL and outs[-1].mode == Mode.PARALLEL
    assert any(r != 0.0 for r in outs[-1].rate)  # the command carries on in the new mode


def test_drive_command_with_a_bad_mode_is_rejected():
    ctl = DriveController(MODEL)
    with pytest.raises(CommandError) as err:
        ctl.drive_command(42, Twist(0.1, 0, 0), 0.0)
    assert err.value.field == "mode"
    assert ctl.tick(0.0).rate == (0.0,) * 4


def test_bad_configuration_is_refused():
    with pytest.raises(ValueError, match="cmd_timeout"):
        DriveController(MODEL, config=ControllerConfig(cmd_timeout=0.0))


def test_reversal_keeps_the_steering_and_reverses_the_wheels_at_once():
    ctl = DriveController(MODEL, Mode.SYMMETRIC_ACKERMANN)
    fwd = _run(ctl, Twist(0.2, 0.0, 0.2), 0.0, 40)[-1]
    back = _run(ctl, Twist(-0.2, 0.0, -0.2), 40 * DT, 1)[0]
    assert back.steer == pytest.approx(fwd.steer, abs=1e-12)
    assert back.rate == pytest.approx(tuple(-r for r in fwd.rate), abs=1e-12)
    assert back.limit != Limit.STEER_RATE


component = st.one_of(st.just(0.0), st.floats(-1.0, 1.0), st.sampled_from([math.nan, math.inf, 50.0]))
steps = st.lists(st.tuples(st.sampled_from(list(Mode)), component, component, component,
                           st.floats(0.0, 0.2)), min_size=1, max_size=40)


@settings(max_examples=150, deadline=None)
@given(steps)
def test_no_command_sequence_breaks_a_limit(sequence):
    ctl = DriveController(MODEL, Mode.GENERAL_ACKERMANN)
    now, prev = 0.0, ctl.tick(0.0).steer
    for mode, vx, vy, wz, dt in sequence:
        now += dt
        try:
            ctl.drive_command(int(mode), Twist(vx, vy, wz), now)
        except CommandError:
            pass
        out = ctl.tick(now)
        for i in range(4):
            assert MODEL.lower[i] <= out.steer[i] <= MODEL.upper[i]
            assert abs(out.rate[i]) <= MODEL.max_wheel_rate and math.isfinite(out.rate[i])
            assert abs(out.steer[i] - prev[i]) <= MODEL.max_steer_rate * dt + 1e-12
        prev = out.steer
