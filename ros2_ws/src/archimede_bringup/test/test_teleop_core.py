"""Teleop's core: keys and joystick samples to commands, the dead-man in both."""

from __future__ import annotations

import math

import pytest

from archimede_bringup.teleop.core import (
    ZERO_REPEATS,
    JoyMap,
    Joystick,
    Keyboard,
    Speeds,
    Teleop,
    decode_keys,
    default_speeds,
    joy_map_from_dict,
    rover_limits,
)
from archimede_description import load_rover
from archimede_kinematics.modes import Mode


def _speeds() -> Speeds:
    return default_speeds(load_rover())


def _run(source, start: float, end: float, step: float = 0.05):
    out, t = [], start
    while t <= end + 1e-9:
        out.append((round(t, 3), source.output(t)))
        t += step
    return out


def test_keys_decode_arrows_and_ignore_other_bytes():
    keys, ignored = decode_keys(b"i\x1b[A\x1b[D\xff\xfe\x00\x1b[15~k")
    assert keys == ["i", "UP", "LEFT", "k"]
    assert ignored == 3 + 5  # three stray bytes and F5's escape sequence


def test_a_held_key_drives_and_letting_go_stops_within_the_hold():
    kb = Keyboard(_speeds(), hold=0.6)
    for t in (0.0, 0.5, 0.55, 0.6):  # first press, then autorepeat after its delay
        kb.key("i", t)
    outs = _run(kb, 0.0, 2.0)
    moving = [t for t, o in outs if o is not None and o != (0.0, 0.0, 0.0)]
    zeros = [t for t, o in outs if o == (0.0, 0.0, 0.0)]
    assert moving[0] == 0.0 and moving[-1] <= 0.6 + 0.6  # last repeat + hold
    assert len(zeros) == ZERO_REPEATS and zeros[0] > moving[-1]
    assert all(o is None for t, o in outs if t > zeros[-1])  # then silence: nothing keeps it going


def test_stop_key_and_mode_key_stop_at_once():
    kb = Keyboard(_speeds(), hold=0.6)
    kb.key("i", 0.0)
    assert kb.output(0.1)[0] > 0.0
    assert kb.key(" ", 0.15) == "stop"
    assert kb.output(0.2) == (0.0, 0.0, 0.0)
    kb.key("u", 0.3)
    kb.key("2", 0.35)
    assert kb.mode == Mode.SYMMETRIC_ACKERMANN
    assert kb.output(0.4) == (0.0, 0.0, 0.0)


def test_speed_keys_scale_and_say_the_rovers_limit():
    speeds = _speeds()
    kb = Keyboard(speeds, hold=0.6)
    before = speeds.linear
    kb.key("w", 0.0)
    assert speeds.linear == pytest.approx(before * 1.1)
    note = ""
    for _ in range(20):
        note = kb.key("q", 0.0)
    top, turn = rover_limits(load_rover())
    assert speeds.linear == top and speeds.angular == turn
    assert "limit" in note


@pytest.mark.parametrize("value", [0.0, -1.0, math.inf, 100.0])
def test_default_speeds_refuse_what_the_rover_cannot(value):
    with pytest.raises(ValueError, match="--speed"):
        default_speeds(load_rover(), linear=value)


def test_joystick_moves_only_with_the_deadman_held():
    js = Joystick(_speeds(), JoyMap())
    axes = [0.5, 1.0, -0.25, 0.0]
    buttons = [0] * 12
    js.sample(axes, buttons, 0.0)
    assert js.output(0.01) is None  # dead-man not held: nothing at all
    buttons[5] = 1
    js.sample(axes, buttons, 0.1)
    vx, vy, wz = js.output(0.11)
    s = js.speeds
    assert (vx, vy, wz) == pytest.approx((1.0 * s.linear, 0.5 * s.linear, -0.25 * s.angular))
    buttons[5] = 0
    js.sample(axes, buttons, 0.2)
    after = [js.output(0.2 + k * 0.05) for k in range(ZERO_REPEATS + 1)]
    assert after == [(0.0, 0.0, 0.0)] * ZERO_REPEATS + [None]


def test_a_silent_joystick_stops_the_rover_on_the_timer():
    """The authors' node checked the timeout only when a sample came; here the tick checks it."""
    js = Joystick(_speeds(), JoyMap(timeout=0.5))
    buttons = [0] * 8
    buttons[5] = 1
    js.sample([0.0, 1.0, 0.0], buttons, 0.0)
    assert js.output(0.4)[0] > 0.0
    assert js.output(0.51) == (0.0, 0.0, 0.0)
    assert "no joystick sample" in js.warning


@pytest.mark.parametrize("axes", [[0.0, math.nan, 0.0], [0.0, 7.0, 0.0], [0.0]])
def test_bad_joystick_samples_stop_and_say_why(axes):
    js = Joystick(_speeds(), JoyMap())
    buttons = [0] * 8
    buttons[5] = 1
    js.sample([0.0, 1.0, 0.0], buttons, 0.0)
    note = js.sample(axes, buttons, 0.1)
    assert note and ("refused" in note or "needs" in note)
    assert js.output(0.15) == (0.0, 0.0, 0.0)


def test_mode_button_asks_once_per_press_and_teleop_waits_for_the_status():
    js = Joystick(_speeds(), JoyMap())
    tele = Teleop(None, js)
    buttons = [0] * 9
    buttons[1] = 1  # A: car-like
    js.sample([0.0, 0.0, 0.0], buttons, 0.0)
    out, _ = tele.output(0.0)
    assert out.mode == Mode.CAR_LIKE and out.twist == (0.0, 0.0, 0.0)
    js.sample([0.0, 0.0, 0.0], buttons, 0.05)  # still held: no second request
    assert js.mode is None
    assert tele.status(int(Mode.CAR_LIKE)) == "mode CAR_LIKE in force"
    assert tele.output(0.1)[0].mode is None
    buttons[3] = 1
    js.sample([0.0, 0.0, 0.0], buttons, 0.2)
    tele.output(0.2)
    _, note = tele.output(0.2 + Teleop.MODE_TRIES_S + 0.1)
    assert "not taken" in note


@pytest.mark.parametrize("data, message", [
    ({"deadman": 1, "modes": {1: "PARALLEL"}}, "both the dead-man"),
    ({"axis_vx": -1}, "axis_vx"),
    ({"axis_vx": 10**400}, "axis_vx"),
    ({"timeout": "soon"}, "timeout"),
    ({"deadzone": 1.5}, "deadzone"),
    ({"speed": 3}, "unknown key 'speed'"),
    ({"modes": {2: "FLYING"}}, "unknown mode"),
    ([1, 2], "mapping"),
])
def test_joy_map_files_are_checked(data, message):
    with pytest.raises(ValueError, match=message):
        joy_map_from_dict(data)
