"""The installed ``trajectory_generator`` executable as a process: params file, setpoints and session
services across processes, clean exit on SIGINT, one clear error line on a bad linkage config."""
import os
import pathlib
import subprocess
import sys

import pytest

from swingboard_common import names, qos
from swingboard_msgs.msg import BoardState, SafetyStatus, SessionStatus, TherapySetpoint
from swingboard_msgs.srv import Command

pytestmark = pytest.mark.node

REPO = pathlib.Path(os.environ.get("SWINGBOARD_ROOT", pathlib.Path(__file__).resolve().parents[3]))
PARAMS = REPO / "config" / "trajectory_generator.yaml"
EXECUTABLE = pathlib.Path(sys.executable).with_name("trajectory_generator")


def _start(processes, *extra):
    assert EXECUTABLE.exists(), f"{EXECUTABLE} missing: run ./scripts/setup.sh"
    return processes.start([str(EXECUTABLE), "--ros-args", "--params-file", str(PARAMS), *extra],
                           name="trajectory_generator")


def test_generator_process_follows_the_board_and_runs_a_session(processes, ros_nodes, spin):
    generator = _start(processes, "-p", "board_speed_deg_s:=10.0")
    node = ros_nodes.node("trajectory_process_test")
    setpoints, statuses = [], []
    node.create_subscription(TherapySetpoint, names.SETPOINT, setpoints.append, qos.CONTROL)
    node.create_subscription(SessionStatus, names.SESSION_STATUS, statuses.append, qos.LATCHED)
    board = node.create_publisher(BoardState, names.BOARD_STATE, qos.CONTROL)
    safety = node.create_publisher(SafetyStatus, names.SAFETY_STATUS, qos.STATUS)
    sequence = [0]

    def heartbeat():
        sequence[0] += 1
        safety.publish(SafetyStatus(level=SafetyStatus.LEVEL_OK, sequence=sequence[0]))
        board.publish(BoardState(crank_angle=2.0))

    node.create_timer(0.05, heartbeat)
    executor = ros_nodes.executor(node)
    log = lambda: pathlib.Path(generator.log_path).read_text()[-2000:]  # noqa: E731
    assert spin(executor, lambda: len(setpoints) > 50, 60.0), (generator.poll(), log())
    assert setpoints[-1].crank_angle == 2.0 and statuses and statuses[-1].state_name == "IDLE"
    client = node.create_client(Command, names.SESSION_START)
    assert client.wait_for_service(timeout_sec=30.0)
    future = client.call_async(Command.Request(reason="process test"))
    assert spin(executor, future.done, 30.0) and future.result().success, future.result()
    assert spin(executor, lambda: statuses[-1].state_name == "WARMUP", 30.0)
    assert spin(executor, lambda: abs(setpoints[-1].crank_angle - 2.0) > 1e-3, 30.0)
    assert processes.stop(generator) == 0
    assert "Traceback" not in log()


def test_bad_linkage_config_exits_non_zero_with_one_clear_line(processes, tmp_path):
    bad = tmp_path / "linkage.yaml"
    bad.write_text("links: [not, a, mapping]\n")
    generator = _start(processes, "-p", f"linkage_config:={bad}")
    assert generator.wait(timeout=60) == 1
    output = pathlib.Path(generator.log_path).read_text()
    assert "error:" in output and "links must be a mapping" in output and "Traceback" not in output
