"""Node parameters as data: one table per node, read by the node that declares them and by the
launcher that checks `--set` overrides before anything starts.

Why a table (as ros2_controllers' generate_parameter_library): a parameter the node does not read,
or reads only at start-up, must say so, and a wrong type or an out-of-range value must be refused
with its name, whoever sets it (`archimede up --set`, a launch file, `ros2 param set`). No rclpy
here; `archimede_description.ros_parameters` declares a table on a node.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass


class ParameterError(ValueError):
    """A parameter value a node refuses; the message names the parameter."""


@dataclass(frozen=True)
class Param:
    name: str
    type: type  # bool, int, float or str
    default: object
    description: str
    read_only: bool = True  # read at start-up only: a change at run time is refused
    bounds: tuple[float, float] | None = None  # inclusive, for int and float
    choices: tuple | None = None  # the only values allowed

    def __post_init__(self) -> None:
        self.check(self.default)

    def check(self, value: object) -> object:
        """The value as the node will hold it (an int is accepted for a float), or ParameterError."""
        kind = self.type
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            if abs(value) > 1e300:
                raise ParameterError(f"{self.name}: {value} is far beyond any sensible value")
            value = float(value)
        if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
            raise ParameterError(f"{self.name} must be {_kind(kind)}, got {value!r}")
        if kind is float and not math.isfinite(value):
            raise ParameterError(f"{self.name} must be finite, got {value!r}")
        if self.bounds is not None and not self.bounds[0] <= value <= self.bounds[1]:
            low, high = self.bounds
            raise ParameterError(f"{self.name} must be in [{low:g}, {high:g}], got {value!r}")
        if self.choices is not None and value not in self.choices:
            raise ParameterError(f"{self.name} must be one of {list(self.choices)}, got {value!r}")
        return value


def _kind(kind: type) -> str:
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}[kind]


class ParameterTable:
    """A node's parameters by name."""

    def __init__(self, node: str, params: Iterable[Param]):
        self.node = node
        self.params = {p.name: p for p in params}

    def __iter__(self):
        return iter(self.params.values())

    def __contains__(self, name: str) -> bool:
        return name in self.params

    def defaults(self) -> dict[str, object]:
        return {p.name: p.default for p in self}

    def check(self, values: Mapping[str, object]) -> dict[str, object]:
        """Every value checked; an unknown name is an error listing the known ones."""
        out = {}
        for name, value in values.items():
            if name not in self.params:
                raise ParameterError(f"{self.node} has no parameter {name!r} (it has {sorted(self.params)})")
            out[name] = self.params[name].check(value)
        return out
