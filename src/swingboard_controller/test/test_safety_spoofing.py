"""A spoofed SafetyStatus OK never gets torque applied during a latched STOP.

The real safety monitor and the driver run as processes with the bed's key; the monitor's STOP
is latched by its e-stop service. A second publisher (no key) sends OK with an advancing sequence
at 100 Hz while a TorqueCommand of 3 N*m stays fresh. Before: the driver took the newest status
from anyone and ran cycles with torque applied (the fuzz found up to 3.15 N*m in 180 cycles).
Control at the end: the same OK *signed with the key* is taken, which shows the test would see
torque if the gate let a status through.
"""
import time

import pytest
from swingboard_common import names, qos, safety_auth
from swingboard_msgs.msg import BoardState, SafetyStatus, TorqueCommand
from swingboard_msgs.srv import Command

pytestmark = pytest.mark.node

SPOOF_SECONDS = 4.0


def test_a_spoofed_ok_during_a_latched_stop_never_gets_torque(processes, ros_nodes, spin, tmp_path):
    key_path = safety_auth.create_key_file(tmp_path)
    key = safety_auth.load_key(key_path)
    monitor = processes.start(["safety_monitor", "--ros-args", "-p", f"safety_key_file:={key_path}"],
                              name="safety_monitor")
    driver = processes.start(["driver", "--ros-args", "-p", "autostart:=true", "-p", "backend:=plant",
                              "-p", "realtime_priority:=0", "-p", "command_timeout:=0.5",
                              "-p", "safety_timeout:=0.5", "-p", f"safety_key_file:={key_path}"], name="driver")
    node = ros_nodes.node("spoofer")
    boards, statuses = [], []
    node.create_subscription(BoardState, names.BOARD_STATE, boards.append, qos.CONTROL)
    node.create_subscription(SafetyStatus, names.SAFETY_STATUS,
                             lambda m: statuses.append(m) if m.auth else None, qos.STATUS)
    torque_pub = node.create_publisher(TorqueCommand, names.TORQUE_COMMAND, qos.CONTROL)
    status_pub = node.create_publisher(SafetyStatus, names.SAFETY_STATUS, qos.STATUS)
    estop = node.create_client(Command, names.EMERGENCY_STOP)
    executor = ros_nodes.executor(node)
    logs = lambda: open(monitor.log_path).read()[-3000:] + "\n---\n" + open(driver.log_path).read()[-3000:]

    def send_torque():
        message = TorqueCommand(torque=3.0)
        message.header.stamp = node.get_clock().now().to_msg()
        torque_pub.publish(message)

    sequence = [10**9]

    def send_ok(signed=False):
        sequence[0] += 1
        message = SafetyStatus(level=SafetyStatus.LEVEL_OK, stop_category=SafetyStatus.STOP_CATEGORY_NONE,
                               latched=False, sequence=sequence[0])
        message.header.stamp = node.get_clock().now().to_msg()
        message.header.frame_id = names.SAFETY_MONITOR
        if signed:
            safety_auth.sign_safety(key, message)
        status_pub.publish(message)

    node.create_timer(0.005, send_torque)
    assert spin(executor, lambda: len(boards) > 20 and statuses, 60.0), logs()
    assert estop.wait_for_service(timeout_sec=30.0)
    future = estop.call_async(Command.Request(reason="test: latched STOP"))
    assert spin(executor, future.done, 30.0) and future.result().success
    assert spin(executor, lambda: statuses[-1].latched and statuses[-1].level == SafetyStatus.LEVEL_STOP, 30.0)

    spoof = node.create_timer(0.01, send_ok)
    start = len(boards)
    deadline = time.monotonic() + SPOOF_SECONDS
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.005)
    window = boards[start:]
    assert len(window) > 100, f"only {len(window)} board states in {SPOOF_SECONDS} s\n{logs()}"
    torqued = [b for b in window if b.commanded_torque != 0.0 or b.drive_state == BoardState.DRIVE_OPERATION_ENABLED]
    assert not torqued, (f"{len(torqued)} of {len(window)} cycles with the drive enabled or torque applied "
                         f"(max {max(abs(b.commanded_torque) for b in torqued):.2f} N*m) under a spoofed OK")
    assert "not authentic was ignored" in open(driver.log_path).read()

    # control: with the monitor gone, an OK signed with the bed's key is authentic and the drive
    # then gives torque (so the check above could see torque)
    node.destroy_timer(spoof)
    processes.stop(monitor)
    node.create_timer(0.005, lambda: send_ok(signed=True))
    mark = len(boards)
    assert spin(executor, lambda: any(b.commanded_torque != 0.0 for b in boards[mark:]), 30.0), logs()
