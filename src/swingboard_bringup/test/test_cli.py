"""The swingboard CLI against a real rclpy node in another process's view (standard services)."""
import subprocess
import sys
import threading

import pytest
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from swingboard_common import names
from swingboard_msgs.srv import Command

pytestmark = pytest.mark.node


@pytest.fixture
def therapy_node(ros_nodes):
    """A node with a ranged parameter, a session-locked one and the session/safety services."""
    node = ros_nodes.node("trajectory_generator")
    node.declare_parameter("flexion_deg", 20.0, ParameterDescriptor(
        description="flexion end, deg", floating_point_range=[FloatingPointRange(from_value=0.0, to_value=40.0)]))
    node.declare_parameter("profile", "head")
    node.add_on_set_parameters_callback(lambda params: SetParametersResult(
        successful=all(p.name != "profile" for p in params), reason="profile is fixed while a session runs"))
    calls = []

    def handler(request, response):
        calls.append(request.reason)
        response.success = request.reason != "refuse me"
        response.message = "started" if response.success else "cannot start: no board state yet"
        return response

    node.create_service(Command, names.SESSION_START, handler)
    executor = ros_nodes.executor(node)
    stop = threading.Event()
    thread = threading.Thread(target=lambda: [executor.spin_once(timeout_sec=0.05) for _ in iter(stop.is_set, True)])
    thread.start()
    yield node, calls
    stop.set()
    thread.join()


def _cli(ros_env, *args):
    return subprocess.run([sys.executable, "-m", "swingboard_bringup.cli", "--timeout", "10", *args],
                          env=ros_env, capture_output=True, text=True, timeout=60)


def test_param_set_get_list_and_refusals(therapy_node, ros_env):
    node, _ = therapy_node
    result = _cli(ros_env, "param", "set", "trajectory_generator", "flexion_deg", "25.5")
    assert result.returncode == 0, result.stderr
    assert node.get_parameter("flexion_deg").value == 25.5

    result = _cli(ros_env, "param", "get", "/trajectory_generator", "flexion_deg")
    assert result.returncode == 0 and "25.5" in result.stdout

    assert "flexion_deg" in _cli(ros_env, "param", "list", "trajectory_generator").stdout

    result = _cli(ros_env, "param", "set", "trajectory_generator", "flexion_deg", "55.0")
    assert result.returncode == 1
    assert node.get_parameter("flexion_deg").value == 25.5     # out of range: nothing changed

    result = _cli(ros_env, "param", "set", "trajectory_generator", "profile", "arm")
    assert result.returncode == 1 and "fixed while a session runs" in result.stderr
    assert node.get_parameter("profile").value == "head"

    dumped = _cli(ros_env, "param", "dump", "trajectory_generator")
    assert dumped.returncode == 0 and "ros__parameters" in dumped.stdout and "25.5" in dumped.stdout


def test_session_command_and_its_refusal(therapy_node, ros_env):
    _, calls = therapy_node
    assert _cli(ros_env, "session", "start", "--reason", "therapist").returncode == 0
    refused = _cli(ros_env, "session", "start", "--reason", "refuse me")
    assert refused.returncode == 1 and "no board state yet" in refused.stderr
    assert calls == ["therapist", "refuse me"]


def test_unreachable_service_is_one_clear_line(ros_env):
    result = subprocess.run([sys.executable, "-m", "swingboard_bringup.cli", "--timeout", "0.5",
                             "session", "pause"], env=ros_env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert "not available" in result.stderr and "Traceback" not in result.stderr


def test_session_course_id_is_an_id_not_free_text(capsys):
    from swingboard_bringup import bringup

    assert bringup.parse_args(["--course-id", "p042-knee.1"]).course_id == "p042-knee.1"
    assert bringup.parse_args([]).course_id is None
    for bad in ("Jane Doe", "", "a/b", "x" * 65):
        with pytest.raises(SystemExit):
            bringup.parse_args(["--course-id", bad])
        assert "--course-id" in capsys.readouterr().err


def test_a_set_assignment_on_the_tools_command_line_is_no_remap_rule_for_rcl(ros_env):
    """``swingboard-session --set driver:drive_mode:=csp``: rcl took the NAME:=VALUE of the session's
    own sys.argv for a remap rule in its deprecated form and warned "Found remap rule ... This syntax
    is deprecated" (rclpy hands rcl sys.argv unless told otherwise)."""
    script = ("import sys\n"
              "sys.argv = ['swingboard-session', '--set', 'driver:drive_mode:=csp']\n"
              "from swingboard_bringup.ros_client import RosClient\n"
              "with RosClient('argv_probe', own_signals=True) as client:\n"
              "    print('client up', client.node.get_name().startswith('argv_probe'))\n")
    result = subprocess.run([sys.executable, "-c", script], env=ros_env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "client up True" in result.stdout, result.stdout
    assert "deprecated" not in result.stderr and "remap rule" not in result.stderr, result.stderr
