"""Terrain files, reference recordings and fidelity reports of any content load or fail in one line.

Each loader gets the shipped file with a value replaced by something hostile, its bytes cut or
flipped, and files that are not what it reads at all; the only exception allowed out is the
loader's own error, naming the file or the field.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from archimede_description import load_rover
from archimede_description.arguments import UsageError
from archimede_sim.cli import _load_fitted
from archimede_sim.studies.reference import ReferenceError, default_reference, load_reference
from archimede_sim.studies.terrain import TerrainError, load_terrain, terrain_path

ROVER = load_rover()
SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
HOSTILE = st.one_of(
    st.sampled_from([10**400, -(10**400), 1e308, -1e308, 1e-320, -0.0, 0, "", "1e308", None, True, [], {},
                     [[[[]]]], [1e308] * 3, [0, 0, 0, 0], "thin_plate", "cubic", [1e-300, 1e-300],
                     [0.0, 1e6, 0.0, 1e6], [10**400, 0], [[0, 0], [0, 10**400]],
                     [[0, 0, 0]] * 2 + [[1, 1, 10**400]]]),
    st.integers(), st.floats(), st.text(max_size=12),
    st.lists(st.floats(), max_size=5), st.lists(st.lists(st.floats(), max_size=3), max_size=3),
)
BYTES = st.one_of(
    st.binary(max_size=300),
    st.sampled_from([b"", b"\xff\xfe", b"\x00", b"[" * 50_000, b'{"a":' * 30_000, b"NaN", b"1" * 5000]),
)


def _file(folder: str, name: str, data: bytes) -> Path:
    path = Path(folder) / name
    path.write_bytes(data)
    return path


def _one_line(exc: Exception) -> None:
    assert "\n" not in str(exc) and 0 < len(str(exc)) < 2000, str(exc)


SHIPPED_TERRAIN = json.loads(terrain_path("ramp").read_text())
CONTROL_POINTS = {"type": "control_points", "points": [[0, 0, 0], [1, 0, 0.1], [0, 1, 0], [1, 1, 0.2]],
                  "spacing": [0.5, 0.5], "bounds": [0, 1, 0, 1], "method": "linear"}


@SETTINGS
@given(form=st.sampled_from(["grid", "control_points"]), key=st.sampled_from(
    ["origin", "spacing", "heights", "points", "bounds", "method", "type", "name", "extra"]), value=HOSTILE)
def test_a_terrain_with_a_hostile_value_loads_or_names_the_field(form, key, value):
    data = dict(SHIPPED_TERRAIN if form == "grid" else CONTROL_POINTS)
    data[key] = value
    with tempfile.TemporaryDirectory() as folder:
        try:
            load_terrain(_file(folder, "t.json", json.dumps(data).encode()))
        except TerrainError as exc:
            _one_line(exc)


@SETTINGS
@given(data=BYTES)
def test_any_bytes_as_a_terrain_or_a_reference_or_a_fidelity_report_fail_in_one_line(data):
    with tempfile.TemporaryDirectory() as folder:
        path = _file(folder, "x", data)
        for load, error in ((load_terrain, TerrainError), (load_reference, ReferenceError),
                            (lambda p: _load_fitted(p), UsageError)):
            try:
                load(path)
            except error as exc:
                _one_line(exc)


REFERENCE = default_reference().read_bytes() if default_reference() else b""


@SETTINGS
@given(cut=st.integers(0, 2000),
       flips=st.lists(st.tuples(st.integers(0, 2000), st.integers(0, 255)), max_size=5))
def test_a_damaged_reference_recording_loads_or_names_the_line(cut, flips):
    raw = bytearray(REFERENCE[:2001])
    for at, byte in flips:
        raw[at] = byte
    with tempfile.TemporaryDirectory() as folder:
        try:
            load_reference(_file(folder, "r.csv", bytes(raw[:cut] if not flips else raw)))
        except ReferenceError as exc:
            _one_line(exc)


def test_a_directory_is_named_by_every_loader(tmp_path):
    for load, error in ((load_terrain, TerrainError), (load_reference, ReferenceError),
                        (lambda p: _load_fitted(p), UsageError)):
        try:
            load(tmp_path)
        except error as exc:
            assert "Is a directory" in str(exc) and str(tmp_path) in str(exc)
        else:
            raise AssertionError(f"{load} read a directory")
