"""Parameters declared from the contract, validated in the callback, applied once per tick.

The ros2_controllers discipline by hand: every parameter gets a descriptor (type, description with
its unit, range or choices, read-only), one validator per node gives a plain-language reason for a
rejection, and accepted changes wait in a queue that the node drains at the start of its next tick
(the callback never touches the control state, so a tick never sees half an update).
"""

from __future__ import annotations

import array
from typing import Callable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from kinova_safe_compliance.contract import ParameterSpec, load_contract

__all__ = ["ContractParameters"]

_TYPES = {"double": Parameter.Type.DOUBLE, "integer": Parameter.Type.INTEGER, "bool": Parameter.Type.BOOL,
          "string": Parameter.Type.STRING, "double_array": Parameter.Type.DOUBLE_ARRAY,
          "string_array": Parameter.Type.STRING_ARRAY}

#: A node's own rule over several values; returns a reason, or None when the values are fine.
Validator = Callable[[dict], "str | None"]


def _descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    unit = f" [{spec.unit}]" if spec.unit else ""
    descriptor = ParameterDescriptor(name=spec.name, type=_TYPES[spec.type].value,
                                     description=spec.description + unit, read_only=spec.read_only)
    if spec.range is not None and spec.type == "double":
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(spec.range[0]), to_value=float(spec.range[1]), step=0.0)]
    elif spec.range is not None and spec.type == "integer":
        descriptor.integer_range = [IntegerRange(
            from_value=int(spec.range[0]), to_value=int(spec.range[1]), step=1)]
    if spec.choices is not None:
        descriptor.additional_constraints = "one of: " + ", ".join(map(str, spec.choices))
    return descriptor


def _plain(value):
    """A parameter value as the contract checks it: rclpy gives a double array that arrives
    through the parameter services (``ros2 param set``) as ``array.array('d')``, not a list."""
    return list(value) if isinstance(value, array.array) else value


def _set_typed_empty(node: Node, name: str, kind: Parameter.Type) -> list:
    """Give a parameter declared by its type alone (no override) the value ``[]`` of that type.

    rclpy infers the type of ``[]`` as a byte array, so an empty double array can only be declared
    by type, which leaves it unset; and rclpy's get_parameters service then answers no value at all
    for a request that names it (``ros2 param dump`` prints ``{}``, ``ros2 param get`` "Parameter not
    set"). The node's parameter table is rclpy's ``_parameters``: set there, once, before any
    callback is registered, the value is what a declaration with a typed empty array would give,
    read-only parameters included (``set_parameters`` refuses those after their declaration).
    """
    node._parameters[name] = Parameter(name, kind, [])
    return []


class ContractParameters:
    """Declares a node's contract parameters and guards every later change.

    Args:
        node: the rclpy node.
        node_name: its name in the contract.
        validator: optional cross-field rule, called with the values as they would be after the
            change (all parameters of the node, by name).
    """

    def __init__(self, node: Node, node_name: str, validator: Validator | None = None):
        self._node = node
        self.specs = load_contract().parameters(node_name)
        self._validator = validator
        self._pending: dict = {}
        self.values: dict = {}
        for name, spec in self.specs.items():
            # An empty list has no element type: declare such a parameter by its type instead.
            default = _TYPES[spec.type] if spec.default == [] else spec.default
            value = _plain(node.declare_parameter(name, default, _descriptor(spec)).value)
            if value is None:
                value = _set_typed_empty(node, name, _TYPES[spec.type])
            reason = spec.check(value)
            if reason is not None:  # a bad value in the params file: refuse to start
                raise ValueError(f"{node_name}: {reason}")
            self.values[name] = value
        if validator is not None and (reason := validator(dict(self.values))) is not None:
            raise ValueError(f"{node_name}: {reason}")
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        proposed = dict(self.values)
        for param in params:
            spec = self.specs.get(param.name)
            if spec is None:
                continue  # not ours (use_sim_time and the like): rclpy handles it
            value = _plain(param.value)
            reason = spec.check(value)
            if reason is not None:
                return self._reject(reason)
            proposed[param.name] = value
        if self._validator is not None and (reason := self._validator(proposed)) is not None:
            return self._reject(reason)
        for param in params:
            if param.name in self.specs:
                self._pending[param.name] = proposed[param.name]
        self.values = proposed
        return SetParametersResult(successful=True)

    def _reject(self, reason: str) -> SetParametersResult:
        self._node.get_logger().warning(f"parameter change rejected: {reason}")
        return SetParametersResult(successful=False, reason=reason)

    def take_changes(self) -> dict:
        """Accepted changes since the last call (name → value); call once per tick."""
        changes, self._pending = self._pending, {}
        return changes
