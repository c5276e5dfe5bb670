"""The Python class of a message type named `pkg/msg/Type`, found through the generated modules.

rosidl_runtime_py (which ros2cli uses for this) has no wheel, but the generated `pkg.msg` modules
are importable, which is all rclpy needs to create a raw publisher or subscription.
"""

from __future__ import annotations

import importlib

from archimede_description.bag.schema import SchemaNotFound, split_type_name


class TypeNotFound(LookupError):
    """No importable Python class for the type in this environment."""


def import_message_type(type_name: str) -> type:
    try:
        package, name = split_type_name(type_name)
    except SchemaNotFound as exc:
        raise TypeNotFound(str(exc)) from None
    try:
        module = importlib.import_module(f"{package}.msg")
    except ImportError as exc:
        raise TypeNotFound(f"package {package} is not installed ({exc})") from None
    cls = getattr(module, name, None)
    if not isinstance(cls, type):
        raise TypeNotFound(f"{package}.msg has no message {name}")
    return cls
