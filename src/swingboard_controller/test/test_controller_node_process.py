"""The installed ``controller`` executable as a process: params file, watchdog output, bad input."""
import os
import pathlib
import shutil

import pytest
from rcl_interfaces.srv import GetParameters
from swingboard_common import names, qos
from swingboard_msgs.msg import ControllerState, TorqueCommand

pytestmark = pytest.mark.node

ROOT = pathlib.Path(os.environ["SWINGBOARD_ROOT"])
PARAMS = ROOT / "config" / "controller.yaml"


def controller_executable():
    path = shutil.which("controller")
    if path is None:
        pytest.fail("the controller console script is not installed: run ./scripts/setup.sh")
    return path


def test_process_with_the_params_file_gives_zero_torque_until_board_state_arrives(processes, ros_nodes, spin):
    proc = processes.start([controller_executable(), "--ros-args", "--params-file", str(PARAMS)])
    node = ros_nodes.node("probe")
    commands, states = [], []
    node.create_subscription(TorqueCommand, names.TORQUE_COMMAND, commands.append, qos.CONTROL)
    node.create_subscription(ControllerState, names.CONTROLLER_STATE, states.append, qos.CONTROL)
    executor = ros_nodes.executor(node)
    assert spin(executor, lambda: len(commands) >= 5 and states, 30.0), open(proc.log_path).read()
    assert all(msg.torque == 0.0 and msg.source == "controller/zero_torque" for msg in commands)
    assert states[-1].zero_torque_reason == "no board state received"

    client = node.create_client(GetParameters, f"/{names.CONTROLLER}/get_parameters")
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(GetParameters.Request(names=["torque_limit", "mode", "patient_load_mass"]))
    assert spin(executor, future.done, 10.0)
    torque_limit, mode, load_mass = future.result().values
    assert (torque_limit.double_value, mode.string_value, load_mass.double_value) == (34.0, "ff_pid", -1.0)
    assert proc.poll() is None


@pytest.mark.parametrize("argument, message", [
    ("torque_limit:=100.0", "exceeds the motor's peak torque"),
    ("linkage_config:=/nonexistent/linkage.yaml", "linkage_config"),
    ("head_load_mass:=5.0", "parameter head_load_mass is now patient_load_mass"),   # renamed: refused
])
def test_bad_start_up_parameters_exit_non_zero_with_one_clear_line(processes, argument, message):
    proc = processes.start([controller_executable(), "--ros-args", "-p", argument])
    assert proc.wait(timeout=30.0) != 0
    log = open(proc.log_path).read()
    assert message in log
    assert "Traceback" not in log
