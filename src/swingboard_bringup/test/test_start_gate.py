"""The start gate: ``swingboard-session`` starts the nodes while its domain check waits for
discovery (1.5 s), so their start-up overlaps it, and a node joins the ROS domain only once the
check has passed; a refused bring-up closes the gates and no node ever joins. Before: the check
ran first and the nodes were started only after it, 1.5 s later on every bring-up.

A real node process (``run_node``) behind a real gate (ProcessSet); the bring-up order with a
stand-in client and process set (no ROS graph needed for the order)."""
import os
import pathlib
import sys
import time

import pytest

from swingboard_bringup import bringup
from swingboard_bringup.processes import ProcessSet

pytestmark = pytest.mark.node

_NODE = """
import sys
from swingboard_common.entry import run_node
def make():
    print("joined the domain", flush=True)     # only after rclpy.init: the node is on the graph
    raise RuntimeError("probe ends here")
sys.exit(run_node(make))
"""


def _log(node) -> str:
    return node.log_path.read_text() if node.log_path.exists() else ""


def _wait(predicate, timeout=30.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


@pytest.fixture
def gated(tmp_path, ros_env):
    processes = ProcessSet(ros_env, tmp_path / "logs")
    node = processes.start("probe", [sys.executable, "-c", _NODE], gated=True)
    yield processes, node
    processes.stop_all()


def test_a_gated_node_joins_only_once_the_gate_opens(gated):
    processes, node = gated
    time.sleep(2.0)                                  # its imports are done by now; it waits at the gate
    assert node.running() and "joined" not in _log(node), _log(node)
    processes.open_gates()
    assert _wait(lambda: "joined the domain" in _log(node)), _log(node)


def test_a_closed_gate_ends_the_node_without_joining(gated):
    processes, node = gated
    time.sleep(1.0)
    codes = processes.stop_all()
    assert codes == {"probe": 1}
    assert "not started: the supervisor closed the start gate" in _log(node) and "joined" not in _log(node)


def test_an_ungated_node_starts_at_once(tmp_path, ros_env):
    processes = ProcessSet(ros_env, tmp_path / "logs")
    node = processes.start("probe", [sys.executable, "-c", _NODE])
    try:
        assert _wait(lambda: "joined the domain" in _log(node)), _log(node)
    finally:
        processes.stop_all()


def test_the_bring_up_starts_the_nodes_gated_before_the_domain_check_and_opens_after(tmp_path, monkeypatch):
    steps = []
    args = bringup.parse_args(["--runs-dir", str(tmp_path), "--backend", "plant"])
    session = bringup.Session(args, tmp_path / "run")

    class Client:
        def __init__(self, *_, **__):
            steps.append("client")

    monkeypatch.setattr(bringup, "RosClient", Client)
    monkeypatch.setattr(session, "start_nodes", lambda config, gated=False: steps.append(f"start gated={gated}"))
    monkeypatch.setattr(session, "check_domain_free", lambda: steps.append("domain check"))
    monkeypatch.setattr(session.processes, "open_gates", lambda: steps.append("open gates"))
    for name in ("watch", "wait_ready", "wait_safety_ok"):
        monkeypatch.setattr(session, name, lambda *a, name=name, **k: steps.append(name))
    monkeypatch.setattr(session, "driver_transition", lambda *a, **k: steps.append("driver"))
    session.bring_up(pathlib.Path(os.environ.get("SWINGBOARD_ROOT", ".")) / "config")
    assert steps[:5] == ["client", "start gated=True", "domain check", "open gates", "watch"], steps
    assert steps.index("open gates") < steps.index("wait_ready")
