"""Declaring a node's parameters from a table of specs, with descriptors users can read.

Each :class:`ParameterSpec` becomes a ROS parameter whose descriptor carries its units and meaning
(``description``), its range (``FloatingPointRange``/``IntegerRange``, enforced by rclpy itself with
a reason naming the limit) and ``read_only``. Every node's on-set-parameters callback calls
:func:`validate_parameters` first: it refuses what rclpy lets through (a parameter named ``''``,
which rclpy creates although undeclared parameters are off; a value up to a relative 1e-6
beyond a range's end, which rclpy's ``math.isclose`` edge test accepts; NaN/inf) and a string
outside its spec's choices. Cross-parameter rules stay with the node.
"""
from __future__ import annotations

import math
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


# Parameters that were renamed: a params file or ``-p`` still using the old name is refused with
# the new one (else ROS would silently ignore it and the node would run on its default).
RENAMED_PARAMETERS = {
    "head_load_mass": "patient_load_mass", "arm_load_mass": "patient_load_mass",
    "head_load_distance": "patient_load_distance", "arm_load_distance": "patient_load_distance",
    "patient_mass": "patient_load_mass", "patient_com_distance": "patient_load_distance",
    # driver: the drive's EDS, node id and units are in its drive description file (issue 14)
    "eds_file": "drive_description", "drive_node_id": "drive_description",
    "encoder_increments_per_rev": "drive_description", "gear_ratio": "drive_description",
    "rated_torque": "drive_description",
}


def refuse_renamed(node) -> None:
    """Raise ValueError naming the new name of every renamed parameter given to ``node``."""
    given = getattr(node, "_parameter_overrides", None) or {}
    old = sorted(set(given) & set(RENAMED_PARAMETERS))
    if old:
        raise ValueError("; ".join(f"parameter {name} is now {RENAMED_PARAMETERS[name]} (one name for the "
                                   "patient load in every node, docs/architecture.md)" for name in old))


def all_or_nothing(node) -> None:
    """Make the node's standard ``set_parameters`` service apply a request's parameters all or none.

    rclpy's own handler applies them one by one, so a preset loaded with ``ros2 param load`` (one
    SetParameters request) with one bad value would change everything else. Here the whole request
    goes through ``set_parameters_atomically`` (ranges, read-only flags and the node's
    on-set-parameters checks see all values together): either every parameter is set, or none is
    and every result carries the reason. Idempotent.
    """
    if getattr(node, "_swingboard_all_or_nothing", False):
        return
    from rclpy.exceptions import ParameterNotDeclaredException
    from rclpy.parameter import Parameter

    def set_all_or_nothing(request, response):
        parameters = [Parameter.from_parameter_msg(p) for p in request.parameters]
        try:
            result = node.set_parameters_atomically(parameters)
        except ParameterNotDeclaredException as error:
            result = SetParametersResult(successful=False, reason=str(error))
        if not result.successful and len(parameters) > 1:
            result = SetParametersResult(successful=False,
                                         reason=f"none of the {len(parameters)} parameters applied (all or "
                                                f"nothing): {result.reason}")
        response.results = [SetParametersResult(successful=result.successful, reason=result.reason)
                            for _ in parameters]
        return response

    name = node.get_fully_qualified_name().rstrip("/") + "/set_parameters"
    for service in node.services:
        if service.service_name == name:
            service.callback = set_all_or_nothing
            node._swingboard_all_or_nothing = True


def declare_parameters(node, specs: Iterable[ParameterSpec]) -> dict[str, Any]:
    """Declare every spec on ``node``; returns ``{name: value}`` after overrides (params file, -p).

    Raises ValueError when an override uses a renamed parameter (:data:`RENAMED_PARAMETERS`).
    """
    refuse_renamed(node)
    all_or_nothing(node)
    values = {}
    for spec in specs:
        parameter = node.declare_parameter(spec.name, spec.default, spec.descriptor())
        values[spec.name] = parameter.value
    return values


def validate_parameters(specs: Mapping[str, ParameterSpec], parameters) -> SetParametersResult:
    """Refuse a change rclpy would let through; one reason naming the parameter.

    Parameters
    ----------
    specs : mapping of str to ParameterSpec
        The node's specs by name (parameters without a spec are only checked for their name).
    parameters : list of rclpy.parameter.Parameter
        The change asked for (what an on-set-parameters callback receives).

    Returns
    -------
    SetParametersResult
        ``successful=False`` with the reason for the first refused parameter.
    """
    for parameter in parameters:
        name = parameter.name
        if not isinstance(name, str) or not name.strip() or name != name.strip():
            return SetParametersResult(successful=False,
                                       reason=f"parameter name {name!r} is not valid (empty or padded)")
        spec = specs.get(name)
        if spec is None:
            continue
        value = parameter.value
        if spec.choices and value not in spec.choices:
            return SetParametersResult(
                successful=False, reason=f"{name}={value!r} is not one of {', '.join(spec.choices)}")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        if isinstance(value, float) and not math.isfinite(value):
            return SetParametersResult(successful=False, reason=f"{name}={value!r} is not a finite number")
        if spec.minimum is not None and value < spec.minimum:
            return SetParametersResult(successful=False,
                                       reason=f"{name}={value!r} is below its minimum {spec.minimum!r}")
        if spec.maximum is not None and value > spec.maximum:
            return SetParametersResult(successful=False,
                                       reason=f"{name}={value!r} is above its maximum {spec.maximum!r}")
    return SetParametersResult(successful=True)


def validate_choices(specs: Mapping[str, ParameterSpec], parameters) -> SetParametersResult:
    """Former name of :func:`validate_parameters` (it checks names, ranges and choices)."""
    return validate_parameters(specs, parameters)
