"""The installed ``driver`` executable: starts with autostart on sim_can using the installed EDS,
publishes BoardState, and ends cleanly (exit 0) on SIGINT."""
import signal

import pytest
from swingboard_common import names, qos
from swingboard_msgs.msg import BoardState

pytestmark = pytest.mark.node


def test_driver_executable_runs_and_stops_cleanly(processes, ros_nodes, spin):
    proc = processes.start(["driver", "--ros-args", "-p", "autostart:=true", "-p", "realtime_priority:=20",
                            "-p", "rpdo_deadline:=0.5", "-p", "stale_fault_cycles:=500"], name="driver")
    node = ros_nodes.node("driver_process_probe")
    received = []
    node.create_subscription(BoardState, names.BOARD_STATE, received.append, qos.CONTROL)
    executor = ros_nodes.executor(node)
    assert spin(executor, lambda: len(received) > 20, 30.0), open(proc.log_path).read()
    assert received[-1].simulated
    assert received[-1].drive_state != BoardState.DRIVE_OPERATION_ENABLED   # no safety status: brake on
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=10) == 0, open(proc.log_path).read()
    log = open(proc.log_path).read()
    assert "Traceback" not in log and "error" not in log, log


def test_the_real_bed_refuses_to_configure_without_the_safety_key(processes):
    """An empty safety_key_file switches the heartbeat's authentication off: accepted on the
    simulated bed (nodes started by hand, tests), refused for the real bed (socketcan), where it
    would let any process on the domain release torque with a forged SafetyStatus OK."""
    import time

    proc = processes.start(["driver", "--ros-args", "-p", "autostart:=true", "-p", "backend:=socketcan",
                            "-p", "allow_sim_fallback:=false", "-p", "realtime_priority:=0"], name="driver-no-key")
    deadline = time.monotonic() + 30.0
    log = ""
    while time.monotonic() < deadline and "configure failed" not in log:
        time.sleep(0.2)
        log = open(proc.log_path).read()
    assert "configure failed" in log and "needs safety_key_file" in log, log
    assert "cannot open CAN interface" not in log       # refused before the bus is touched
