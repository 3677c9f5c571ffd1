"""One name for one quantity across the nodes: the patient load; its old names are refused."""
from __future__ import annotations

import pytest
from rclpy.parameter import Parameter

pytestmark = pytest.mark.node


def _node_classes():
    from swingboard_controller.controller_node import ControllerNode
    from swingboard_controller.safety_node import SafetyMonitorNode
    from swingboard_driver.driver_node import DriverNode

    return {"controller": ControllerNode, "safety_monitor": SafetyMonitorNode, "driver": DriverNode}


def test_every_node_modelling_the_patient_load_calls_it_patient_load_mass_and_distance(ros_nodes):
    for name, node_class in _node_classes().items():
        node = ros_nodes.node(node_class)
        assert node.has_parameter("patient_load_mass") and node.has_parameter("patient_load_distance"), name
        described = node.describe_parameter("patient_load_mass").description
        assert described.startswith("kg"), (name, described)


@pytest.mark.parametrize("node_name, old, new", [
    ("controller", "head_load_mass", "patient_load_mass"),
    ("controller", "arm_load_distance", "patient_load_distance"),
    ("safety_monitor", "patient_mass", "patient_load_mass"),
    ("safety_monitor", "patient_com_distance", "patient_load_distance"),
    ("driver", "head_load_mass", "patient_load_mass"),
    ("driver", "encoder_increments_per_rev", "drive_description"),   # the drive's units: its description
    ("driver", "gear_ratio", "drive_description"),
])
def test_an_old_name_is_refused_with_the_new_one(ros_nodes, node_name, old, new):
    with pytest.raises(ValueError, match=f"parameter {old} is now {new}"):
        ros_nodes.node(_node_classes()[node_name], parameter_overrides=[Parameter(old, value=5.0)])


def test_a_preset_with_one_bad_value_changes_nothing_and_says_why(ros_nodes, spin):
    """What ``ros2 param load /trajectory_generator preset.yaml`` sends: one SetParameters request."""
    import pathlib

    import yaml
    from rcl_interfaces.srv import SetParameters
    from swingboard_controller.trajectory_node import TrajectoryGeneratorNode

    config = pathlib.Path(__file__).resolve().parents[1] / "config"
    preset = yaml.safe_load((config / "presets" / "head_gentle.yaml").read_text())["trajectory_generator"][
        "ros__parameters"]
    generator = ros_nodes.node(TrajectoryGeneratorNode, cli_args=[
        "--ros-args", "--params-file", str(config / "trajectory_generator.yaml")])
    client_node = ros_nodes.node("preset_loader")
    executor = ros_nodes.executor(generator, client_node)
    client = client_node.create_client(SetParameters, "/trajectory_generator/set_parameters")
    assert client.wait_for_service(timeout_sec=10.0)
    before = {name: generator.get_parameter(name).value for name in preset}

    def load(values):
        request = SetParameters.Request(parameters=[Parameter(n, value=v).to_parameter_msg()
                                                    for n, v in values.items()])
        future = client.call_async(request)
        assert spin(executor, future.done, 10.0)
        return future.result().results

    bad = dict(preset, hold_extension=-1.0)   # one value below its minimum
    results = load(bad)
    assert len(results) == len(bad) and not any(r.successful for r in results)
    assert all("all or nothing" in r.reason and "hold_extension" in r.reason for r in results), results[0].reason
    assert {name: generator.get_parameter(name).value for name in preset} == before
    results = load(preset)
    assert all(r.successful for r in results), [r.reason for r in results]
    assert {name: generator.get_parameter(name).value for name in preset} == preset
