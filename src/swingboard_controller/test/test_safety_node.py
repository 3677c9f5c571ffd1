"""safety_monitor node with real rclpy: heartbeat, start-up, e-stop (service and hand switch),
reset rules, limit widening refused during a session, diagnostics and events."""
import time

import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from std_msgs.msg import Bool, String

from diagnostic_msgs.msg import DiagnosticArray
from swingboard_common import names, qos
from swingboard_controller import safety_checks
from swingboard_controller.safety_node import SafetyMonitorNode
from swingboard_msgs.msg import BoardState, SafetyStatus, SessionStatus, TherapySetpoint, TorqueCommand
from swingboard_msgs.srv import Command

pytestmark = pytest.mark.node

# Generous watchdogs (the hard ceilings): the test machine stalls; timing is not what these test.
OVERRIDES = [Parameter("board_state_timeout", value=0.2), Parameter("setpoint_timeout", value=0.5),
             Parameter("torque_command_timeout", value=0.2), Parameter("max_monitor_gap", value=1.0)]


class Feeder:
    """Publishes a consistent bed at rest (board state, setpoint, torque command) at 200 Hz."""

    def __init__(self, node):
        from swingboard_dynamics import Linkage, default_config

        self.node = node
        self.crank_angle = float(Linkage(default_config()).crank_angle_for_board_angle(0.0, "forward"))
        self.board = node.create_publisher(BoardState, names.BOARD_STATE, qos.CONTROL)
        self.setpoint = node.create_publisher(TherapySetpoint, names.SETPOINT, qos.CONTROL)
        self.torque = node.create_publisher(TorqueCommand, names.TORQUE_COMMAND, qos.CONTROL)
        self.session = node.create_publisher(SessionStatus, names.SESSION_STATUS, qos.LATCHED)
        self.hand_switch = node.create_publisher(Bool, names.HAND_SWITCH, qos.STATUS)
        self.status = []
        self.events = []
        self.diagnostics = []
        node.create_subscription(SafetyStatus, names.SAFETY_STATUS, self.status.append, qos.STATUS)
        node.create_subscription(String, names.EVENTS, lambda m: self.events.append(m.data), qos.STATUS)
        node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self.diagnostics.append, 10)
        self.timer = node.create_timer(0.005, self.publish)

    def publish(self):
        stamp = self.node.get_clock().now().to_msg()
        board = BoardState(crank_angle=self.crank_angle, drive_state=BoardState.DRIVE_SWITCHED_ON)
        board.header.stamp = stamp
        setpoint = TherapySetpoint(crank_angle=self.crank_angle, board_angle=0.0)
        setpoint.header.stamp = stamp
        torque = TorqueCommand(torque=0.0)
        torque.header.stamp = stamp
        self.board.publish(board)
        self.setpoint.publish(setpoint)
        self.torque.publish(torque)

    def latest(self):
        return self.status[-1] if self.status else None


@pytest.fixture
def bed(ros_nodes, spin):
    monitor = ros_nodes.node(SafetyMonitorNode, parameter_overrides=OVERRIDES)
    client_node = ros_nodes.node("safety_test_client")
    feeder = Feeder(client_node)
    executor = ros_nodes.executor(monitor, client_node)
    assert spin(executor, lambda: feeder.latest() is not None and feeder.latest().level == SafetyStatus.LEVEL_OK,
                15.0), feeder.latest()
    return monitor, client_node, feeder, executor


def call(executor, spin, node, service, request, timeout=10.0):
    client = node.create_client(_service_type(service), service)
    assert spin(executor, client.service_is_ready, timeout)
    future = client.call_async(request)
    assert spin(executor, future.done, timeout)
    node.destroy_client(client)
    return future.result()


def _service_type(service):
    return SetParameters if service.endswith("set_parameters") else Command


def test_message_constants_match_the_logic_constants():
    assert SafetyStatus.LEVEL_OK == safety_checks.LEVEL_OK
    assert SafetyStatus.LEVEL_WARN == safety_checks.LEVEL_WARN
    assert SafetyStatus.LEVEL_STOP == safety_checks.LEVEL_STOP
    assert SafetyStatus.STOP_CATEGORY_0 == safety_checks.CATEGORY_0
    assert SafetyStatus.STOP_CATEGORY_1 == safety_checks.CATEGORY_1
    assert SafetyStatus.STOP_CATEGORY_2 == safety_checks.CATEGORY_2
    assert SafetyStatus.STOP_CATEGORY_NONE == safety_checks.CATEGORY_NONE
    assert BoardState.DRIVE_FAULT == safety_checks.DRIVE_STATE_FAULT
    assert BoardState.DRIVE_OPERATION_ENABLED == safety_checks.DRIVE_STATE_OPERATION_ENABLED
    bits = {value: name[len("FAULT_"):] for name, value in vars(BoardState).items()
            if name.startswith("FAULT_") and isinstance(value, int)}
    assert bits == safety_checks.DRIVER_FAULT_BITS


def test_start_up_reports_stop_not_latched_until_inputs_arrive(ros_nodes, spin):
    monitor = ros_nodes.node(SafetyMonitorNode, parameter_overrides=OVERRIDES)
    listener = ros_nodes.node("safety_test_listener")
    status = []
    listener.create_subscription(SafetyStatus, names.SAFETY_STATUS, status.append, qos.STATUS)
    executor = ros_nodes.executor(monitor, listener)
    assert spin(executor, lambda: len(status) >= 5, 10.0)
    for message in status:
        assert message.level == SafetyStatus.LEVEL_STOP and message.stop_category == SafetyStatus.STOP_CATEGORY_0
        assert not message.latched
        assert {fault.code for fault in message.active_faults} == {400, 401, 402}
        assert all("not yet received" in fault.text for fault in message.active_faults)
    sequences = [message.sequence for message in status]
    assert sequences == sorted(sequences) and len(set(sequences)) == len(sequences)


def test_heartbeat_advances_at_about_the_publish_rate(bed, spin):
    _, _, feeder, executor = bed
    first = feeder.latest().sequence
    start = time.monotonic()
    spin(executor, lambda: False, 1.0)
    elapsed = time.monotonic() - start
    advanced = feeder.latest().sequence - first
    assert advanced > 10 * elapsed  # liveness only (100 Hz nominal; the machine is noisy)
    assert feeder.latest().level == SafetyStatus.LEVEL_OK
    stamp_age = (feeder.node.get_clock().now().nanoseconds
                 - (feeder.latest().header.stamp.sec * 10**9 + feeder.latest().header.stamp.nanosec))
    assert 0 <= stamp_age < 2e9


def test_emergency_stop_service_latches_category_1_until_reset(bed, spin):
    _, client_node, feeder, executor = bed
    response = call(executor, spin, client_node, names.EMERGENCY_STOP, Command.Request(reason="test e-stop"))
    assert response.success
    assert spin(executor, lambda: feeder.latest().level == SafetyStatus.LEVEL_STOP, 5.0)
    stop = feeder.latest()
    assert stop.stop_category == SafetyStatus.STOP_CATEGORY_1 and stop.latched
    assert [(f.code, f.name) for f in stop.active_faults] == [(501, "emergency_stop")]
    assert "test e-stop" in stop.active_faults[0].text
    spin(executor, lambda: False, 0.3)
    assert feeder.latest().level == SafetyStatus.LEVEL_STOP  # latched
    response = call(executor, spin, client_node, names.SAFETY_RESET, Command.Request(reason="checked"))
    assert response.success, response.message
    assert spin(executor, lambda: feeder.latest().level == SafetyStatus.LEVEL_OK, 5.0)
    assert any("emergency stop requested: test e-stop" in event for event in feeder.events)


def test_hand_switch_stops_category_1_and_reset_is_refused_while_it_is_held(bed, spin):
    _, client_node, feeder, executor = bed
    feeder.hand_switch.publish(Bool(data=True))
    assert spin(executor, lambda: feeder.latest().level == SafetyStatus.LEVEL_STOP, 5.0)
    assert feeder.latest().stop_category == SafetyStatus.STOP_CATEGORY_1 and feeder.latest().latched
    response = call(executor, spin, client_node, names.SAFETY_RESET, Command.Request(reason="too early"))
    assert not response.success and "cause present" in response.message and "hand_switch" in response.message
    feeder.hand_switch.publish(Bool(data=False))
    spin(executor, lambda: False, 0.2)
    assert feeder.latest().level == SafetyStatus.LEVEL_STOP
    response = call(executor, spin, client_node, names.SAFETY_RESET, Command.Request(reason="released"))
    assert response.success, response.message
    assert spin(executor, lambda: feeder.latest().level == SafetyStatus.LEVEL_OK, 5.0)


def test_driver_fault_is_category_0_and_published_at_once(bed, spin):
    monitor, _, feeder, executor = bed
    feeder.timer.cancel()
    count = len(feeder.status)
    board = BoardState(crank_angle=feeder.crank_angle, fault_flags=BoardState.FAULT_EMCY, last_emcy_code=0x2310)
    board.header.stamp = feeder.node.get_clock().now().to_msg()
    feeder.board.publish(board)
    assert spin(executor, lambda: any(m.level == SafetyStatus.LEVEL_STOP for m in feeder.status[count:]), 5.0)
    stop = next(m for m in feeder.status[count:] if m.level == SafetyStatus.LEVEL_STOP)
    assert stop.stop_category == SafetyStatus.STOP_CATEGORY_0
    assert "EMCY" in next(f.text for f in stop.active_faults if f.code == 300)


def _set(executor, spin, node, **values):
    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()
                                                for name, value in values.items()])
    return call(executor, spin, node, f"/{names.SAFETY_MONITOR}/set_parameters", request).results[0]


def test_widening_is_refused_while_a_session_runs_narrowing_applies(bed, spin):
    monitor, client_node, feeder, executor = bed
    feeder.session.publish(SessionStatus(state=SessionStatus.STATE_RUNNING, state_name="RUNNING"))
    assert spin(executor, lambda: monitor.monitor.session_running, 5.0)
    result = _set(executor, spin, client_node, max_board_speed=0.5)
    assert result.successful and monitor.get_parameter("max_board_speed").value == 0.5
    assert monitor.monitor.limits.max_board_speed == 0.5
    result = _set(executor, spin, client_node, max_board_speed=0.8)
    assert not result.successful and "while a session runs" in result.reason
    assert monitor.get_parameter("max_board_speed").value == 0.5 and monitor.monitor.limits.max_board_speed == 0.5
    result = _set(executor, spin, client_node, max_board_speed=1.5)  # beyond the hard ceiling: rclpy's range
    assert not result.successful
    result = _set(executor, spin, client_node, hard_max_board_speed=0.9)
    assert not result.successful and "read-only" in result.reason
    feeder.session.publish(SessionStatus(state=SessionStatus.STATE_IDLE, state_name="IDLE"))
    assert spin(executor, lambda: not monitor.monitor.session_running, 5.0)
    assert _set(executor, spin, client_node, max_board_speed=0.8).successful
    assert monitor.monitor.limits.max_board_speed == 0.8
    assert spin(executor, lambda: any("refused: widening max_board_speed 0.5 -> 0.8" in e for e in feeder.events), 5.0)


def test_diagnostics_carry_one_status_per_check(bed, spin):
    _, _, feeder, executor = bed
    assert spin(executor, lambda: len(feeder.diagnostics) >= 1, 5.0)
    statuses = {status.name: status for status in feeder.diagnostics[-1].status}
    for name in safety_checks.FAULTS:
        assert f"safety_monitor: {name}" in statuses
    speed = statuses["safety_monitor: board_speed"]
    assert speed.level == b"\x00" and {v.key: v.value for v in speed.values}["code"] == "101"
    assert "safety_monitor: verdict" in statuses


def test_an_exception_while_evaluating_latches_an_internal_error_category_0(bed, spin):
    monitor, _, feeder, executor = bed

    def broken(sample, now):
        raise RuntimeError("injected")

    monitor.monitor.board_state = broken
    assert spin(executor, lambda: feeder.latest().level == SafetyStatus.LEVEL_STOP, 5.0)
    stop = feeder.latest()
    assert stop.stop_category == SafetyStatus.STOP_CATEGORY_0 and stop.latched
    assert any(f.code == 900 and "RuntimeError: injected" in f.text for f in stop.active_faults)
