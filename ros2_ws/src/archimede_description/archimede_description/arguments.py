"""Number parsers for the packages' command lines (argparse `type=`).

Why here: every command line of the stack sits above this package, and a bad number should be
refused the same way, naming the option, whichever command reads it.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def finite_number(name: str) -> Callable[[str], float]:
    """A parser for option `name` that accepts any finite float."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        return value

    return parse


def _finite_and(name: str, holds: Callable[[float], bool], must: str) -> Callable[[str], float]:
    """A parser for option `name`: a finite float for which `holds` is true, else "name must ..."."""
    finite = finite_number(name)

    def parse(text: str) -> float:
        value = finite(text)
        if not holds(value):
            raise argparse.ArgumentTypeError(f"{name} must {must}, got {text!r}")
        return value

    return parse


def positive_number(name: str) -> Callable[[str], float]:
    """A parser for option `name` that accepts a finite float above zero."""
    return _finite_and(name, lambda v: v > 0.0, "be positive")


def non_negative_number(name: str) -> Callable[[str], float]:
    """A parser for option `name` that accepts a finite float of zero or more."""
    return _finite_and(name, lambda v: v >= 0.0, "not be negative")
