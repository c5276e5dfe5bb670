"""`ros2msg` schema text for a message type, built from the installed `.msg` files like rosbag2 does.

Decoders such as Foxglove and mcap-ros2-support read a recording with no ROS install, so the text
must carry every nested definition. builtin_interfaces Time and Duration are included as well:
without their text mcap-ros2-support assumes `uint32 sec` and cannot decode negative seconds.
"""

from __future__ import annotations

import os
import re
from functools import lru_cache
from pathlib import Path

DELIMITER = "=" * 80

PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
    "int64", "uint64", "string", "wstring",
})

_FULL_NAME = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)$")


class SchemaNotFound(LookupError):
    """The definition of a message type (or of one it contains) is not installed."""


def split_type_name(type_name: str) -> tuple[str, str]:
    """`pkg/msg/Type` or `pkg/Type` -> (pkg, Type); anything else is refused with the reason."""
    match = _FULL_NAME.match(type_name.strip())
    if not match:
        raise SchemaNotFound(f"{type_name!r} is not a message type name (expected pkg/msg/Type)")
    return match.group(1), match.group(2)


def ament_prefixes(environ: dict[str, str] | None = None) -> tuple[Path, ...]:
    """The install prefixes the ament index spans, in lookup order."""
    value = (os.environ if environ is None else environ).get("AMENT_PREFIX_PATH", "")
    return tuple(Path(p) for p in value.split(os.pathsep) if p)


def find_msg_file(type_name: str, prefixes: tuple[Path, ...]) -> Path:
    package, name = split_type_name(type_name)
    for prefix in prefixes:
        candidate = prefix / "share" / package / "msg" / f"{name}.msg"
        if candidate.is_file():
            return candidate
    where = ", ".join(str(p) for p in prefixes) or "(AMENT_PREFIX_PATH is empty)"
    raise SchemaNotFound(f"no share/{package}/msg/{name}.msg under {where}")


def nested_types(msg_text: str, package: str) -> list[str]:
    """Full names (`pkg/msg/Type`) of the non-primitive field types, in order of appearance.

    A field type without a package refers to the enclosing package, as in rosidl.
    """
    found: list[str] = []
    for raw_line in msg_text.splitlines():
        line = raw_line.split("#", 1)[0].strip()
        if not line or line == "---":
            continue
        field_type = line.split()[0]
        base = re.sub(r"\[.*\]$", "", field_type)  # arrays: T[], T[3], T[<=3]
        base = re.sub(r"<=\d+$", "", base)  # bounded strings: string<=10
        if base in PRIMITIVES:
            continue
        if "/" in base:
            pkg, name = split_type_name(base)
        else:
            pkg, name = package, base
        full = f"{pkg}/msg/{name}"
        if full not in found:
            found.append(full)
    return found


def ros2msg_text(type_name: str, prefixes: tuple[Path, ...] | None = None) -> str:
    """The concatenated definition: the type's text, then each dependency after a `MSG:` delimiter."""
    return _ros2msg_text(_canonical(type_name), ament_prefixes() if prefixes is None else tuple(prefixes))


def _canonical(type_name: str) -> str:
    package, name = split_type_name(type_name)
    return f"{package}/msg/{name}"


@lru_cache(maxsize=256)
def _ros2msg_text(type_name: str, prefixes: tuple[Path, ...]) -> str:
    top = _read(type_name, prefixes)
    parts = [top.rstrip("\n")]
    seen = {type_name}
    pending = nested_types(top, split_type_name(type_name)[0])
    while pending:
        dep = pending.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        try:
            text = _read(dep, prefixes)
        except SchemaNotFound as exc:
            raise SchemaNotFound(f"{type_name} needs {dep}: {exc}") from None
        parts.append(f"{DELIMITER}\nMSG: {dep}\n{text.rstrip()}")
        pending.extend(t for t in nested_types(text, split_type_name(dep)[0]) if t not in seen)
    return "\n".join(parts) + "\n"


def _read(type_name: str, prefixes: tuple[Path, ...]) -> str:
    return find_msg_file(type_name, prefixes).read_text(encoding="utf-8")
