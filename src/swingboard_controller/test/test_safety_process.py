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
                            "-p", "setpoint_timeout:=0.5", "-p", "max_monitor_gap:=0.2", *extra],
                           name="safety_monitor")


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


def _thread_policies(pid: int) -> list[tuple[int, int, int]]:
    """``(policy, real-time priority, nice)`` of every thread of process ``pid``, from the kernel."""
    result = []
    for tid in sorted(int(t) for t in os.listdir(f"/proc/{pid}/task")):
        try:
            result.append((os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority,
                           os.getpriority(os.PRIO_PROCESS, tid)))
        except ProcessLookupError:
            pass
    return result


def test_monitor_runs_above_the_control_nodes_and_counts_its_own_stall_as_a_fault(processes, ros_nodes, spin):
    """The monitor process asks for SCHED_FIFO (else a negative nice) and says what it got; a
    stall of its process longer than its bound (SIGSTOP 0.6 s, bound 0.2 s) is the latched
    Category 0 fault 901 once it runs again."""
    import signal
    import time

    from swingboard_dynamics import Linkage, default_config

    rest = float(Linkage(default_config()).crank_angle_for_board_angle(0.0, "forward"))
    monitor = _start_monitor(processes)
    node = ros_nodes.node("safety_stall_test")
    status = []
    node.create_subscription(SafetyStatus, names.SAFETY_STATUS, status.append, qos.STATUS)
    publishers = (node.create_publisher(BoardState, names.BOARD_STATE, qos.CONTROL),
                  node.create_publisher(TherapySetpoint, names.SETPOINT, qos.CONTROL),
                  node.create_publisher(TorqueCommand, names.TORQUE_COMMAND, qos.CONTROL))

    def publish():
        stamp = node.get_clock().now().to_msg()
        for publisher, message in zip(publishers, (BoardState(crank_angle=rest), TherapySetpoint(crank_angle=rest),
                                                   TorqueCommand())):
            message.header.stamp = stamp
            publisher.publish(message)

    node.create_timer(0.005, publish)
    executor = ros_nodes.executor(node)
    assert spin(executor, lambda: bool(status) and status[-1].level == SafetyStatus.LEVEL_OK, 30.0), \
        pathlib.Path(monitor.log_path).read_text()[-2000:]

    granted, deadline = [], time.monotonic() + 10.0
    while not granted and time.monotonic() < deadline:     # the log file is written by the process
        log = pathlib.Path(monitor.log_path).read_text()
        granted = [line for line in log.splitlines() if "priority:" in line]
        time.sleep(0.05)
    assert granted, log[-2000:]
    policies = _thread_policies(monitor.pid)
    assert len(policies) > 1                              # the intake thread and DDS threads too
    mine = os.sched_getscheduler(0), os.getpriority(os.PRIO_PROCESS, 0)   # like a control node
    assert mine[0] == os.SCHED_OTHER
    if "SCHED_FIFO 45 granted" in granted[0]:
        assert all(policy == os.SCHED_FIFO and priority == 45 for policy, priority, _ in policies), policies
    elif "nice -10 granted" in granted[0]:
        assert all(policy == os.SCHED_OTHER and nice == -10 for policy, _, nice in policies), policies
    else:   # neither permitted here: the log says so, and the process kept the normal policy
        assert "refused" in granted[0] and all(policy == os.SCHED_OTHER for policy, _, _ in policies)

    count = len(status)
    os.kill(monitor.pid, signal.SIGSTOP)
    try:
        time.sleep(0.6)
    finally:
        os.kill(monitor.pid, signal.SIGCONT)

    def stall_fault():
        return any(901 in {f.code for f in s.active_faults} for s in status[count:])

    assert spin(executor, stall_fault, 10.0), [f.name for s in status[count:] for f in s.active_faults]
    first = next(s for s in status[count:] if 901 in {f.code for f in s.active_faults})
    assert first.level == SafetyStatus.LEVEL_STOP and first.stop_category == SafetyStatus.STOP_CATEGORY_0
    assert first.latched
    text = next(f.text for f in first.active_faults if f.code == 901)
    assert "did not run for" in text and "bound 0.2 s" in text
