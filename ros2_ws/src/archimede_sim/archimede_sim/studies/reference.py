"""The real drop measurement the studies are held against: its packaged copy and its reader.

Why a module of its own, beside `data/`: the drop runs, the sweeps, the fidelity tool, the demo and
the benches all compare with the same measurement; its file name and its format are said once, here.
`data/drop-test-experiment/README.md` gives its provenance.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from archimede_description.inputs import InputFileError, read_text, shown

REFERENCE_COLUMNS = ("Time", "Amplitude", "Smoothed")
DATA_DIR = Path(__file__).resolve().parent / "data" / "drop-test-experiment"
LEFT_PIN_DROP = DATA_DIR / "pin1_y_proc_valid.csv"  # the left pin's height through the drop, validated


def default_reference() -> Path | None:
    """The package's copy of the left-pin drop measurement, if this install carries it."""
    return LEFT_PIN_DROP if LEFT_PIN_DROP.is_file() else None


class ReferenceError(ValueError):
    """A reference file is wrong; the message names the file, the line or column."""


@dataclass(frozen=True)
class ReferenceSeries:
    t: np.ndarray       # s
    z: np.ndarray       # m
    source: str = ""


def load_reference(path: str | os.PathLike, column: str = "Smoothed") -> ReferenceSeries:
    """Read a `Time,Amplitude,Smoothed` CSV (the drop-test experiment's format) as (t, z)."""
    if column not in REFERENCE_COLUMNS[1:]:
        raise ReferenceError(f"column: must be one of {list(REFERENCE_COLUMNS[1:])}, got {column!r}")
    p = Path(path)
    try:
        lines = read_text(p, "reference file").splitlines()
        rows = list(csv.reader(lines))
    except InputFileError as exc:
        raise ReferenceError(str(exc)) from None
    except csv.Error as exc:  # a field past the csv module's size limit
        raise ReferenceError(f"{p}: not a CSV recording: {exc}") from None
    if not rows or [h.strip() for h in rows[0]] != list(REFERENCE_COLUMNS):
        got = rows[0] if rows else []
        raise ReferenceError(f"{p}: header must be {','.join(REFERENCE_COLUMNS)}, got {shown(','.join(got))}")
    index = REFERENCE_COLUMNS.index(column)
    t, z = [], []
    for number, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) != len(REFERENCE_COLUMNS):
            raise ReferenceError(f"{p}: line {number}: expected {len(REFERENCE_COLUMNS)} values, "
                                 f"got {len(row)}")
        try:
            values = [float(v) for v in row]
        except ValueError:
            raise ReferenceError(f"{p}: line {number}: not a number in {shown(row)}") from None
        if not all(math.isfinite(v) for v in values):
            raise ReferenceError(f"{p}: line {number}: non-finite value in {shown(row)}")
        t.append(values[0])
        z.append(values[index])
    t_arr, z_arr = np.array(t), np.array(z)
    if t_arr.size < 10:
        raise ReferenceError(f"{p}: needs at least 10 samples, got {t_arr.size}")
    if np.any(np.diff(t_arr) <= 0):
        bad = int(np.nonzero(np.diff(t_arr) <= 0)[0][0]) + 3
        raise ReferenceError(f"{p}: line {bad}: Time must increase")
    return ReferenceSeries(t_arr, z_arr, str(p))
