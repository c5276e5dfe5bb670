"""Wheel odometry: body twist from the four measured wheels by least squares, integrated to a pose.

Each wheel gives two equations (its contact velocity r*omega along its steering heading equals
the rigid-body velocity at that wheel), eight for three unknowns. The residual of the fit is the
part of the measurement no rigid-body motion explains (slip, a mis-steered wheel); it sets the
twist covariance, which the integrator propagates to the pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from archimede_kinematics.model import KinematicModel, Twist

UNOBSERVED_VARIANCE = 1e6  # z, roll, pitch: wheel odometry says nothing about them
# How far an interval's encoder travel may stray from its two rate readings and still be trusted:
# the angle and rate readings' resolution, and a rate that was not quite monotonic between them.
TRAVEL_SLACK_RAD = 0.01  # [rad]
TRAVEL_SLACK_SHARE = 0.1
TRAVEL_SLACK_RATE = 0.05  # [rad/s]


@dataclass(frozen=True)
class TwistFit:
    twist: Twist
    residual_rms: float  # [m/s] root mean square of the eight wheel-velocity residuals
    covariance: np.ndarray  # 3x3 over (vx, vy, wz)


class TwistEstimator:
    def __init__(self, model: KinematicModel, velocity_std: float = 0.005):
        """velocity_std [m/s]: the smallest wheel-velocity noise assumed, so a perfect fit does
        not claim a perfect twist."""
        if not velocity_std > 0.0:
            raise ValueError(f"velocity_std must be positive, got {velocity_std}")
        self.model = model
        self.velocity_std = velocity_std
        rows = []
        for x, y in model.positions:
            rows += [[1.0, 0.0, -y], [0.0, 1.0, x]]
        a = np.array(rows)
        self._a = a
        self._ata_inv = np.linalg.inv(a.T @ a)
        self._solve = self._ata_inv @ a.T

    def fit(self, steer, rate) -> TwistFit:
        steer = np.asarray(steer, dtype=float)
        speed = np.asarray(rate, dtype=float) * self.model.radius
        if steer.shape != (len(self.model.wheels),) or speed.shape != steer.shape:
            raise ValueError(f"need {len(self.model.wheels)} steer angles and wheel rates")
        if not (np.all(np.isfinite(steer)) and np.all(np.isfinite(speed))):
            raise ValueError("steer angles and wheel rates must be finite")
        b = np.empty(2 * len(steer))
        b[0::2] = speed * np.cos(steer)
        b[1::2] = speed * np.sin(steer)
        t = self._solve @ b
        residual = b - self._a @ t
        dof = len(b) - 3
        sigma2 = max(float(residual @ residual) / dof, self.velocity_std ** 2)
        rms = math.sqrt(float(residual @ residual) / len(b))
        return TwistFit(Twist(float(t[0]), float(t[1]), float(t[2])), rms, sigma2 * self._ata_inv)


def mean_twist(a: Twist, b: Twist) -> Twist:
    """The twist halfway between two readings: held over the interval between them, it integrates
    a linearly changing twist exactly in its first order (the trapezoid rule)."""
    return Twist(0.5 * (a.vx + b.vx), 0.5 * (a.vy + b.vy), 0.5 * (a.wz + b.wz))


class PoseIntegrator:
    """Pose (x, y, yaw) of base_link in odom, integrated exactly for a twist constant over dt."""

    def __init__(self):
        self.x = self.y = self.yaw = 0.0
        self.covariance = np.zeros((3, 3))

    def update(self, twist: Twist, covariance: np.ndarray, dt: float) -> None:
        if not (math.isfinite(dt) and dt >= 0.0):
            raise ValueError(f"dt must be finite and non-negative, got {dt}")
        vx, vy, wz = twist.vx, twist.vy, twist.wz
        turn = wz * dt
        if abs(turn) < 1e-9:
            bx, by = vx * dt, vy * dt
        else:
            s, c = math.sin(turn), math.cos(turn)
            bx = (vx * s - vy * (1.0 - c)) / wz
            by = (vx * (1.0 - c) + vy * s) / wz
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = cy * bx - sy * by, sy * bx + cy * by
        mid = self.yaw + 0.5 * turn
        f = np.array([[1.0, 0.0, -dy], [0.0, 1.0, dx], [0.0, 0.0, 1.0]])
        g = dt * np.array([[math.cos(mid), -math.sin(mid), 0.0], [math.sin(mid), math.cos(mid), 0.0],
                           [0.0, 0.0, 1.0]])
        self.covariance = f @ self.covariance @ f.T + g @ covariance @ g.T
        self.x += dx
        self.y += dy
        self.yaw = math.atan2(math.sin(self.yaw + turn), math.cos(self.yaw + turn))


def planar_to_6x6(cov3: np.ndarray) -> list[float]:
    """A (x, y, yaw) covariance as the row-major 6x6 (x, y, z, roll, pitch, yaw) of ROS messages."""
    out = np.zeros((6, 6))
    idx = (0, 1, 5)
    for i, a in enumerate(idx):
        for j, b in enumerate(idx):
            out[a, b] = cov3[i, j]
    for k in (2, 3, 4):
        out[k, k] = UNOBSERVED_VARIANCE
    return [float(v) for v in out.ravel()]


class WheelOdometry:
    """The pose from a stream of wheel readings. Between two readings the wheels' travel is taken
    from their encoders when both readings carry them: the angle each wheel turned over the
    interval, at the steering halfway between, is exact however far apart the readings are. The
    rates' trapezoid (the fallback, and the rule without positions) misreads an interval in which
    a wheel sped up or slowed down: a busy host's sparse readings put up to 2 % on an in-place
    turn. The node and the re-simulation both use it."""

    def __init__(self, model: KinematicModel, velocity_std: float = 0.005):
        self.estimator = TwistEstimator(model, velocity_std)
        self.pose = PoseIntegrator()
        self._stamp: float | None = None
        self._last = Twist(0.0, 0.0, 0.0)
        self._steer: list[float] | None = None
        self._travel: list[float] | None = None
        self._wheels = len(model.positions)
        self._rates: list[float] = []

    def update(self, steer, rate, stamp: float, travel=None) -> TwistFit:
        """Integrate a reading taken at `stamp` [s]: steering angles [rad], wheel rates [rad/s] and,
        when known, the wheels' encoder angles `travel` [rad]. A reading no newer than the last
        moves nothing. ValueError for readings that are not finite (nothing integrated)."""
        fit = self.estimator.fit(steer, rate)
        if travel is not None:
            travel = [float(a) for a in travel]
            if len(travel) != self._wheels or not all(math.isfinite(a) for a in travel):
                raise ValueError(f"wheel travel must be {self._wheels} finite angles, got {travel}")
        if self._stamp is not None and stamp > self._stamp:
            dt = stamp - self._stamp
            interval = self._by_travel(steer, rate, travel, dt)
            if interval is None:  # no encoder angles, or ones the rates belie: the rates' trapezoid
                self.pose.update(mean_twist(self._last, fit.twist), fit.covariance, dt)
            else:
                self.pose.update(interval.twist, interval.covariance, dt)
        if self._stamp is None or stamp > self._stamp:
            self._stamp, self._last = stamp, fit.twist
            self._steer, self._rates = [float(a) for a in steer], [float(r) for r in rate]
            self._travel = travel
        return fit

    def _by_travel(self, steer, rate, travel, dt: float) -> TwistFit | None:
        """The interval's twist from the encoders, or None when either end has none or they
        disagree with the rates: a wheel whose rate went monotonically from one reading to the
        next turned at a mean rate between the two, so a travel outside that band (beyond the
        readings' resolution) is not one (a motor rebooted in between, or a source that publishes
        no real positions) and the rates are trusted instead."""
        if travel is None or self._travel is None:
            return None
        rates = [(b - a) / dt for a, b in zip(self._travel, travel, strict=True)]
        for mean, before, after in zip(rates, self._rates, rate, strict=True):
            slack = (TRAVEL_SLACK_RAD / dt + TRAVEL_SLACK_SHARE * max(abs(before), abs(after))
                     + TRAVEL_SLACK_RATE)
            if not min(before, after) - slack <= mean <= max(before, after) + slack:
                return None
        halfway = [0.5 * (a + b) for a, b in zip(self._steer, steer, strict=True)]
        return self.estimator.fit(halfway, rates)
