"""Declaring a node's parameters from a table of specs, with descriptors users can read.

Each :class:`ParameterSpec` becomes a ROS parameter whose descriptor carries its units and meaning
(``description``), its range (``FloatingPointRange``/``IntegerRange``, enforced by rclpy itself with
a reason naming the limit) and ``read_only``. Choices and cross-parameter rules are checked by
:func:`validate_choices` from the node's on-set-parameters callback.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult


@dataclass(frozen=True)
class ParameterSpec:
    """One node parameter.

    Parameters
    ----------
    name : str
        Parameter name (lowercase_with_underscores; ``_deg`` suffix for degrees).
    default : bool | int | float | str | list
        Default value; its type is the parameter's type.
    description : str
        Meaning and units, shown by ``ros2 param describe``.
    minimum, maximum : float, optional
        Inclusive range for int/float parameters.
    read_only : bool
        Settable only at start-up (params file or ``-p``).
    choices : tuple of str, optional
        Allowed values of a string parameter.
    """

    name: str
    default: Any
    description: str
    minimum: float | None = None
    maximum: float | None = None
    read_only: bool = False
    choices: tuple[str, ...] | None = None

    def descriptor(self) -> ParameterDescriptor:
        descriptor = ParameterDescriptor(name=self.name, description=self.description,
                                         read_only=self.read_only)
        if self.choices:
            descriptor.additional_constraints = "one of: " + ", ".join(self.choices)
        if self.minimum is not None or self.maximum is not None:
            low = self.minimum if self.minimum is not None else -1e300
            high = self.maximum if self.maximum is not None else 1e300
            if isinstance(self.default, bool):
                raise ValueError(f"{self.name}: a range on a bool parameter")
            if isinstance(self.default, int):
                descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
            else:
                descriptor.floating_point_range = [FloatingPointRange(from_value=float(low),
                                                                      to_value=float(high), step=0.0)]
            descriptor.additional_constraints = (descriptor.additional_constraints or
                                                 f"range [{low}, {high}]")
        return descriptor


def declare_parameters(node, specs: Iterable[ParameterSpec]) -> dict[str, Any]:
    """Declare every spec on ``node``; returns ``{name: value}`` after overrides (params file, -p)."""
    values = {}
    for spec in specs:
        parameter = node.declare_parameter(spec.name, spec.default, spec.descriptor())
        values[spec.name] = parameter.value
    return values


def validate_choices(specs: Mapping[str, ParameterSpec], parameters) -> SetParametersResult:
    """Reject a string parameter whose value is not among its spec's choices, naming them."""
    for parameter in parameters:
        spec = specs.get(parameter.name)
        if spec is not None and spec.choices and parameter.value not in spec.choices:
            return SetParametersResult(
                successful=False,
                reason=f"{parameter.name}={parameter.value!r} is not one of {', '.join(spec.choices)}")
    return SetParametersResult(successful=True)
