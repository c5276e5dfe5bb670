"""Opening MCAP files with errors that name the file and say what is wrong with it.

Every command that reads a recording goes through here first, so a missing file, something that
is not MCAP, or a file whose writer was killed gives one clear sentence instead of a traceback.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from typing import BinaryIO

import zstandard
from mcap.exceptions import EndOfFile, McapError
from mcap.stream_reader import CRCValidationError

MCAP0_MAGIC = b"\x89MCAP0\r\n"  # at both ends of every MCAP file (spec: Magic)
MIN_SIZE = 2 * len(MCAP0_MAGIC)

# What unpacking a damaged chunk raises: a CRC mismatch, or the decompressor failing first.
# OverflowError: a damaged size field too large for the decompressor's C integer.
DAMAGED_CHUNK = (CRCValidationError, McapError, zstandard.ZstdError, RuntimeError, ValueError, OverflowError)
# What the mcap reader raises on a damaged record besides its own errors: a text field that is not
# UTF-8 (UnicodeDecodeError, a ValueError), a length field that runs past its record (struct.error).
UNREADABLE = (*DAMAGED_CHUNK, struct.error)


class BagError(Exception):
    """A recording that cannot be used as asked; the message names the file and the problem."""

    def __init__(self, path: Path | str, problem: str):
        super().__init__(f"{path}: {problem}")
        self.path = Path(path)
        self.problem = problem


def require_mcap(path: Path | str) -> Path:
    """The path, if it is an MCAP file starting with the MCAP magic; else a BagError."""
    path = Path(path)
    if not path.exists():
        raise BagError(path, "no such file")
    if path.is_dir():
        raise BagError(path, "is a directory, not an .mcap file")
    with path.open("rb") as f:
        head = f.read(len(MCAP0_MAGIC))
    if head != MCAP0_MAGIC:
        what = "empty" if not head else "does not start with the MCAP magic bytes"
        raise BagError(path, f"not an MCAP file ({what})")
    return path


def is_complete(path: Path) -> bool:
    """True if the file ends with the closing magic, i.e. its writer finished it."""
    size = path.stat().st_size
    if size < MIN_SIZE:
        return False
    with path.open("rb") as f:
        f.seek(size - len(MCAP0_MAGIC))
        return f.read() == MCAP0_MAGIC


def require_complete(path: Path | str) -> Path:
    path = require_mcap(path)
    if not is_complete(path):
        raise BagError(path, "truncated: it has no footer, so its writer did not finish "
                             "(killed or out of disk); `archimede bag recover` saves its complete chunks")
    return path


class WholeReads:
    """A file whose reads are all-or-nothing, for the sequential MCAP reader.

    The library turns a read cut short by the end of the file into a bare struct or decompression
    error; here it becomes EndOfFile, which is what a truncated recording is. A read longer than
    what is left of the file (a damaged length field claiming terabytes) is one too, refused
    before anything is allocated for it.
    """

    def __init__(self, stream: BinaryIO):
        self._stream = stream
        self._size = os.fstat(stream.fileno()).st_size

    def read(self, size: int = -1) -> bytes:
        if size > self._size - self._stream.tell():
            raise EndOfFile()
        data = self._stream.read(size)
        if size > 0 and len(data) < size:
            raise EndOfFile()
        return data
