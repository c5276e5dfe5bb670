"""Declare a `ParameterTable` on an rclpy node: the thin shell's half of `parameters`.

Imported by the nodes only (it needs rclpy); every other part of the stack reads the tables alone.
"""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException

from archimede_description.parameters import ParameterError, ParameterTable


def declare(node, table: ParameterTable, on_change=None) -> dict[str, object]:
    """Declare every parameter of `table` on `node` and return their values, checked (ParameterError
    names a bad one). At run time a read-only parameter is refused, the others are checked and handed
    to `on_change(name, value)`, which may raise ValueError to refuse. use_sim_time is rclpy's own."""
    values = {}
    for p in table:
        descriptor = ParameterDescriptor(description=p.description, read_only=p.read_only,
                                         dynamic_typing=p.type is float)
        if p.bounds is not None and p.type is int:
            descriptor.integer_range = [IntegerRange(from_value=int(p.bounds[0]), to_value=int(p.bounds[1]))]
        elif p.bounds is not None and p.type is float:
            descriptor.floating_point_range = [FloatingPointRange(from_value=float(p.bounds[0]),
                                                                  to_value=float(p.bounds[1]))]
        try:
            value = node.declare_parameter(p.name, p.default, descriptor).value
        except ParameterException as exc:  # rclpy's own refusal (a range or type in the descriptor)
            raise ParameterError(f"{p.name}: {exc}") from None
        values[p.name] = p.check(value)

    def changed(params) -> SetParametersResult:
        for param in params:
            if param.name not in table:
                continue  # use_sim_time and the like: rclpy's
            p = table.params[param.name]
            if p.read_only:
                return SetParametersResult(successful=False, reason=f"{p.name} is read at start-up only")
            try:
                value = p.check(param.value)
                if on_change is not None:
                    on_change(p.name, value)
            except ValueError as err:  # ParameterError, or the node's own refusal
                return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(changed)
    return values
