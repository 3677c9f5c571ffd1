"""The driver's path parameters are checked when they are set (and at start), not at configure;
``candump_log`` may only name a file inside the run directory.

Before: any string was taken for candump_log (the driver would write wherever it named) and a
missing EDS (now: drive_description) / linkage_config surfaced only when configure failed.
"""
import os

import pytest
from rclpy.parameter import Parameter

from swingboard_driver.driver_node import DriverNode

pytestmark = pytest.mark.node


def test_path_parameters_are_refused_at_set_time(ros_nodes, tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    driver = ros_nodes.node(DriverNode, parameter_overrides=[Parameter("run_directory", value=str(run_dir))])
    outside = tmp_path / "elsewhere.log"
    (run_dir / "link").symlink_to(tmp_path)
    os.mkfifo(run_dir / "fifo.log")
    refused = {
        "candump_log": [str(outside), "../elsewhere.log", "link/elsewhere.log", "/etc/passwd", "fifo.log",
                        "nodir/x.log"],
        "drive_description": [str(tmp_path / "missing.yaml"), str(tmp_path), "no_such_drive.yaml", ""],
        "linkage_config": [str(tmp_path / "missing.yaml")],
    }
    for name, values in refused.items():
        for value in values:
            result = driver.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful, f"{name}={value!r} accepted"
            assert name in result.reason, result.reason
            default = "swingboard_emulated.yaml" if name == "drive_description" else ""
            assert driver.get_parameter(name).value == default
    assert not outside.exists()
    for value in ("candump.log", str(run_dir / "bus.log")):
        result = driver.set_parameters([Parameter("candump_log", value=value)])[0]
        assert result.successful, result.reason


def test_a_bad_path_at_start_refuses_the_node(ros_nodes, tmp_path):
    with pytest.raises(ValueError, match="outside the run directory"):
        ros_nodes.node(DriverNode, parameter_overrides=[Parameter("run_directory", value=str(tmp_path)),
                                                        Parameter("candump_log", value="/tmp/../etc/x.log")])
