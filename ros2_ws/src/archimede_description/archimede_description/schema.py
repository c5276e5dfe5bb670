"""A small typed loader: dataclasses whose fields say their type and their bounds.

Why not a general schema library: the rover file is small, and what matters is that a bad file
fails with the dotted key and the reason ("steering.limits.fl.lower: must be below upper"),
which a dozen lines here do better than a dependency.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any

from archimede_description.inputs import shown


class DescriptionError(ValueError):
    """A rover or parameter file is wrong; the message starts with the offending key."""

    def __init__(self, key: str, reason: str):
        self.key = key
        self.reason = reason
        super().__init__(f"{key}: {reason}" if key else reason)


def bounded(*, gt: float | None = None, ge: float | None = None, le: float | None = None,
            lt: float | None = None, choices: tuple | None = None, **kwargs) -> Any:
    """A dataclass field with numeric bounds or a set of allowed values."""
    meta = {"gt": gt, "ge": ge, "le": le, "lt": lt, "choices": choices}
    return dataclasses.field(metadata=meta, **kwargs)


def _check_bounds(key: str, value: Any, meta: typing.Mapping) -> None:
    if meta.get("choices") is not None and value not in meta["choices"]:
        raise DescriptionError(key, f"must be one of {list(meta['choices'])}, got {shown(value)}")
    for name, test, words in (("gt", lambda v, b: v > b, "greater than"),
                              ("ge", lambda v, b: v >= b, "at least"),
                              ("lt", lambda v, b: v < b, "less than"),
                              ("le", lambda v, b: v <= b, "at most")):
        bound = meta.get(name)
        if bound is not None and not test(value, bound):
            raise DescriptionError(key, f"must be {words} {bound}, got {shown(value)}")


def key_text(name: Any) -> str:
    """A mapping key as it can stand in a dotted key: itself if short printable text, else its short repr."""
    if isinstance(name, str) and name.isprintable() and 0 < len(name) <= 60:
        return name
    return shown(name)


def _float(key: str, value: Any) -> float:
    if isinstance(value, str) and _looks_numeric(value):
        raise DescriptionError(key, f"must be a number, got the text {shown(value)} (YAML reads an exponent "
                                    "only with a point and a sign, e.g. 1.0e+3)")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DescriptionError(key, f"must be a number, got {shown(value)}")
    try:
        number = float(value)
    except OverflowError:  # an integer with hundreds of digits
        raise DescriptionError(key, f"must be finite, got {shown(value)} (beyond any float)") from None
    if not math.isfinite(number):
        raise DescriptionError(key, f"must be finite, got {shown(value)}")
    return number


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return text.strip().isascii()


def _convert(key: str, tp: Any, value: Any) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return build(tp, value, key)
    if tp is float:
        return _float(key, value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise DescriptionError(key, f"must be an integer, got {shown(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise DescriptionError(key, f"must be a string, got {shown(value)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise DescriptionError(key, f"must be true or false, got {shown(value)}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise DescriptionError(key, f"must be a list, got {shown(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(f"{key}[{i}]", args[0], v) for i, v in enumerate(value))
        if len(value) != len(args):
            raise DescriptionError(key, f"must have {len(args)} elements, got {len(value)}")
        return tuple(_convert(f"{key}[{i}]", a, v) for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if origin is dict:
        ktp, vtp = typing.get_args(tp)
        if not isinstance(value, dict):
            raise DescriptionError(key, f"must be a mapping, got {shown(value)}")
        return {_convert(key, ktp, k): _convert(f"{key}.{key_text(k)}", vtp, v) for k, v in value.items()}
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _convert(key, inner[0], value)
    raise TypeError(f"unsupported field type {tp!r} at {key}")  # a programming error, not input


def build(cls: type, data: Any, key: str = "") -> Any:
    """Build dataclass `cls` from plain data, naming the dotted key of anything wrong."""
    if not isinstance(data, dict):
        raise DescriptionError(key or "<top>", f"must be a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields), key=str)  # a YAML key may be any scalar, not only text
    if unknown:
        where = f"{key}.{key_text(unknown[0])}" if key else key_text(unknown[0])
        raise DescriptionError(where, f"unknown key (expected one of {sorted(fields)})")
    kwargs = {}
    for name, field in fields.items():
        sub = f"{key}.{name}" if key else name
        if name not in data:
            if field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
                raise DescriptionError(sub, "missing")
            continue
        value = _convert(sub, hints[name], data[name])
        if value is not None:
            _check_bounds(sub, value, field.metadata)
        kwargs[name] = value
    obj = cls(**kwargs)
    check = getattr(obj, "validate", None)
    if check is not None:
        check(key)
    return obj
