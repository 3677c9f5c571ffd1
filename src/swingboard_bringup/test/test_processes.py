"""ProcessSet: logs per process, ordered stop, escalation for a process that ignores SIGINT/SIGTERM."""
import os
import sys

from swingboard_bringup.processes import ProcessSet

_WRITES_ON_SIGINT = """
import signal, sys, time, pathlib
out = pathlib.Path(sys.argv[1])
def stop(*_):
    with out.open('a') as f: f.write(sys.argv[2] + '\\n')
    sys.exit(0)
signal.signal(signal.SIGINT, stop)
print('ready', flush=True)
while True: time.sleep(0.05)
"""

_STUBBORN = """
import signal, time
signal.signal(signal.SIGINT, signal.SIG_IGN); signal.signal(signal.SIGTERM, signal.SIG_IGN)
print('ready', flush=True)
while True: time.sleep(0.05)
"""


def _wait_ready(node):
    import time
    deadline = time.monotonic() + 20
    while "ready" not in node.log_tail() and time.monotonic() < deadline:
        time.sleep(0.02)


def test_stop_all_follows_the_given_order_and_logs_each_process(tmp_path):
    order_file = tmp_path / "order.txt"
    processes = ProcessSet(dict(os.environ), tmp_path / "logs")
    for name in ("recorder", "driver", "controller"):
        node = processes.start(name, [sys.executable, "-c", _WRITES_ON_SIGINT, str(order_file), name])
        _wait_ready(node)
    codes = processes.stop_all(["controller", "driver"], grace_sec=5.0)
    assert order_file.read_text().split() == ["controller", "driver", "recorder"]
    assert codes == {"controller": 0, "driver": 0, "recorder": 0}
    assert all((tmp_path / "logs" / f"{name}.log").exists() for name in codes)
    assert processes.dead() == processes.nodes  # all ended


def test_a_process_ignoring_signals_is_killed(tmp_path):
    processes = ProcessSet(dict(os.environ), tmp_path / "logs")
    node = processes.start("stubborn", [sys.executable, "-c", _STUBBORN])
    _wait_ready(node)
    assert processes.stop(node, grace_sec=0.3) == -9
    assert not node.running()
