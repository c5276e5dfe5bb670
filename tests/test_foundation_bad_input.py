"""Bad numbers on every command line end in one clear line naming the option, never a traceback.

The options are not listed here: they are read from the argparse parsers of every `archimede`
subcommand (captured as each command builds its parser), so an option added later is fuzzed
too. Each option's parser (`type=`) is called directly with hostile text (fast), then the
rejected values go through the real dispatcher in-process (argparse rejects them before any
work starts), and a few through `./archimede` as processes, where a traceback would reach
stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import json
import math
import subprocess
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from archimede_bringup.cli import FIDELITY, SUBCOMMANDS
from archimede_bringup.cli import main as archimede

ROOT = Path(__file__).resolve().parents[1]
HOSTILE = ["1e308", "-1e308", "1.8e308", "inf", "-inf", "nan", "NaN", "infinity", "-0.0", "", " ", "-",
           "9" * 400, "-" + "9" * 400, "9" * 5000, "1e-400", "4.9e-324", "0x10", "1_000", "١٢", "²", "1e",
           ".", "+", "1,5", "1e308,1e308", "1-99999999999999999999", "\x00", "\udcff", "🚀"]


# Every command line a user types: the dispatcher's subcommands, and `sim fidelity` (the fidelity
# package's own parser, which `sim` hands over to).
COMMANDS = {name: module for name, (module, _) in SUBCOMMANDS.items()} | {"sim fidelity": FIDELITY[0]}


class _Captured(Exception):
    def __init__(self, parser):
        self.parser = parser


def _capture(name: str) -> argparse.ArgumentParser:
    """The parser subcommand `name` builds, taken from its first parse_args call."""
    module = importlib.import_module(COMMANDS[name])

    def grab(self, *args, **kwargs):
        raise _Captured(self)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(argparse.ArgumentParser, "parse_args", grab)
        patch.setattr(argparse.ArgumentParser, "parse_known_args", grab)
        try:
            module.main([])
        except _Captured as got:
            return got.parser
    raise AssertionError(f"archimede {name} parsed no arguments")


def _typed_actions(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """(subcommand path, action) of every argument with a type, through nested subcommands."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub_name, sub in action.choices.items():
                yield from _typed_actions(sub, (*path, sub_name))
        elif action.type is not None:
            yield path, action


def _options():
    out = []
    for name in COMMANDS:
        for path, action in _typed_actions(_capture(name)):
            flag = next((o for o in action.option_strings if o.startswith("--")),
                        action.option_strings[0] if action.option_strings else action.dest)
            out.append(pytest.param(name, path, action, id=f"{name}{''.join(' ' + p for p in path)} {flag}"))
    return out


OPTIONS = _options()


def _sane(value) -> bool:
    if isinstance(value, bool):
        return True
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, int):
        return abs(value) < 2**63
    if isinstance(value, list | tuple):
        return all(_sane(v) for v in value)
    return True  # a Path, a mode name, a remap pair: not a number


def _parse(action, text):
    """(accepted, value) of one option's parser on text, as argparse would call it."""
    try:
        return True, action.type(text)
    except (argparse.ArgumentTypeError, ValueError, TypeError):  # what argparse turns into a usage error
        return False, None


@pytest.mark.parametrize(("name", "path", "action"), OPTIONS)
def test_no_option_takes_a_bare_float_or_int(name, path, action):
    """float() and int() take nan, inf and 400-digit numbers: every number goes through the shared
    bounded parsers (archimede_description.arguments)."""
    assert action.type not in (float, int), f"{action.option_strings or action.dest}: use arguments.py"


numbers_as_text = st.one_of(
    st.sampled_from(HOSTILE),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-(10**450), max_value=10**450).map(str),
    st.text(max_size=40),
    st.lists(st.sampled_from(HOSTILE[:12]), min_size=2, max_size=4).map(",".join),
)


@pytest.mark.parametrize(("name", "path", "action"), OPTIONS)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=numbers_as_text)
def test_every_option_parser_refuses_or_returns_a_sane_value(name, path, action, text):
    accepted, value = _parse(action, text)
    assert not accepted or _sane(value), f"{text!r} accepted as {value!r}"


@pytest.mark.parametrize(("name", "path", "action"), OPTIONS)
def test_a_number_is_plain_ascii_decimal(name, path, action):
    """float() and int() also read other scripts' digits and underscores: "١" is 1.0 to Python,
    and nothing a user meant for a rover. An option that takes 1 refuses its look-alikes."""
    if not _parse(action, "1")[0] or _parse(action, "x1")[0]:
        pytest.skip("not a number option")
    for look_alike in ("١", "۱", "１", "𝟏", "1_0", "¹"):
        assert not _parse(action, look_alike)[0], look_alike


def _in_process(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = archimede(argv)
        except SystemExit as exc:
            code = exc.code
    return code, err.getvalue()


@pytest.mark.parametrize(("name", "path", "action"), OPTIONS)
def test_a_refused_value_is_a_usage_error_naming_the_option(name, path, action):
    """Through the dispatcher, as a user types it: exit 2, the option named, no traceback."""
    refused = [t for t in HOSTILE if not _parse(action, t)[0]]
    if not refused:
        pytest.skip("this option takes any text (a path or a name)")
    flag = next((o for o in action.option_strings if o.startswith("--")), None) or (
        action.option_strings[0] if action.option_strings else None)
    for text in refused:
        argv = [*name.split(), *path, f"{flag}={text}" if flag else "--", *([] if flag else [text])]
        code, err = _in_process(argv)
        lines = err.strip().splitlines()
        assert code == 2, (argv, err)
        assert "Traceback" not in err and lines, (argv, err)
        assert (flag or action.dest) in lines[-1] or (action.metavar or "") in lines[-1], (argv, lines[-1])


def _run(*args, stdin=None, env=None):
    return subprocess.run([str(ROOT / "archimede"), *args], input=stdin, capture_output=True, timeout=120,
                          env=env)


def test_as_processes_no_traceback_reaches_stderr(tmp_path):
    import os

    from archimede_description.rover import default_description_path

    not_utf8 = tmp_path / "latin1.yaml"
    not_utf8.write_bytes(b"name: Archim\xe8de\n")
    big = default_description_path().read_text().replace("wheelbase:", "wheelbase: " + "9" * 400 + " #", 1)
    (tmp_path / "big.yaml").write_text(big)
    big_env = {"ARCHIMEDE_DESCRIPTION": str(tmp_path / "big.yaml")}
    cases = [  # (argv, environment, named in the one line, exit code: 2 usage, 1 for describe's check)
        (["kinematics", "solve", "--vx", "1e308"], None, "--vx", 2),
        (["kinematics", "solve", "--wz=-1e300", "--mode", "IN_PLACE"], None, "--wz", 2),
        (["describe"], {"ARCHIMEDE_DESCRIPTION": str(tmp_path)}, "Is a directory", 1),
        (["driver", "scan"], {"ARCHIMEDE_DESCRIPTION": str(not_utf8)}, "not UTF-8", 2),
        (["sim", "drop", "--out", str(tmp_path / "o"), "--reference", str(not_utf8)], None, "--reference", 2),
        (["kinematics", "solve"], big_env, "geometry.wheelbase", 2),
    ]
    for argv, env, named, code in cases:
        result = _run(*argv, env={**os.environ, **(env or {})})
        err = result.stderr.decode()
        assert result.returncode == code, (argv, err)
        assert "Traceback" not in err and named in err and len(err.strip().splitlines()) == 1, (argv, err)
    assert not (tmp_path / "o").exists()


def test_a_batch_through_the_process_answers_every_line():
    lines = [b'{"vx": 0.1}', b'{"vx": 1e308}', b'{"vx": ' + b"9" * 401 + b"}",
             b"[" * 100_000 + b"]" * 100_000, b"\xff\xfe\x00 binary", b'{"wz": 0.2, "mode": "IN_PLACE"}']
    result = _run("kinematics", "solve", "--batch", stdin=b"\n".join(lines) + b"\n")
    assert b"Traceback" not in result.stderr and result.returncode == 1
    out = [json.loads(line) for line in result.stdout.splitlines()]
    assert len(out) == len(lines)
    assert ["error" in o for o in out] == [False, True, True, True, True, False]
    assert all(o["error"].startswith(f"line {i + 1}: ") for i, o in enumerate(out) if "error" in o)
