"""Output paths of the command lines: refused before any work when unusable, written whole or not at all.

Why here, beside `arguments`: every command that writes a file or a folder should say at once,
naming the option, that its output cannot be written there (a directory given as a file, a
file given as a folder, a parent that is a file), not after a minute-long run; and what it
writes must never be left half-written by an error or an interrupt (a temporary file renamed
into place).
"""

from __future__ import annotations

import argparse
import json
import math
import os
from collections.abc import Callable
from pathlib import Path

from archimede_description.inputs import shown


def _blocking_ancestor(path: Path) -> Path | None:
    """The nearest existing ancestor of `path` that is not a directory, if any."""
    for parent in path.parents:
        if parent.exists():
            return None if parent.is_dir() else parent
    return None


def _checked(option: str, text: str, what: str, check: Callable[[Path], str | None]) -> Path:
    if not text:
        raise argparse.ArgumentTypeError(f"{option} must name a {what}, got ''")
    path = Path(text)
    try:
        problem = check(path) or (
            f"{blocker} is a file, not a directory" if (blocker := _blocking_ancestor(path)) else None)
    except (OSError, ValueError) as exc:  # a name too long for the file system, a NUL byte
        problem = f"cannot be used: {getattr(exc, 'strerror', None) or exc}"
    if problem:
        raise argparse.ArgumentTypeError(f"{option} {shown(text)}: {problem}")
    return path


def output_file(option: str, suffix: str | None = None) -> Callable[[str], Path]:
    """A parser for an option naming a file to write (with `suffix`, e.g. ".png", when given)."""
    def check(path: Path) -> str | None:
        if suffix is not None and path.suffix.lower() != suffix:
            return f"the file name must end in {suffix}"
        return "is a directory, not a file" if path.is_dir() else None

    return lambda text: _checked(option, text, "file", check)


def output_folder(option: str) -> Callable[[str], Path]:
    """A parser for an option naming a folder to write into (created when missing)."""
    def check(path: Path) -> str | None:
        return "is a file, not a folder" if path.exists() and not path.is_dir() else None

    return lambda text: _checked(option, text, "folder", check)


def replace_atomically(path: Path, write: Callable[[Path], object]) -> Path:
    """Call write(temporary path) beside `path`, then rename it into place; nothing is left on error.

    The temporary name keeps the suffix, so writers that pick a format by it (a PNG) still do.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def write_text(path: Path, text: str) -> Path:
    """`text` into `path`, whole or not at all."""
    return replace_atomically(path, lambda tmp: tmp.write_text(text))


def write_json(path: Path, data: dict) -> Path:
    """Strict JSON, whole or not at all (a non-finite number, say a failed trial's RMS, is written as
    null: the JSON standard has no NaN or Infinity, and strict readers refuse them)."""
    text = json.dumps(_plain(data), indent=2, allow_nan=False)
    return write_text(path, text + "\n")


def _plain(value):
    """JSON's types only; numpy's arrays and scalars by their own conversion (this package has no numpy)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "tolist"):  # a numpy array or scalar
        return _plain(value.tolist())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, (str, int)):
        return value
    raise TypeError(f"cannot write {type(value).__name__} to JSON")
