"""The installed ``safety_monitor`` executable as a process: params file, heartbeat across processes,
a violating board state from another process ends in a Category 1 STOP, bad config exits cleanly."""
import os
import pathlib
import subprocess
import sys

import pytest
from std_msgs.msg import String

from swingboard_common import names, qos
from swingboard_msgs.msg import BoardState, SafetyStatus, TherapySetpoint, TorqueCommand

pytestmark = pytest.mark.node

REPO = pathlib.Path(os.environ.get("SWINGBOARD_ROOT", pathlib.Path(__file__).resolve().parents[3]))
PARAMS = REPO / "config" / "safety_monitor.yaml"
EXECUTABLE = pathlib.Path(sys.executable).with_name("safety_monitor")


def _start_monitor(processes, *extra):
    assert EXECUTABLE.exists(), f"{EXECUTABLE} missing: run ./scripts/setup.sh"
    return processes.start([str(EXECUTABLE), "--ros-args", "--params-file", str(PARAMS),
                            "-p", "board_state_timeout:=0.2", "-p", "torque_command_timeout:=0.2",
                            "-p", "setpoint_timeout:=0.5", *extra], name="safety_monitor")


def test_monitor_process_reacts_to_a_violating_board_state_from_another_process(processes, ros_nodes, spin):
    from swingboard_dynamics import Linkage, default_config

    linkage = Linkage(default_config())
    rest = float(linkage.crank_angle_for_board_angle(0.0, "forward"))
    monitor = _start_monitor(processes)
    node = ros_nodes.node("safety_process_test")
    status, events = [], []
    node.create_subscription(SafetyStatus, names.SAFETY_STATUS, status.append, qos.STATUS)
    node.create_subscription(String, names.EVENTS, lambda m: events.append(m.data), qos.STATUS)
    publishers = (node.create_publisher(BoardState, names.BOARD_STATE, qos.CONTROL),
                  node.create_publisher(TherapySetpoint, names.SETPOINT, qos.CONTROL),
                  node.create_publisher(TorqueCommand, names.TORQUE_COMMAND, qos.CONTROL))
    state = {"crank_velocity": 0.0}

    def publish():
        stamp = node.get_clock().now().to_msg()
        messages = (BoardState(crank_angle=rest, crank_velocity=state["crank_velocity"]),
                    TherapySetpoint(crank_angle=rest), TorqueCommand())
        for publisher, message in zip(publishers, messages):
            message.header.stamp = stamp
            publisher.publish(message)

    node.create_timer(0.005, publish)
    executor = ros_nodes.executor(node)
    assert spin(executor, lambda: bool(status) and status[-1].level == SafetyStatus.LEVEL_OK, 30.0), \
        (monitor.poll(), pathlib.Path(monitor.log_path).read_text()[-2000:])
    # E speed above 1 m/s (computed by the monitor from the crank state through the linkage).
    _, velocity, _ = linkage.board_point_motion(rest, 1.0, 0.0)
    state["crank_velocity"] = 1.5 / float((velocity[0] ** 2 + velocity[1] ** 2) ** 0.5)
    assert spin(executor, lambda: status[-1].level == SafetyStatus.LEVEL_STOP, 10.0)
    stop = status[-1]
    assert stop.stop_category == SafetyStatus.STOP_CATEGORY_1 and stop.latched
    assert 101 in {fault.code for fault in stop.active_faults}
    assert spin(executor, lambda: any("101 board_speed" in e for e in events), 5.0)
    # Killing the process ends the heartbeat: no further SafetyStatus arrives.
    processes.stop(monitor)
    spin(executor, lambda: False, 0.5)  # deliver what was already in flight
    count = len(status)
    spin(executor, lambda: False, 0.5)
    assert len(status) == count


def test_bad_linkage_config_exits_non_zero_with_one_clear_line(processes, tmp_path):
    bad = tmp_path / "linkage.yaml"
    bad.write_text("links: [not, a, mapping]\n")
    monitor = _start_monitor(processes, "-p", f"linkage_config:={bad}")
    assert monitor.wait(timeout=60) == 1
    output = pathlib.Path(monitor.log_path).read_text()
    assert "error:" in output and "Traceback" not in output


def test_hard_ceiling_above_the_shipped_one_is_refused_at_start(processes):
    monitor = _start_monitor(processes, "-p", "hard_max_board_speed:=2.0")
    assert monitor.wait(timeout=60) != 0
    output = pathlib.Path(monitor.log_path).read_text()
    assert "hard_max_board_speed" in output and "Traceback" not in output
