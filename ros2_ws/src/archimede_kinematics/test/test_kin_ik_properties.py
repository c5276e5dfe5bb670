"""Properties of the inverse kinematics over random twists in every mode (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from archimede_kinematics.ik import InverseKinematics, Limit
from archimede_kinematics.mode_space import mode_space
from archimede_kinematics.model import Twist, default_model
from archimede_kinematics.modes import Mode
from archimede_kinematics.odometry import TwistEstimator

MODEL = default_model()
IK = InverseKinematics(MODEL)
FK = TwistEstimator(MODEL)
SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])

component = st.one_of(st.just(0.0), st.floats(-3.0, 3.0, allow_nan=False), st.floats(-1e-6, 1e-6))
modes = st.sampled_from(list(Mode))
twists = st.builds(Twist, component, component, component)


def _scale(t: Twist) -> float:
    return math.hypot(t.vx, t.vy) + abs(t.wz) * MODEL.length_scale


@SETTINGS
@given(modes, twists)
def test_every_wheel_rolls_without_lateral_slip_about_one_icr(mode, twist):
    sol = IK.solve(mode, twist)
    t = sol.realised
    tol = 1e-9 * max(_scale(t), 1e-12)
    for i in range(4):
        ux, uy = MODEL.wheel_velocity(i, t.vx, t.vy, t.wz)
        d = sol.steer[i]
        lateral = -math.sin(d) * ux + math.cos(d) * uy
        rolling = math.cos(d) * ux + math.sin(d) * uy
        assert abs(lateral) <= tol
        assert abs(sol.rate[i] * MODEL.radius - rolling) <= tol
    if sol.icr is not None:  # every wheel's velocity is perpendicular to the line from the ICR
        for i in range(4):
            x, y = MODEL.positions[i]
            ux, uy = MODEL.wheel_velocity(i, t.vx, t.vy, t.wz)
            assert abs(ux * (x - sol.icr[0]) + uy * (y - sol.icr[1])) <= 1e-7 * max(1.0, _scale(t)) * (
                1.0 + math.hypot(*sol.icr))


@SETTINGS
@given(modes, twists, st.lists(st.floats(-math.pi, math.pi), min_size=4, max_size=4))
def test_limits_are_never_exceeded(mode, twist, hold):
    sol = IK.solve(mode, twist, hold=tuple(hold))
    for i in range(4):
        assert MODEL.lower[i] <= sol.steer[i] <= MODEL.upper[i]
        assert abs(sol.rate[i]) <= MODEL.max_wheel_rate
        assert math.isfinite(sol.rate[i])


@SETTINGS
@given(modes, twists)
def test_forward_kinematics_recovers_the_realised_twist(mode, twist):
    sol = IK.solve(mode, twist)
    fit = FK.fit(sol.steer, sol.rate)
    tol = 1e-9 * max(1.0, _scale(sol.realised))
    assert abs(fit.twist.vx - sol.realised.vx) <= tol
    assert abs(fit.twist.vy - sol.realised.vy) <= tol
    assert abs(fit.twist.wz - sol.realised.wz) * MODEL.length_scale <= tol
    assert fit.residual_rms <= tol
    if sol.feasible and not sol.modified:  # FK(IK(t)) = t, t as the mode reads it
        wanted, dropped = mode_space(mode, MODEL).interpret(twist.as_tuple())
        assert not dropped
        assert math.dist(fit.twist.as_tuple()[:2], wanted[:2]) <= tol
        assert abs(fit.twist.wz - wanted[2]) * MODEL.length_scale <= tol


@SETTINGS
@given(modes, twists, st.floats(2.0, 50.0))
def test_rate_scaling_keeps_the_icr(mode, twist, k):
    slow = IK.solve(mode, twist)
    fast = IK.solve(mode, Twist(twist.vx * k, twist.vy * k, twist.wz * k))
    if all(r == 0.0 for r in slow.rate):
        return
    assert fast.steer == slow.steer or np.allclose(fast.steer, slow.steer, atol=1e-9)
    if slow.icr is None:
        assert fast.icr is None or math.hypot(*fast.icr) > 1e6
    else:
        assert math.dist(fast.icr, slow.icr) <= 1e-7 * (1.0 + math.hypot(*slow.icr))
    big = 1e-9 * max(map(abs, slow.rate))
    ratios = [f / s for f, s in zip(fast.rate, slow.rate, strict=True) if abs(s) > big]
    assert max(ratios) - min(ratios) <= 1e-7 * max(ratios)
    if max(abs(r) for r in fast.rate) >= MODEL.max_wheel_rate * (1 - 1e-12):
        assert fast.limit in (Limit.WHEEL_RATE, slow.limit) and fast.modified


def _admissible_directions(mode: Mode, n: int, rng) -> np.ndarray:
    """Unit twists (metric coordinates) of the mode that all wheels can reach, found by brute force."""
    space = mode_space(mode, MODEL)
    cols = np.array(space.columns, dtype=float).T  # 3 x k
    coeffs = rng.normal(size=(cols.shape[1], n))
    t = (cols @ coeffs).T
    ok = np.ones(n, dtype=bool)
    for i, (x, y) in enumerate(MODEL.positions):
        ux, uy = t[:, 0] - t[:, 2] * y, t[:, 1] + t[:, 2] * x
        theta = np.arctan2(uy, ux)
        fits = np.zeros(n, dtype=bool)
        for shift in (0.0, math.pi, -math.pi):
            fits |= (theta + shift >= MODEL.lower[i]) & (theta + shift <= MODEL.upper[i])
        ok &= fits | (np.hypot(ux, uy) < 1e-12)
    if space.region_planes:
        ok &= np.abs(t[:, 0]) >= MODEL.half_track * np.abs(t[:, 2])
    z = t[ok] * np.array([1.0, 1.0, MODEL.length_scale])
    return z / np.linalg.norm(z, axis=1, keepdims=True)


@settings(max_examples=40, deadline=None)
@given(st.sampled_from([Mode.GENERAL_ACKERMANN, Mode.CAR_LIKE, Mode.PARALLEL, Mode.SYMMETRIC_ACKERMANN,
                        Mode.OUTER_ACKERMANN, Mode.INNER_ACKERMANN]), twists)
def test_a_modified_icr_is_the_nearest_reachable_one(mode, twist):
    sol = IK.solve(mode, twist)
    wanted, _ = mode_space(mode, MODEL).interpret(twist.as_tuple())
    z0 = np.array(wanted) * np.array([1.0, 1.0, MODEL.length_scale])
    if np.linalg.norm(z0) < 1e-9 or sol.feasible:
        return
    z = np.array(sol.realised.as_tuple()) * np.array([1.0, 1.0, MODEL.length_scale])
    # Directions only: the rate scaling shortens the twist but keeps its direction.
    ours = float(z0 @ z) / (np.linalg.norm(z0) * np.linalg.norm(z)) if np.linalg.norm(z) else 0.0
    dirs = _admissible_directions(mode, 20000, np.random.default_rng(7))
    best = float(np.max(np.abs(dirs @ z0))) / np.linalg.norm(z0)
    assert ours >= best - 1e-6  # no sampled reachable motion is closer to the command
    assert sol.limit != Limit.NONE and sol.modified and sol.reason
    if sol.limit in (Limit.STEER_LOWER, Limit.STEER_UPPER):
        i = MODEL.wheels.index(sol.limiting_wheel)
        bound = MODEL.lower[i] if sol.limit == Limit.STEER_LOWER else MODEL.upper[i]
        assert abs(sol.steer[i] - bound) <= 1e-6


@SETTINGS
@given(st.sampled_from(list(Mode)), twists, st.floats(0.01, 0.9))
def test_only_the_direction_of_a_command_sets_the_steering(mode, twist, k):
    a = IK.solve(mode, twist)
    b = IK.solve(mode, Twist(twist.vx * k, twist.vy * k, twist.wz * k))
    if any(r != 0.0 for r in a.rate) and any(r != 0.0 for r in b.rate):
        assert np.allclose(a.steer, b.steer, atol=1e-9)
