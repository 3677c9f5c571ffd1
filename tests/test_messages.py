"""swingboard_msgs: the interfaces import, serialize, round-trip and cross processes on loopback."""
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from swingboard_msgs.msg import (BoardState, ControllerState, Fault, LoadEstimate, SafetyStatus,
                                 SessionStatus, TherapySetpoint, TorqueCommand)
from swingboard_msgs.srv import Command


def _filled(message_type):
    """A message with every numeric field set to a distinct non-default value."""
    message = message_type()
    for index, (name, type_name) in enumerate(message.get_fields_and_field_types().items()):
        if type_name in ("double", "float"):
            setattr(message, name, 0.25 + index)
        elif type_name.startswith(("uint", "int")):
            setattr(message, name, index + 1)
        elif type_name == "boolean":
            setattr(message, name, True)
        elif type_name == "string":
            setattr(message, name, f"text-{index}")
    return message


@pytest.mark.parametrize("message_type", [BoardState, TherapySetpoint, TorqueCommand,
                                          ControllerState, LoadEstimate, SessionStatus])
def test_round_trip_through_rclpy_serialization(message_type):
    message = _filled(message_type)
    message.header.stamp.sec = 12
    message.header.frame_id = "crank"
    restored = deserialize_message(serialize_message(message), message_type)
    assert restored == message
    assert restored.header.stamp.sec == 12


def test_safety_status_carries_faults_and_sequence():
    status = SafetyStatus(level=SafetyStatus.LEVEL_STOP, stop_category=SafetyStatus.STOP_CATEGORY_1,
                          latched=True, sequence=2**40)
    status.active_faults = [Fault(code=101, name="board_speed", text="E speed 1.2 m/s > 1.0 m/s",
                                  level=SafetyStatus.LEVEL_STOP,
                                  stop_category=SafetyStatus.STOP_CATEGORY_1)]
    restored = deserialize_message(serialize_message(status), SafetyStatus)
    assert restored.sequence == 2**40
    assert restored.active_faults[0].name == "board_speed"
    assert restored.active_faults[0].stop_category == SafetyStatus.STOP_CATEGORY_1


def test_field_checks_reject_wrong_types():
    with pytest.raises(AssertionError):
        BoardState(crank_angle="fast")
    with pytest.raises(AssertionError):
        SafetyStatus(level=300)


def test_command_service_types():
    request = Command.Request(reason="therapist stop")
    response = Command.Response(success=False, message="session not running")
    assert deserialize_message(serialize_message(request), Command.Request).reason == "therapist stop"
    assert deserialize_message(serialize_message(response), Command.Response) == response


_TALKER = """
import sys, time, rclpy
from swingboard_msgs.msg import BoardState
rclpy.init()
node = rclpy.create_node('board_state_talker')
pub = node.create_publisher(BoardState, '/swingboard/board_state', 10)
deadline = time.monotonic() + 30
i = 0
while rclpy.ok() and time.monotonic() < deadline:
    i += 1
    pub.publish(BoardState(crank_angle=0.001 * i, simulated=True, drive_state=4))
    time.sleep(0.01)
"""


@pytest.mark.node
def test_board_state_crosses_processes_on_loopback(processes, ros_nodes, spin):
    received = []
    listener = ros_nodes.node("board_state_listener")
    listener.create_subscription(BoardState, "/swingboard/board_state", received.append, 10)
    executor = ros_nodes.executor(listener)
    talker = processes.python(_TALKER, name="talker")
    assert spin(executor, lambda: len(received) >= 5, timeout_sec=20.0), open(talker.log_path).read()
    assert all(message.simulated and message.drive_state == 4 for message in received)
    angles = [message.crank_angle for message in received]
    assert angles == sorted(angles) and angles[0] > 0.0
