"""With the project's environment, every packet DDS sends goes to 127.0.0.1 (checked with strace)."""
import re
import shutil
import subprocess
import sys

import pytest

_PUBSUB = """
import time, rclpy
from std_msgs.msg import String
from rclpy.executors import SingleThreadedExecutor
rclpy.init()
talker, listener = rclpy.create_node('loopback_talker'), rclpy.create_node('loopback_listener')
publisher = talker.create_publisher(String, '/swingboard/loopback_check', 10)
received = []
listener.create_subscription(String, '/swingboard/loopback_check', received.append, 10)
executor = SingleThreadedExecutor()
executor.add_node(talker); executor.add_node(listener)
deadline = time.monotonic() + 3.0
while time.monotonic() < deadline:
    publisher.publish(String(data='x'))
    executor.spin_once(timeout_sec=0.02)
print('received', len(received))
"""


@pytest.mark.skipif(shutil.which("strace") is None, reason="strace not installed")
def test_dds_sends_only_to_loopback(ros_env, tmp_path):
    trace = tmp_path / "trace.log"
    result = subprocess.run(["strace", "-f", "-e", "trace=sendto,sendmsg,connect", "-o", str(trace),
                             sys.executable, "-c", _PUBSUB], env=ros_env, capture_output=True,
                            text=True, timeout=120)
    if result.returncode != 0 and "ptrace" in result.stderr:
        pytest.skip("ptrace not permitted here")
    assert result.returncode == 0, result.stderr[-2000:]
    assert int(result.stdout.split()[-1]) > 0, "the check needs real DDS traffic"
    destinations = set(re.findall(r'inet_addr\("([0-9.]+)"\)', trace.read_text()))
    assert destinations, "no IPv4 sends seen"
    assert destinations == {"127.0.0.1"}
    assert "AF_INET6" not in trace.read_text()
