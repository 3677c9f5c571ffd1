"""run_node: a node that cannot start exits 1 with one line; SIGINT is a normal exit (0)."""
import signal
import time

import pytest

pytestmark = pytest.mark.node

_BAD_CONFIG = """
import sys
from swingboard_common.entry import run_node
def make():
    raise ValueError("linkage_config: /nope.yaml does not exist")
sys.exit(run_node(make))
"""

_SPINNING = """
import sys
from rclpy.node import Node
from swingboard_common.entry import run_node
def make():
    node = Node("entry_probe")
    node.create_timer(0.001, lambda: None)
    print("spinning", flush=True)
    return node
sys.exit(run_node(make))
"""


def test_a_node_that_cannot_start_exits_1_with_one_line(processes):
    proc = processes.python(_BAD_CONFIG, name="bad")
    assert proc.wait(timeout=60) == 1
    output = open(proc.log_path).read().strip()
    assert output.splitlines() == ["-c: error: linkage_config: /nope.yaml does not exist"]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_is_a_normal_shutdown(processes, sig):
    proc = processes.python(_SPINNING, name="spinning")
    deadline = time.monotonic() + 30
    while "spinning" not in open(proc.log_path).read() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(sig)
    assert proc.wait(timeout=30) == 0, open(proc.log_path).read()
