"""No unsupervised bed: every node ends when its supervisor dies, SIGHUP is a clean shutdown.

A stand-in supervisor starts the five nodes the way ``swingboard-session`` does (ProcessSet,
config/<node>.yaml, driver autostart on the plant backend), then is SIGKILLed: it can run no
shutdown of its own. Before: every node kept running (they live in their own sessions and handled
only SIGINT/SIGTERM). Now each gets SIGTERM from the kernel (PR_SET_PDEATHSIG) and takes its
normal shutdown path; the driver disables the drive (its log says "torque off").
"""
import contextlib
import json
import os
import pathlib
import signal
import sys
import time

import pytest
from swingboard_common import names, qos
from swingboard_msgs.msg import BoardState, SafetyStatus

pytestmark = pytest.mark.node

REPO = pathlib.Path(__file__).resolve().parents[3]

_SUPERVISOR = """
import json, pathlib, sys, time
from swingboard_bringup import bringup
from swingboard_bringup.processes import ProcessSet
import os
config, out = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
extra = {"recorder": [f"output_directory:={out}", "session_id:=killed"],
         "driver": ["autostart:=true", "backend:=plant", "realtime_priority:=0"]}
processes = ProcessSet(dict(os.environ), out / "logs")
for name in bringup.START_ORDER:
    processes.start(name, bringup.node_argv(name, config, [], extra.get(name, [])))
print(json.dumps({node.name: node.pid for node in processes.nodes}), flush=True)
while True:
    time.sleep(1)
"""


def _alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie waiting for its new parent's wait() counts as ended)."""
    try:
        state = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def test_every_node_exits_when_the_supervisor_is_killed(processes, ros_nodes, spin, tmp_path):
    supervisor = processes.python([ "-c", _SUPERVISOR, str(REPO / "config"), str(tmp_path)], name="supervisor")
    pids = {}
    try:
        deadline = time.monotonic() + 60
        while not pids and time.monotonic() < deadline:
            lines = [line for line in open(supervisor.log_path).read().splitlines() if line.startswith("{")]
            if lines:
                pids = json.loads(lines[0])
            time.sleep(0.1)
        assert set(pids) == set(names_of_nodes()), open(supervisor.log_path).read()
        node = ros_nodes.node("supervision_probe")
        seen = {}
        node.create_subscription(BoardState, names.BOARD_STATE, lambda m: seen.__setitem__("board", m), qos.CONTROL)
        node.create_subscription(SafetyStatus, names.SAFETY_STATUS, lambda m: seen.__setitem__("safety", m),
                                 qos.STATUS)
        executor = ros_nodes.executor(node)
        assert spin(executor, lambda: {"board", "safety"} <= set(seen), 60.0), _logs(tmp_path)
        assert all(_alive(pid) for pid in pids.values()), _logs(tmp_path)

        os.kill(supervisor.pid, signal.SIGKILL)
        supervisor.wait(timeout=10)
        deadline = time.monotonic() + 30
        while any(_alive(pid) for pid in pids.values()) and time.monotonic() < deadline:
            time.sleep(0.1)
        running = [name for name, pid in pids.items() if _alive(pid)]
        assert not running, f"still running after the supervisor died: {running}\n{_logs(tmp_path)}"
        driver_log = (tmp_path / "logs" / "driver.log").read_text()
        assert "torque off" in driver_log, driver_log
        for name in pids:
            log = (tmp_path / "logs" / f"{name}.log").read_text()
            assert "Traceback" not in log, f"{name}:\n{log}"
    finally:
        for pid in pids.values():   # only the PIDs this test's supervisor started
            if _alive(pid):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)


def names_of_nodes():
    from swingboard_bringup import bringup
    return bringup.START_ORDER


def _logs(tmp_path) -> str:
    return "\n".join(f"--- {p.name}\n{p.read_text()[-2000:]}" for p in sorted((tmp_path / "logs").glob("*.log")))


_SPINNING = """
import sys
import numpy  # noqa: F401  (as every node: its OpenBLAS threads exist before SIGHUP is blocked)
from rclpy.node import Node
from swingboard_common.entry import run_node
def make():
    node = Node("hangup_probe")
    node.create_timer(5.0, lambda: None)   # the executor sleeps: SIGHUP must still act at once
    print("spinning", flush=True)
    return node
sys.exit(run_node(make))
"""


def test_sighup_is_a_clean_shutdown(processes):
    proc = processes.python(_SPINNING, name="hangup")
    deadline = time.monotonic() + 30
    while "spinning" not in open(proc.log_path).read() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(signal.SIGHUP)
    assert proc.wait(timeout=10) == 0, open(proc.log_path).read()


_CHILD_OF_A_DEAD_SUPERVISOR = """
import os, sys
os.environ["SWINGBOARD_SUPERVISOR_PID"] = "1"   # not our parent: the supervisor is gone
from rclpy.node import Node
from swingboard_common.entry import run_node
sys.exit(run_node(lambda: Node("orphan_probe")))
"""


def test_a_node_whose_supervisor_is_already_gone_does_not_start(processes):
    proc = processes.python(_CHILD_OF_A_DEAD_SUPERVISOR, name="orphan")
    assert proc.wait(timeout=30) == 1
    assert "supervisor 1 is gone" in open(proc.log_path).read()
