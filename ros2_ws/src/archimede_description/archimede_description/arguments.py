"""Number parsers for the packages' command lines (argparse `type=`).

Why here: every command line of the stack sits above this package, and a bad number should be
refused the same way, naming the option, whichever command reads it. The parsers are strict on
purpose: plain ASCII decimal text only (Python's float() also takes "١٢", "1_000" and
"infinity"), finite, and within the option's bounds, so that no absurd value reaches code that
would overflow, allocate without end or wait forever on it.
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable

# A decimal number as a person types it: optional sign, digits with an optional point, optional exponent.
# The non-finite words are let through to be refused by name ("must be finite"), not as non-numbers.
_DECIMAL = re.compile(r"[+-]?((\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|inf|infinity|nan)", re.IGNORECASE)
_INTEGER = re.compile(r"[+-]?\d+")
MAX_NUMBER_TEXT = 64  # characters: no finite float or bounded integer needs more


def _text(name: str, text: str, pattern: re.Pattern, what: str) -> str:
    shown = text if len(text) <= MAX_NUMBER_TEXT else f"{text[:20]}... ({len(text)} characters)"
    if len(text) > MAX_NUMBER_TEXT or not text.isascii() or not pattern.fullmatch(text.strip()):
        raise argparse.ArgumentTypeError(f"{name} must be {what}, got {shown!r}")
    return text.strip()


def parse_finite(name: str, text: str) -> float:
    """`text` as a finite float, or ArgumentTypeError naming `name` (also for other parsers' use)."""
    value = float(_text(name, text, _DECIMAL, "a number"))
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
    return value


def finite_number(name: str, *, low: float | None = None, high: float | None = None,
                  unit: str = "") -> Callable[[str], float]:
    """A parser for option `name` that accepts a finite float, within [low, high] when given."""
    def parse(text: str) -> float:
        value = parse_finite(name, text)
        _check_range(name, value, text, low, high, unit)
        return value

    return parse


def _check_range(name: str, value: float, text: str, low, high, unit: str) -> None:
    unit = f" {unit}" if unit else ""
    if low is not None and high is not None and not low <= value <= high:
        raise argparse.ArgumentTypeError(f"{name} must be between {low:g} and {high:g}{unit}, got {text!r}")
    if low is not None and value < low:
        raise argparse.ArgumentTypeError(f"{name} must be at least {low:g}{unit}, got {text!r}")
    if high is not None and value > high:
        raise argparse.ArgumentTypeError(f"{name} must be at most {high:g}{unit}, got {text!r}")


def _finite_and(name: str, holds: Callable[[float], bool], must: str, high: float | None,
                unit: str) -> Callable[[str], float]:
    """A parser for option `name`: a finite float for which `holds` is true, else "name must ..."."""
    def parse(text: str) -> float:
        value = parse_finite(name, text)
        if not holds(value):
            raise argparse.ArgumentTypeError(f"{name} must {must}, got {text!r}")
        _check_range(name, value, text, None, high, unit)
        return value

    return parse


def positive_number(name: str, *, high: float | None = None, unit: str = "") -> Callable[[str], float]:
    """A parser for option `name` that accepts a finite float above zero (and at most `high`)."""
    return _finite_and(name, lambda v: v > 0.0, "be positive", high, unit)


def non_negative_number(name: str, *, high: float | None = None, unit: str = "") -> Callable[[str], float]:
    """A parser for option `name` that accepts a finite float of zero or more (and at most `high`)."""
    return _finite_and(name, lambda v: v >= 0.0, "not be negative", high, unit)


def parse_integer(name: str, text: str, low: int | None = None, high: int | None = None) -> int:
    """`text` as an integer within [low, high], or ArgumentTypeError naming `name`."""
    value = int(_text(name, text, _INTEGER, "a whole number"))
    if low is not None and value < low:
        must = {0: "not be negative", 1: "be positive"}.get(low, f"be at least {low}")
        raise argparse.ArgumentTypeError(f"{name} must {must}, got {text!r}")
    if high is not None and value > high:
        raise argparse.ArgumentTypeError(f"{name} must be at most {high}, got {text!r}")
    return value


def integer(name: str, *, low: int | None = None, high: int | None = None) -> Callable[[str], int]:
    """A parser for option `name` that accepts a whole number within [low, high]."""
    return lambda text: parse_integer(name, text, low, high)


class UsageError(Exception):
    """A bad command-line argument; the message names it. Every command line exits 2 on it."""


def overridden_rover(items: list[str] | None, option: str = "--set"):
    """`option` key=value pairs (values read as YAML scalars) -> (overrides, the rover description
    with them applied and validated like the file itself); UsageError naming the bad pair."""
    import yaml

    from archimede_description.inputs import shown
    from archimede_description.rover import load_rover, with_overrides
    from archimede_description.schema import DescriptionError

    overrides: dict[str, object] = {}
    for item in items or ():
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise UsageError(f"{option}: expected key=value, got {shown(item)}")
        try:
            overrides[key.strip()] = yaml.safe_load(text)
        except (yaml.YAMLError, RecursionError, ValueError):  # ValueError: an integer past the digit limit
            raise UsageError(f"{option} {key}: cannot read value {shown(text)}") from None
    rover = load_rover()
    if overrides:
        try:
            rover = with_overrides(rover, overrides)
        except DescriptionError as exc:
            raise UsageError(f"{option} {exc}") from None
    return overrides, rover
