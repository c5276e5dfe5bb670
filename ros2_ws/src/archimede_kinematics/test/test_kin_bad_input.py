"""Any finite twist is solved; any batch line is answered, a bad one by an error record naming it.

The solver must not overflow on a command of 1e308 (the node's `command_range` is a parameter:
nothing stops a user from raising it), and `solve --batch` must answer every line of whatever
it is fed (huge numbers, deep nesting, binary, lines of megabytes) and carry on.
"""

from __future__ import annotations

import io
import json
import math

from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from archimede_kinematics import cli
from archimede_kinematics.controller import ControllerConfig
from archimede_kinematics.ik import InverseKinematics
from archimede_kinematics.mode_space import mode_space
from archimede_kinematics.model import Twist, default_model
from archimede_kinematics.modes import Mode

MODEL = default_model()
IK = InverseKinematics(MODEL)
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

any_finite = st.floats(allow_nan=False, allow_infinity=False)
modes = st.sampled_from(list(Mode))


@SETTINGS
@given(mode=modes, vx=any_finite, vy=any_finite, wz=any_finite)
def test_any_finite_twist_is_solved_within_every_limit(mode, vx, vy, wz):
    sol = IK.solve(mode, Twist(vx, vy, wz))
    assert all(math.isfinite(v) for v in (*sol.steer, *sol.rate, *sol.realised.as_tuple()))
    assert all(abs(r) <= MODEL.max_wheel_rate for r in sol.rate)
    assert all(lo <= s <= hi for s, lo, hi in zip(sol.steer, MODEL.lower, MODEL.upper, strict=True))
    assert sol.icr is None or all(math.isfinite(c) for c in sol.icr)


@SETTINGS
@given(mode=modes, direction=st.tuples(*[st.floats(-1.0, 1.0)] * 3), power=st.integers(70, 1000))
def test_a_huge_command_is_the_same_motion_as_a_merely_too_fast_one(mode, direction, power):
    """Scaling keeps the ICR: 2**power times a direction drives like 2**40 times it (both beyond the
    drive limit), so the solver's exact power-of-two shrink changes nothing but the numbers' size.
    The direction has only the fields the mode reads, and one of them sizeable."""
    reads = mode_space(mode, MODEL).inputs
    direction = tuple(c if i in reads else 0.0 for i, c in enumerate(direction))
    assume(max(map(abs, direction)) > 1e-3)
    huge = [math.ldexp(c, power) for c in direction]
    fast = [math.ldexp(c, 40) for c in direction]
    a, b = IK.solve(mode, Twist(*huge)), IK.solve(mode, Twist(*fast))
    assert (a.limit, a.limiting_wheel, a.feasible) == (b.limit, b.limiting_wheel, b.feasible)
    for x, y in zip((*a.realised.as_tuple(), *a.rate, *a.steer), (*b.realised.as_tuple(), *b.rate, *b.steer),
                    strict=True):
        assert math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12)
    assert (a.icr is None) == (b.icr is None)


def test_the_reason_states_the_true_spin_of_a_huge_command():
    """1e308 m/s over the wheel radius is beyond a float: the reason still gives its decimal exponent."""
    sol = IK.solve(Mode.GENERAL_ACKERMANN, Twist(1e308, 0.0, 0.0))
    log10 = 308 - math.log10(MODEL.radius)
    assert f"would spin at {10 ** (log10 % 1):.3f}e+{math.floor(log10)} rad/s" in sol.reason


def _batch(data: bytes, command_range: float = ControllerConfig.command_range) -> tuple[int, list[dict]]:
    class Stdin:  # what sys.stdin is: a text stream over a binary buffer
        buffer = io.BytesIO(data)

    out = io.StringIO()
    code = cli._batch(IK, Mode.GENERAL_ACKERMANN, Stdin(), out, command_range)
    return code, [json.loads(line) for line in out.getvalue().splitlines()]


GOOD = json.dumps({"mode": "CAR_LIKE", "vx": 0.1, "wz": 0.1}).encode()
bad_lines = st.one_of(
    st.sampled_from([b'{"vx": 1e308}', b'{"vx": -1e308}', b'{"wz": ' + b"9" * 401 + b"}",
                     b'{"vx": ' + b"9" * 5000 + b"}", b'{"vx": NaN}', b'{"vx": Infinity}', b'{"vx": true}',
                     b'{"vx": "1"}', b'{"speed": 1}', b'{"mode": [1]}', b'{"mode": "\xd9\xa1"}', b"null",
                     b"[]", b'"x"', b"1e400", b"{", b"\xff\xfe", b"\x00" * 8]),
    st.integers(1, 20_000).map(lambda n: b"[" * n + b"]" * n),
    st.integers(1, 20_000).map(lambda n: b'{"a":' * n + b"1" + b"}" * n),
    st.binary(min_size=1, max_size=200).map(lambda b: b.replace(b"\n", b"")).filter(lambda b: b.strip()),
    st.integers(cli.MAX_LINE_BYTES - 10, 3 * cli.MAX_LINE_BYTES).map(lambda n: b'{"vx": ' + b" " * n + b"0}"),
)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lines=st.lists(st.one_of(st.just(GOOD), bad_lines), min_size=1, max_size=8))
@example(lines=[b"\x1c", GOOD])  # str.strip() takes the separators \x1c-\x1f for blanks: it went unanswered
def test_every_batch_line_is_answered_and_the_batch_carries_on(lines):
    code, out = _batch(b"\n".join(lines) + b"\n")
    assert len(out) == len(lines)
    for number, (line, result) in enumerate(zip(lines, out, strict=True), 1):
        if line == GOOD:
            assert "error" not in result and result["mode"] == "CAR_LIKE"
        elif "error" in result:
            assert result["error"].startswith(f"line {number}: ") and "\n" not in result["error"]
            assert len(result["error"]) < 400  # one readable line, not the input echoed back
        else:  # an oversized but valid line is refused; only a small valid object is solved
            assert len(line) <= cli.MAX_LINE_BYTES
    assert code == (1 if any("error" in r for r in out) else 0)


def test_a_bad_line_names_what_was_wrong():
    code, out = _batch(b'{"vx": 1e308}\n{"wz": ' + b"9" * 401 + b'}\n{"vz": 1}\n' + b"[" * 5000 + b"\n")
    errors = [o["error"] for o in out]
    assert code == 1
    assert errors[0].startswith("line 1: vx: ") and "out of range" in errors[0] and "m/s" in errors[0]
    assert errors[1].startswith("line 2: wz: ") and "out of range" in errors[1]
    assert errors[2] == "line 3: unknown key 'vz' (expected mode, vx, vy, wz)"
    assert errors[3] == "line 4: nested too deeply"


def test_the_command_range_is_the_nodes():
    limit = ControllerConfig.command_range * MODEL.top_speed
    inside, outside = 0.99 * limit, 1.01 * limit
    code, out = _batch(json.dumps({"vx": inside}).encode() + b"\n" + json.dumps({"vx": outside}).encode())
    assert "error" not in out[0] and "error" in out[1]
    code, out = _batch(json.dumps({"vx": 1e300}).encode(), command_range=1e6)
    assert "error" in out[0]
    wider = 2 * ControllerConfig.command_range
    assert _batch(json.dumps({"vx": outside}).encode(), command_range=wider)[0] == 0
