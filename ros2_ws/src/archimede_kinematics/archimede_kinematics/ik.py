"""Inverse kinematics: a body twist to four steer angles and wheel rates, within every limit.

Every wheel rolls without lateral slip about one instantaneous centre of rotation (ICR) because
each wheel's set-point is derived from one rigid-body twist. When the commanded ICR needs a
steer angle beyond an end-stop (even after turning the wheel round by pi and reversing it), the
twist is replaced by the nearest twist all four wheels can realise, so the ICR moves as one and
no wheel is clamped on its own.

"Nearest" is measured in twist space with wz weighted by the rover's length scale, i.e. as the
angle between the commanded and the realised motion. That metric covers pure translations too
(ICR at infinity), where a distance between ICR points is undefined. Each wheel's end-stop is a
plane through the origin of twist space (the twists that put the wheel exactly on that stop),
the admissible twists are a union of cones bounded by those planes, and the nearest admissible
twist is therefore the command itself, its projection on one plane, on the line where two planes
meet, or zero: `_nearest_admissible` tries exactly those, nearest first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from archimede_kinematics.mode_space import ModeSpace, mode_space
from archimede_kinematics.model import KinematicModel, Twist
from archimede_kinematics.modes import Mode

ANGLE_TOL = 1e-9  # rad: a heading this close to an end-stop is on it (round-off of the projection)
ZERO_TWIST = 1e-12  # a command below this (m/s, or rad/s times the length scale) is a stop
# A command component beyond 2**SHRINK_ABOVE (m/s or rad/s, ~1.8e19) is solved on a copy scaled by a
# power of two (exact) so that no square or sum in the solver overflows: see `_shrink`.
SHRINK_ABOVE = 64


class Limit(IntEnum):
    """What bound the solution; values equal archimede_msgs/KinematicsStatus LIMIT_* constants."""

    NONE = 0
    STEER_LOWER = 1
    STEER_UPPER = 2
    WHEEL_RATE = 3
    STEER_RATE = 4
    MODE = 5


@dataclass(frozen=True)
class Solution:
    mode: Mode
    command: Twist
    realised: Twist  # the rigid-body twist the set-points produce
    steer: tuple[float, ...]  # [rad], WHEELS order, always within the end-stops
    rate: tuple[float, ...]  # [rad/s], WHEELS order, |rate| <= max_wheel_rate
    icr: tuple[float, float] | None  # base_link [m]; None for a pure translation or a stop
    feasible: bool  # the command's motion was reachable in this mode as asked
    modified: bool  # the realised twist differs from the command
    limiting_wheel: str | None
    limit: Limit
    reason: str


@dataclass(frozen=True)
class _Plane:
    normal: tuple[float, ...]  # in the mode's orthonormal coordinates
    wheel: int | None  # None for a mode-region plane
    limit: Limit


@dataclass(frozen=True)
class _Space:
    space: ModeSpace
    basis: list  # orthonormal basis of the mode's subspace in metric coordinates
    planes: list  # end-stop and region planes, unit normals in basis coordinates
    normals: np.ndarray  # the planes' normals as rows
    lines: np.ndarray  # unit directions where two planes meet (3-D subspaces only)


class InverseKinematics:
    """Stateless solver for one rover; `solve` is safe to call from any thread."""

    def __init__(self, model: KinematicModel):
        self.model = model
        self._ell = model.length_scale
        self._spaces: dict[Mode, _Space] = {}
        for mode in Mode:
            space = mode_space(mode, model)
            basis = _orthonormal([self._to_z(c) for c in space.columns])
            planes = []
            for i in range(len(model.wheels)):
                for limit, phi in ((Limit.STEER_LOWER, model.lower[i]), (Limit.STEER_UPPER, model.upper[i])):
                    planes.append(self._plane(basis, self._stop_plane(i, phi), i, limit))
            for n in space.region_planes:
                planes.append(self._plane(basis, n, None, Limit.MODE))
            planes = [_Plane(_scale(p.normal, 1.0 / _norm(p.normal)), p.wheel, p.limit)
                      for p in planes if _norm(p.normal) > 1e-12]
            lines = []
            if len(basis) == 3:  # in a plane (k = 2) two planes meet only at zero
                for j, p in enumerate(planes):
                    for q in planes[j + 1:]:
                        d = _cross(p.normal, q.normal)
                        if _norm(d) > 1e-10:
                            lines.append(_scale(d, 1.0 / _norm(d)))
            self._spaces[mode] = _Space(space, basis, planes, np.array([p.normal for p in planes]),
                                        np.array(lines).reshape(len(lines), len(basis)))

    # Twist t = (vx, vy, wz) <-> metric coordinates z = (vx, vy, ell * wz).
    def _to_z(self, t):
        return (t[0], t[1], t[2] * self._ell)

    def _from_z(self, z):
        return (z[0], z[1], z[2] / self._ell)

    def _stop_plane(self, i: int, phi: float) -> tuple[float, float, float]:
        """Normal n of the twists putting wheel i's velocity along heading phi: n . t = 0."""
        x, y = self.model.positions[i]
        s, c = math.sin(phi), math.cos(phi)
        return (-s, c, s * y + c * x)

    def _plane(self, basis, n, wheel, limit) -> _Plane:
        m = (n[0], n[1], n[2] / self._ell)  # the same plane in z coordinates
        return _Plane(tuple(_dot(b, m) for b in basis), wheel, limit)

    def _shrink(self, twist, scaled_by: int = 0) -> int:
        """The power of two to divide `twist` * 2**scaled_by by: 0 for any command a rover could mean.

        Every decision of the solver (mode, end-stops, the nearest admissible twist, which wheel is
        fastest) depends only on the direction of the twist, and dividing by a power of two is exact,
        so a command of 1e308 m/s is solved as the same direction at about 1e19 m/s and then scaled
        to the drive limit like any other: no square or sum overflows, and the ICR is kept.
        """
        exponents = [math.frexp(c)[1] for c in twist if c != 0.0]  # frexp(0.0) has exponent 0: not small
        if not exponents:
            return 0
        exponent = max(exponents) + scaled_by + math.frexp(max(1.0, self._ell))[1]
        return max(0, exponent - SHRINK_ABOVE)

    def wheel_heading(self, i: int, t) -> tuple[float, float] | None:
        """(steer, sign) realising wheel i's velocity under twist t, or None if no heading fits.

        sign is -1 when the wheel is turned round by pi and driven backwards. A wheel that does
        not move under t (it sits on the ICR) fits any heading: (nan, 0.0).
        """
        ux, uy = self.model.wheel_velocity(i, *t)
        scale = math.hypot(t[0], t[1]) + abs(t[2]) * self._ell
        if math.hypot(ux, uy) <= 1e-12 * scale:
            return (math.nan, 0.0)
        theta = math.atan2(uy, ux)
        lo, hi = self.model.lower[i] - ANGLE_TOL, self.model.upper[i] + ANGLE_TOL
        for steer, sign in ((theta, 1.0), (theta - math.pi, -1.0), (theta + math.pi, -1.0)):
            if lo <= steer <= hi:
                return (steer, sign)
        return None

    def _admissible(self, space: ModeSpace, t) -> bool:
        if not space.in_region(t, self.model.half_track, 1e-12 * (abs(t[0]) + abs(t[2]) * self._ell)):
            return False
        return all(self.wheel_heading(i, t) is not None for i in range(len(self.model.wheels)))

    def _nearest_admissible(self, mode: Mode, t) -> tuple[tuple[float, float, float], list[_Plane]]:
        """The admissible twist of `mode` nearest to t (already in the mode's subspace), and the
        planes it lies on (the end-stops or region bounds that hold it there)."""
        sp = self._spaces[mode]
        z = self._to_z(t)
        s0 = np.array([_dot(b, z) for b in sp.basis])
        # Squared distance from s0 to each plane (unit normals) and to each meeting line (unit directions).
        on_plane = sp.normals @ s0
        on_line = sp.lines @ s0
        norm2 = float(s0 @ s0)
        d2 = np.concatenate((on_plane ** 2, norm2 - on_line ** 2))
        # Relative and rounded: mirror-image candidates tie exactly and keep their fixed order, so
        # a command and a scaled copy of it pick the same one.
        d2 = np.round(d2 / norm2, 12)
        n_planes = len(sp.planes)
        for k in np.argsort(d2, kind="stable"):
            if k < n_planes:
                cand_s = s0 - on_plane[k] * sp.normals[k]
            else:
                cand_s = on_line[k - n_planes] * sp.lines[k - n_planes]
            s = tuple(float(v) for v in cand_s)
            cand = self._from_z(_combine(sp.basis, s))
            if self._admissible(sp.space, cand):
                size = _norm(s)
                on = [p for p in sp.planes if abs(_dot(p.normal, s)) <= 1e-9 * size]
                return cand, on
        return (0.0, 0.0, 0.0), []

    def _describe_violation(self, t) -> tuple[int, Limit, str] | None:
        """The wheel whose end-stop the twist t overruns the most, for the report."""
        worst = None
        for i, w in enumerate(self.model.wheels):
            if self.wheel_heading(i, t) is not None:
                continue
            ux, uy = self.model.wheel_velocity(i, *t)
            theta = math.atan2(uy, ux)
            lo, hi = self.model.lower[i], self.model.upper[i]
            # Over the upper stop by a, or short of the lower one by b (modulo pi): report the nearer.
            over = (theta - hi) % math.pi
            under = (lo - theta) % math.pi
            if over <= under:
                cand = (over, i, Limit.STEER_UPPER, f"{w} would need {hi + over:.4f} rad, beyond its "
                        f"upper end-stop {hi:.4f} rad")
            else:
                cand = (under, i, Limit.STEER_LOWER, f"{w} would need {lo - under:.4f} rad, beyond its "
                        f"lower end-stop {lo:.4f} rad")
            if worst is None or cand[0] > worst[0] + ANGLE_TOL:  # a tie (mirror images) keeps WHEELS order
                worst = cand
        return None if worst is None else worst[1:]

    def solve(self, mode: Mode | int, twist: Twist, hold: tuple[float, ...] | None = None) -> Solution:
        """Set-points for `twist` in `mode`. `hold` is the steering kept by wheels that need no
        particular heading (a stop, a wheel on the ICR); default straight ahead.

        Raises ValueError for a non-finite twist component (the caller decides how to stop).
        """
        mode = Mode(mode)
        m = self.model
        n_wheels = len(m.wheels)
        command = twist.as_tuple()
        for name, value in zip(("linear.x", "linear.y", "angular.z"), command, strict=True):
            if not math.isfinite(value):
                raise ValueError(f"{name} is {value}: a twist must be finite")
        hold = tuple(m.hold_angle(i, a) for i, a in enumerate(hold or (0.0,) * n_wheels))
        space = self._spaces[mode].space
        # The mode reads the command on a copy scaled so that no sum overflows; the solver then works on
        # what the mode kept, scaled by its own size (a huge field the mode drops must not shrink the rest).
        pre = self._shrink(command)
        t, dropped = space.interpret(tuple(math.ldexp(c, -pre) for c in command))
        shrink = self._shrink(t, pre)
        t = tuple(math.ldexp(c, pre - shrink) for c in t)
        reasons = []
        limit, limiting = Limit.NONE, None
        feasible = not dropped
        if dropped:
            limit = Limit.MODE
            reasons.append(f"{mode.name} cannot realise {', '.join(dropped)}: dropped")

        size = math.hypot(t[0], t[1]) + abs(t[2]) * self._ell
        if size <= math.ldexp(ZERO_TWIST, -shrink):
            reasons.append("zero command: wheels stopped, steering held")
            return Solution(mode, twist, Twist(), hold, (0.0,) * n_wheels, None, feasible, bool(dropped),
                            None, limit, "; ".join(reasons))

        wanted = t
        if not self._admissible(space, t):
            violation = self._describe_violation(t)
            t, on = self._nearest_admissible(mode, t)
            feasible = False
            # Name the bound that holds the realised motion, preferring the one the command overran.
            region = [p for p in on if p.wheel is None]
            if violation is not None:
                reasons.append(violation[2])
                held = ([p for p in on if (p.wheel, p.limit) == violation[:2]]
                        or [p for p in on if p.wheel == violation[0]]
                        or [p for p in on if p.wheel is not None])
            else:
                reasons.append(f"{mode.name} keeps the ICR outward of the wheels")
                held = region
            if _norm(t) == 0.0 and violation is not None:  # every plane meets at zero: name the overrun
                limit, limiting = violation[1], m.wheels[violation[0]]
            elif held and held[0].wheel is not None:
                limit, limiting = held[0].limit, m.wheels[held[0].wheel]
            else:
                limit, limiting = Limit.MODE, None
            if _norm(t) == 0.0:
                reasons.append(f"no motion of {mode.name} near the command is within the end-stops: stopped")
                return Solution(mode, twist, Twist(), hold, (0.0,) * n_wheels, None, False, True,
                                limiting, limit, "; ".join(reasons))
            cos = _cos_angle(self._to_z(wanted), self._to_z(t))
            angle = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
            reasons.append(f"ICR moved to the nearest reachable point ({angle:.1f} deg from the command)")

        steer, rate = [], []
        for i in range(n_wheels):
            heading = self.wheel_heading(i, t)
            ux, uy = m.wheel_velocity(i, *t)
            speed = math.hypot(ux, uy) / m.radius
            if heading is None or math.isnan(heading[0]):
                steer.append(hold[i])  # a wheel on the ICR does not move; keep its steering
                rate.append(0.0)
            else:
                steer.append(m.hold_angle(i, heading[0]))  # removes at most ANGLE_TOL of round-off
                rate.append(heading[1] * speed)
        fastest = max(range(n_wheels), key=lambda i: abs(rate[i]))
        ratio = abs(rate[fastest]) / m.max_wheel_rate  # of the scaled copy: the true one is ratio * 2**shrink
        if ratio > math.ldexp(1.0, -shrink):
            # min() only removes round-off: wheels as fast as the fastest land exactly on the limit.
            # Dividing by the scaled ratio undoes the shrink too: the result is in true units.
            rate = [math.copysign(min(abs(r) / ratio, m.max_wheel_rate), r) for r in rate]
            scaled = (t[0] / ratio, t[1] / ratio, t[2] / ratio)
            if limit == Limit.NONE:
                limit, limiting = Limit.WHEEL_RATE, m.wheels[fastest]
            spin = _times_power_of_two(ratio * m.max_wheel_rate, shrink)
            reasons.append(f"{m.wheels[fastest]} would spin at {spin} rad/s, "
                           f"over the drive limit {m.max_wheel_rate:.3f}: "
                           f"all wheels scaled by {_times_power_of_two(1.0 / ratio, -shrink, 4)}")
            # In scaled units the realised twist is scaled * 2**-shrink: compared with what was wanted.
            modified = bool(dropped) or bool(shrink) or _dist2(scaled, wanted) > (1e-9 * size) ** 2
            t = scaled
        else:
            modified = bool(dropped) or _dist2(t, wanted) > (1e-9 * size) ** 2
            try:  # within the rate limit, so finite unless the description's limit itself is absurd
                rate = [math.ldexp(r, shrink) for r in rate]
                t = tuple(math.ldexp(c, shrink) for c in t)
            except OverflowError:
                raise ValueError("the twist is beyond what the rover description's wheel rate limit "
                                 "lets the solver represent") from None
        # Judged on the realised twist, so scaling all wheels never turns a rotation into a translation.
        realised = math.hypot(t[0], t[1]) + abs(t[2]) * self._ell
        icr = None if abs(t[2]) * self._ell <= 1e-12 * realised else (-t[1] / t[2], t[0] / t[2])
        return Solution(mode, twist, Twist(*t), tuple(steer), tuple(rate), icr, feasible, modified,
                        limiting, limit, "; ".join(reasons))


def _times_power_of_two(value: float, exponent: int, digits: int = 3) -> str:
    """value * 2**exponent as text, also when the product is beyond a float (e.g. a 1e308 command)."""
    try:
        product = math.ldexp(value, exponent)
    except OverflowError:
        product = math.inf
    if exponent == 0 or 1e-3 <= product < 1e7:
        return f"{product:.{digits}f}"
    log10 = math.log10(value) + exponent * math.log10(2.0)
    power = math.floor(log10)
    return f"{10.0 ** (log10 - power):.{digits}f}e{power:+d}"


def _dot(a, b) -> float:
    return sum(x * y for x, y in zip(a, b, strict=True))


def _norm(a) -> float:
    return math.sqrt(_dot(a, a))


def _sub(a, b):
    return tuple(x - y for x, y in zip(a, b, strict=True))


def _scale(a, k):
    return tuple(x * k for x in a)


def _dist2(a, b) -> float:
    return sum((x - y) ** 2 for x, y in zip(a, b, strict=True))


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _cos_angle(a, b) -> float:
    return _dot(a, b) / (_norm(a) * _norm(b))


def _combine(basis, s):
    out = [0.0, 0.0, 0.0]
    for b, k in zip(basis, s, strict=True):
        for j in range(3):
            out[j] += b[j] * k
    return tuple(out)


def _orthonormal(vectors):
    basis: list[tuple[float, ...]] = []
    for v in vectors:
        for b in basis:
            v = _sub(v, _scale(b, _dot(v, b)))
        basis.append(_scale(v, 1.0 / _norm(v)))
    return basis
