"""``swingboard param list|get|set|describe|dump``: ros2 param's behaviour over the same services.

Each function talks to ``/<node>/list_parameters``, ``get_parameters``, ``set_parameters`` and
``describe_parameters`` (rcl_interfaces), exactly what ``ros2 param`` calls, and returns text to
print. A refused change raises :class:`ParameterRefused` with the node's reason.
"""
from __future__ import annotations

import yaml
from rcl_interfaces.msg import Parameter, ParameterType
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.parameter import get_parameter_value, parameter_value_to_python

from .ros_client import RosClient, node_path

_TYPE_NAMES = {
    ParameterType.PARAMETER_NOT_SET: "not set",
    ParameterType.PARAMETER_BOOL: "bool",
    ParameterType.PARAMETER_INTEGER: "integer",
    ParameterType.PARAMETER_DOUBLE: "double",
    ParameterType.PARAMETER_STRING: "string",
    ParameterType.PARAMETER_BYTE_ARRAY: "byte array",
    ParameterType.PARAMETER_BOOL_ARRAY: "bool array",
    ParameterType.PARAMETER_INTEGER_ARRAY: "integer array",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "double array",
    ParameterType.PARAMETER_STRING_ARRAY: "string array",
}


class ParameterRefused(RuntimeError):
    """The node rejected a parameter change; the message is its reason."""


def list_names(client: RosClient, node: str) -> list[str]:
    """Sorted names of every parameter of ``node``."""
    response = client.call(ListParameters, node_path(node) + "/list_parameters",
                           ListParameters.Request(depth=0))
    return sorted(response.result.names)


def get_values(client: RosClient, node: str, names: list[str]) -> dict:
    """``{name: python value}``; a name the node does not have raises KeyError."""
    response = client.call(GetParameters, node_path(node) + "/get_parameters",
                           GetParameters.Request(names=names))
    values = {}
    for name, value in zip(names, response.values):
        if value.type == ParameterType.PARAMETER_NOT_SET:
            raise KeyError(f"{node_path(node)} has no parameter {name!r}")
        values[name] = parameter_value_to_python(value)
    return values


def set_value(client: RosClient, node: str, name: str, text: str) -> str:
    """Set ``name`` from its command-line text (YAML typed, like ``ros2 param set``)."""
    parameter = Parameter(name=name, value=get_parameter_value(text))
    response = client.call(SetParameters, node_path(node) + "/set_parameters",
                           SetParameters.Request(parameters=[parameter]))
    result = response.results[0]
    if not result.successful:
        raise ParameterRefused(result.reason or "refused without a reason")
    return f"Set parameter successful: {name} = {text}"


def describe(client: RosClient, node: str, names: list[str]) -> str:
    """Human-readable descriptors: type, meaning/units, range, read-only."""
    response = client.call(DescribeParameters, node_path(node) + "/describe_parameters",
                           DescribeParameters.Request(names=names))
    lines = []
    for descriptor in response.descriptors:
        lines.append(f"Parameter name: {descriptor.name}")
        lines.append(f"  Type: {_TYPE_NAMES.get(descriptor.type, descriptor.type)}")
        if descriptor.description:
            lines.append(f"  Description: {descriptor.description}")
        for value_range in list(descriptor.floating_point_range) + list(descriptor.integer_range):
            lines.append(f"  Range: [{value_range.from_value}, {value_range.to_value}]")
        if descriptor.additional_constraints:
            lines.append(f"  Constraints: {descriptor.additional_constraints}")
        if descriptor.read_only:
            lines.append("  Read only: true")
    return "\n".join(lines)


def dump(client: RosClient, node: str) -> str:
    """Every parameter as a params file (``--ros-args --params-file`` can load it back)."""
    names = list_names(client, node)
    values = get_values(client, node, names) if names else {}
    return yaml.safe_dump({node_path(node): {"ros__parameters": values}}, sort_keys=True)
