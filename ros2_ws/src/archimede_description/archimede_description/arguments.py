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


def positive_number(name: str) -> Callable[[str], float]:
    """A parser for option `name` that accepts a finite float above zero."""
    finite = finite_number(name)

    def parse(text: str) -> float:
        value = finite(text)
        if value <= 0.0:
            raise argparse.ArgumentTypeError(f"{name} must be positive, got {text!r}")
        return value

    return parse


def non_negative_number(name: str) -> Callable[[str], float]:
    """A parser for option `name` that accepts a finite float of zero or more."""
    finite = finite_number(name)

    def parse(text: str) -> float:
        value = finite(text)
        if value < 0.0:
            raise argparse.ArgumentTypeError(f"{name} must not be negative, got {text!r}")
        return value

    return parse
