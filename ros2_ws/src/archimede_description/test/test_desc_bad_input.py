"""A rover file of any content loads or fails with one line naming the key or the file, never more.

Mutations of the shipped description (a value replaced by something hostile, a key dropped or
added, the text cut or its bytes flipped) and files that are no description at all (a
directory, binary, non-UTF-8, nested thousands deep, an alias bomb, far too large).
"""

from __future__ import annotations

import copy
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from archimede_description import DescriptionError, load_rover
from archimede_description.rover import MAX_FILE_BYTES, default_description_path

SHIPPED_TEXT = default_description_path().read_text()
SHIPPED = yaml.safe_load(SHIPPED_TEXT)
# Each example dumps and loads the whole file with the pure-Python YAML (tens of ms): a modest count.
SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _leaves(node, path=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _leaves(v, (*path, i))
    else:
        yield path


LEAVES = list(_leaves(SHIPPED))
HOSTILE_VALUES = st.one_of(
    st.sampled_from([10**400, -(10**400), 1e308, -1e308, float("inf"), float("nan"), -0.0, 0, "", "1e308",
                     "1.0e+308", "١٢", None, True, [], {}, [[[[[]]]]], {"a": {"b": {}}}, "x" * 10_000]),
    st.integers(), st.floats(), st.text(max_size=30),
    st.lists(st.integers(), max_size=5), st.dictionaries(st.text(max_size=5), st.integers(), max_size=3),
)


def _load(data: bytes):
    """load_rover on these bytes in a file of its own (the loader caches by path and mtime)."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "rover.yaml"
        path.write_bytes(data)
        try:
            return load_rover(path), None
        except DescriptionError as exc:
            return None, exc


def _assert_clear(exc: DescriptionError | None) -> None:
    if exc is not None:
        text = str(exc)
        assert "\n" not in text and 0 < len(text) < 2000, text
        assert exc.key or "rover.yaml" in text, text  # names the key, or else the file


@SETTINGS
@given(path=st.sampled_from(LEAVES), value=HOSTILE_VALUES)
def test_a_hostile_value_anywhere_loads_or_is_named_by_its_key(path, value):
    data = copy.deepcopy(SHIPPED)
    node = data
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    rover, exc = _load(yaml.safe_dump(data, allow_unicode=True).encode())
    _assert_clear(exc)
    if exc is not None:
        assert exc.key, exc  # the file is YAML: the error is about a key
        assert exc.key.split(".")[0] == str(path[0]) or exc.key.split("[")[0] == str(path[0]), (exc.key, path)


@SETTINGS
@given(path=st.sampled_from(LEAVES), extra=st.text(min_size=1, max_size=20))
def test_a_missing_or_unknown_key_is_named(path, extra):
    data = copy.deepcopy(SHIPPED)
    node = data
    for part in path[:-1]:
        node = node[part]
    if isinstance(node, dict):
        del node[path[-1]]
        node[extra] = 1
    _, exc = _load(yaml.safe_dump(data, allow_unicode=True).encode())
    _assert_clear(exc)


@SETTINGS
@given(cut=st.integers(0, len(SHIPPED_TEXT)), flips=st.lists(
    st.tuples(st.integers(0, len(SHIPPED_TEXT.encode()) - 1), st.integers(0, 255)), max_size=6))
def test_cut_or_corrupted_bytes_load_or_fail_in_one_line(cut, flips):
    raw = bytearray(SHIPPED_TEXT.encode())
    for at, byte in flips:
        raw[at] = byte
    _, exc = _load(bytes(raw[:max(cut, 1)]) if flips == [] else bytes(raw))
    _assert_clear(exc)


@pytest.mark.parametrize(("content", "fragment"), [
    (b"\xff\xfe\x00\x00garbage", "not UTF-8"),
    (b"name: Archim\xe8de\n", "not UTF-8"),
    (b"a: 1\x00\n", "binary"),
    (b"", "mapping at the top level"),
    (b"- 1\n- 2\n", "mapping at the top level"),
    (b"a: " + b"[" * 2000 + b"]" * 2000 + b"\n", "nested too deeply"),
    (b"geometry: {wheelbase: " + b"9" * 5000 + b"}\n", "not a rover description"),
    (b"a: [unclosed\n", "not valid YAML"),
    (b"a: !!python/object:os.system {}\n", "not valid YAML"),
    (b"x" * (MAX_FILE_BYTES + 1), "more than"),
])
def test_a_file_that_is_no_description_is_named(content, fragment):
    _, exc = _load(content)
    assert exc is not None and fragment in str(exc), exc
    _assert_clear(exc)


def test_an_alias_bomb_is_refused_quickly():
    lines = ['a0: &a0 ["x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 12)]
    lines += ["name: *a11"]  # 9**12 strings if expanded
    _, exc = _load("\n".join(lines).encode())
    assert exc is not None and len(str(exc)) < 2000
    _assert_clear(exc)


def test_a_directory_or_a_missing_file_is_named(tmp_path):
    for path, fragment in ((tmp_path, "Is a directory"), (tmp_path / "none.yaml", "No such file")):
        with pytest.raises(DescriptionError, match=fragment):
            load_rover(path)
