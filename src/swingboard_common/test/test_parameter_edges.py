"""What rclpy lets through, each node's own callback refuses (swingboard_common.parameters).

rclpy creates a parameter named ``''`` although undeclared parameters are off (its check is
``any(names)``, and ``''`` is falsy), and accepts a value up to a relative 1e-6 beyond a range's
end (its ``math.isclose`` edge test). Before: the controller took 22 such values, the driver 19.
"""
import pytest
from rclpy.parameter import Parameter

pytestmark = pytest.mark.node


def _node_classes():
    from swingboard_controller.controller_node import ControllerNode
    from swingboard_controller.safety_node import SafetyMonitorNode
    from swingboard_controller.trajectory_node import TrajectoryGeneratorNode
    from swingboard_driver.driver_node import DriverNode
    from swingboard_view.foxglove_node import FoxgloveBridge
    from swingboard_view.linkage_state_node import LinkageStatePublisher
    return {"driver": DriverNode, "controller": ControllerNode, "safety_monitor": SafetyMonitorNode,
            "trajectory_generator": TrajectoryGeneratorNode, "linkage_state_publisher": LinkageStatePublisher,
            "foxglove_bridge": FoxgloveBridge}


@pytest.mark.parametrize("which", ["driver", "controller", "safety_monitor", "trajectory_generator",
                                   "linkage_state_publisher", "foxglove_bridge"])
def test_empty_name_and_epsilon_beyond_a_range_are_refused(ros_nodes, which):
    from rclpy.parameter import Parameter as P

    overrides = [P("port", value=0)] if which == "foxglove_bridge" else []   # any free port
    node = ros_nodes.node(_node_classes()[which], parameter_overrides=overrides)
    result = node.set_parameters([Parameter("", value=1.0)])[0]
    assert not result.successful and "not valid" in result.reason, result
    assert not node.has_parameter("")
    accepted, tried = [], 0
    for name in sorted(node._parameters):
        descriptor = node.describe_parameter(name)
        if descriptor.read_only or not descriptor.floating_point_range:
            continue
        high = descriptor.floating_point_range[0].to_value
        low = descriptor.floating_point_range[0].from_value
        before = node.get_parameter(name).value
        for value in (high + abs(high) * 5e-7 if high else 5e-7, low - abs(low) * 5e-7 if low else -5e-7):
            if abs(value) > 1e299:
                continue
            tried += 1
            result = node.set_parameters([Parameter(name, value=value)])[0]
            if result.successful:
                accepted.append(f"{name}={value!r}")
        assert node.get_parameter(name).value == before or f"{name}=" in " ".join(accepted)
    assert tried > 0
    assert not accepted, f"{which} accepted values beyond their range: {accepted}"
