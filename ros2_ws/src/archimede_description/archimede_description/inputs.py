"""Reading the files users hand to the stack, and showing bad values in one short line.

Why here: every package reads some user file (the rover description, terrains, reference
recordings, fidelity reports) and each must refuse a directory, a missing file, binary or
non-UTF-8 bytes, a file far too large or nested too deeply with one message naming the file,
never a traceback; and an error quoting a value must stay one readable line even when the
value is a 400-digit integer or a list of a million items. The bottom package holds the one
copy of both.
"""

from __future__ import annotations

import json
import os
import reprlib
from pathlib import Path

DEFAULT_MAX_BYTES = 64 * 1024 * 1024  # far above any input file of the stack, far below a memory problem

_SHORT = reprlib.Repr()
_SHORT.maxlevel = 3
_SHORT.maxlist = _SHORT.maxtuple = _SHORT.maxdict = _SHORT.maxset = 6
_SHORT.maxstring = 60
_SHORT.maxlong = 24
_SHORT.maxother = 60


class InputFileError(ValueError):
    """A user file cannot be used; the message names the file and why."""


def shown(value: object) -> str:
    """repr(value) cut to one short line (large numbers, long strings and deep lists elided)."""
    return _SHORT.repr(value)


def read_text(path: str | os.PathLike, what: str = "file", max_bytes: int = DEFAULT_MAX_BYTES) -> str:
    """The UTF-8 text of a user file, or InputFileError naming `what`, the path and the reason."""
    p = Path(path)
    try:
        with p.open("rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size > max_bytes:
                raise InputFileError(f"{what} {p}: {size} bytes, more than the {max_bytes} it may have")
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise InputFileError(f"cannot read {what} {p}: {exc.strerror or exc}") from None
    if len(data) > max_bytes:  # a pipe or a file growing while read
        raise InputFileError(f"{what} {p}: more than the {max_bytes} bytes it may have")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(f"{what} {p}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
                             f"{exc.start})") from None
    if "\x00" in text:
        raise InputFileError(f"{what} {p}: binary data (a NUL byte at character {text.index(chr(0))})")
    return text


def parse_json(text: str, where: str = "") -> object:
    """Strict JSON (no NaN or Infinity, as the standard says), or InputFileError naming `where`."""
    def no_constant(name: str):
        raise ValueError(f"{name} is not JSON (the standard has no non-finite numbers)")

    prefix = f"{where}: " if where else ""
    try:
        return json.loads(text, parse_constant=no_constant)
    except RecursionError:
        raise InputFileError(f"{prefix}nested too deeply") from None
    except ValueError as exc:  # bad syntax, a constant refused above, an integer past Python's digit limit
        raise InputFileError(f"{prefix}not valid JSON: {exc}") from None


def load_json(path: str | os.PathLike, what: str = "file", max_bytes: int = DEFAULT_MAX_BYTES) -> object:
    """A user JSON file parsed strictly; InputFileError names the file and what is wrong."""
    return parse_json(read_text(path, what, max_bytes), f"{what} {Path(path)}")
