"""One bed per ROS domain: swingboard-session holds its domain and refuses one another bed is on."""
from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

pytestmark = [pytest.mark.node, pytest.mark.slow]

SESSION = pathlib.Path(sys.executable).with_name("swingboard-session")
def _session(tmp_path, *args, env=None):
    return subprocess.run([str(SESSION), "--runs-dir", str(tmp_path / "runs"), "--no-report", "--cycles", "1",
                           "--timeout", "5", *args], capture_output=True, text=True, timeout=120,
                          env=env or dict(os.environ))


def test_a_second_bed_on_a_held_domain_is_refused_with_the_way_out(tmp_path, ros_domain_id):
    # This test holds its own domain, as a running bed (or another test run) does.
    result = _session(tmp_path, "--domain", str(ros_domain_id))
    assert result.returncode == 1, result
    assert f"ROS domain {ros_domain_id} is in use by another swingboard process" in result.stderr
    assert "--domain N" in result.stderr
    assert not (tmp_path / "runs").exists(), "nothing started"


def test_a_bed_already_on_the_graph_is_seen_and_refused(tmp_path, processes, unheld_domain_id):
    domain = unheld_domain_id
    # a bed started otherwise (e.g. ros2 launch), holding no lock: a node of it is on the domain
    processes.start([str(pathlib.Path(sys.executable).with_name("safety_monitor"))],
                    env={"ROS_DOMAIN_ID": str(domain)}, name="other_bed_monitor")
    time.sleep(3.0)
    result = _session(tmp_path, "--domain", str(domain))
    assert result.returncode == 1, result
    refusal = next(line for line in result.stdout.splitlines() if "another bed" in line)
    assert f"another bed is already on ROS domain {domain} (" in refusal, result.stdout
    # what discovery has shown by then: the monitor's node, its topics, or both
    assert "/safety_monitor" in refusal or "/swingboard/safety_status" in refusal, refusal
    assert "--domain N" in result.stdout
    assert not list((tmp_path / "runs").glob("*/metadata.yaml")), "no recorder was started"


def test_domain_chooses_where_the_bed_runs_and_holds_it(tmp_path, spin, unheld_domain_id):
    domain = unheld_domain_id
    env = dict(os.environ, ROS_DOMAIN_ID="0")
    first = subprocess.Popen([str(SESSION), "--runs-dir", str(tmp_path / "runs"), "--no-report", "--cycles", "1",
                              "--domain", str(domain)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True, env=env, start_new_session=True)
    try:
        import rclpy
        from rclpy.context import Context

        context = Context()
        rclpy.init(context=context, domain_id=domain)
        try:
            watcher = rclpy.create_node("domain_watcher", context=context)
            from rclpy.executors import SingleThreadedExecutor
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(watcher)
            seen = spin(executor, lambda: ("recorder", "/") in watcher.get_node_names_and_namespaces(), 60.0)
            watcher.destroy_node()
            executor.shutdown()
        finally:
            rclpy.shutdown(context=context)
        assert seen, "the bed's nodes are not on the chosen domain"
        second = _session(tmp_path / "second", "--domain", str(domain), env=env)
        assert second.returncode == 1 and f"ROS domain {domain} is in use" in second.stderr, second
    finally:
        if first.poll() is None:
            os.kill(first.pid, signal.SIGINT)
        output, _ = first.communicate(timeout=90)
    assert f"ROS_DOMAIN_ID={domain}" in output, output
