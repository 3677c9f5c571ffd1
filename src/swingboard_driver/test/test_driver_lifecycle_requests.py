"""Invalid requests to ``/driver/change_state`` are answered as errors; the driver lives on.

Before: rclpy raised ``RCLError: Transition is not registered`` out of the service callback and the
driver process exited 1.
"""
import pytest
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from swingboard_common import names

pytestmark = pytest.mark.node


def _call(node, executor, spin, service_type, name, request):
    client = node.create_client(service_type, name)
    assert spin(executor, client.service_is_ready, 30.0), f"{name} not available"
    future = client.call_async(request)
    assert spin(executor, future.done, 30.0), f"{name}: no answer"
    return future.result()


@pytest.mark.parametrize("transition_id, label", [
    (Transition.TRANSITION_ACTIVATE, ""),       # not registered in 'unconfigured'
    (Transition.TRANSITION_DEACTIVATE, ""),
    (99, ""),                                   # no such transition at all
    (0, "bogus"),                               # unknown label
])
def test_an_invalid_transition_is_an_error_answer_not_a_crash(processes, ros_nodes, spin, transition_id, label):
    proc = processes.start(["driver", "--ros-args", "-p", "backend:=plant"], name="driver")
    node = ros_nodes.node("lifecycle_probe")
    executor = ros_nodes.executor(node)
    request = ChangeState.Request()
    request.transition.id = transition_id
    request.transition.label = label
    response = _call(node, executor, spin, ChangeState, f"/{names.DRIVER}/change_state", request)
    assert response.success is False
    state = _call(node, executor, spin, GetState, f"/{names.DRIVER}/get_state", GetState.Request())
    assert state.current_state.id == State.PRIMARY_STATE_UNCONFIGURED
    assert proc.poll() is None, open(proc.log_path).read()
    # and a valid request still works afterwards
    configure = ChangeState.Request()
    configure.transition.id = Transition.TRANSITION_CONFIGURE
    assert _call(node, executor, spin, ChangeState, f"/{names.DRIVER}/change_state", configure).success
    assert proc.poll() is None
    log = open(proc.log_path).read()
    assert "Traceback" not in log, log
    if label == "":
        assert "change_state refused" in log, log
