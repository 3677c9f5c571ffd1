"""The driver lifecycle node with real rclpy: transitions from a client, torque only with a fresh
OK safety status, zero torque when the safety publisher stops, stop categories, services,
fault reporting, bad parameters, the socketcan fallback."""
from __future__ import annotations

import pathlib
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from swingboard_common import names, qos
from swingboard_msgs.msg import BoardState, SafetyStatus, TorqueCommand

from swingboard_driver.backends import dynamics_plant_factory
from swingboard_driver.driver_node import DriverNode

pytestmark = pytest.mark.node
EDS = str(pathlib.Path(__file__).resolve().parents[3] / "config" / "eds" / "swingboard_drive.eds")
# Deadlines generous for this shared, noisy host (tests assert behaviour, not timing).
ROBUST = dict(rpdo_deadline=0.5, heartbeat_timeout_factor=10.0, stale_fault_cycles=500,
              realtime_priority=20, joint_state_decimation=10)
DYNAMICS = dynamics_plant_factory("", -1.0, 0.0).dynamics


class Harness:
    """A test node on the driver's topics: safety heartbeat and torque publishers, recorders."""

    def __init__(self, ros_nodes, spin, **parameters):
        values = {**ROBUST, **parameters}
        self.driver = ros_nodes.node(DriverNode, parameter_overrides=[Parameter(k, value=v) for k, v in values.items()])
        self.node = ros_nodes.node("driver_test_client")
        self.executor = ros_nodes.executor(self.driver, self.node)
        self._spin = spin
        self.board, self.joints, self.events, self.diagnostics = [], [], [], []
        self.node.create_subscription(BoardState, names.BOARD_STATE, self.board.append, qos.CONTROL)
        self.node.create_subscription(JointState, names.JOINT_STATES, self.joints.append, qos.CONTROL)
        self.node.create_subscription(String, names.EVENTS, lambda m: self.events.append(m.data), qos.STATUS)
        self.node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self.diagnostics.append, 10)
        self.safety_pub = self.node.create_publisher(SafetyStatus, names.SAFETY_STATUS, qos.STATUS)
        self.torque_pub = self.node.create_publisher(TorqueCommand, names.TORQUE_COMMAND, qos.CONTROL)
        self.safety = None            # (level, stop category) published at 100 Hz, None = silent
        self.torque_on = False        # publish the gravity-holding torque at 200 Hz
        self.sequence = 0
        self.node.create_timer(0.01, self._publish_safety)
        self.node.create_timer(0.005, self._publish_torque)
        self.change = self.node.create_client(ChangeState, f"/{names.DRIVER}/change_state")
        self.get = self.node.create_client(GetState, f"/{names.DRIVER}/get_state")

    def _publish_safety(self):
        if self.safety is None:
            return
        self.sequence += 1
        msg = SafetyStatus(level=self.safety[0], stop_category=self.safety[1], sequence=self.sequence)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.safety_pub.publish(msg)

    def hold_torque(self):
        return DYNAMICS.gravity_torque(self.board[-1].crank_angle) if self.board else 0.0

    def _publish_torque(self):
        if self.torque_on:
            msg = TorqueCommand(torque=self.hold_torque(), source="test")
            msg.header.stamp = self.node.get_clock().now().to_msg()
            self.torque_pub.publish(msg)

    def spin_until(self, predicate, timeout=3.0):
        return self._spin(self.executor, predicate, timeout)

    def call(self, client, request, timeout=5.0):
        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout)
        return future.result()

    def transition(self, transition_id):
        return self.call(self.change, ChangeState.Request(transition=Transition(id=transition_id))).success

    def state(self):
        return self.call(self.get, GetState.Request()).current_state.label

    def trigger(self, service):
        client = self.node.create_client(Trigger, f"/{names.DRIVER}/{service}")
        return self.call(client, Trigger.Request())

    def latest(self):
        return self.board[-1] if self.board else None

    def until_board(self, predicate, timeout=3.0):
        return self.spin_until(lambda: self.board and predicate(self.board[-1]), timeout)


@pytest.fixture
def harness(ros_nodes, spin):
    made = []

    def make(**parameters):
        made.append(Harness(ros_nodes, spin, **parameters))
        return made[-1]
    yield make


def test_lifecycle_transitions_from_a_client(harness):
    h = harness()
    assert h.state() == "unconfigured"
    assert h.transition(Transition.TRANSITION_CONFIGURE)
    assert h.state() == "inactive"
    assert h.until_board(lambda b: b.drive_state == BoardState.DRIVE_SWITCH_ON_DISABLED)
    assert h.latest().simulated and h.latest().commanded_torque == 0.0
    assert h.spin_until(lambda: h.joints, 2.0) and h.joints[-1].name == [names.CRANK_JOINT]
    assert len(h.joints[-1].effort) == 1
    assert h.transition(Transition.TRANSITION_ACTIVATE)       # no safety status yet: stays disabled
    assert h.state() == "active"
    assert h.until_board(lambda b: b.inhibit_flags & BoardState.INHIBIT_SAFETY_NOT_OK)
    assert h.latest().drive_state != BoardState.DRIVE_OPERATION_ENABLED
    h.safety, h.torque_on = (SafetyStatus.LEVEL_OK, SafetyStatus.STOP_CATEGORY_NONE), True
    assert h.until_board(lambda b: b.drive_state == BoardState.DRIVE_OPERATION_ENABLED and b.commanded_torque != 0.0)
    assert h.transition(Transition.TRANSITION_DEACTIVATE)     # controlled stop, then disabled
    assert h.state() == "inactive"
    assert h.until_board(lambda b: b.drive_state == BoardState.DRIVE_SWITCH_ON_DISABLED and b.commanded_torque == 0.0)
    assert h.transition(Transition.TRANSITION_CLEANUP)
    assert h.state() == "unconfigured"
    cleaned_up = time.time()
    h.spin_until(lambda: False, 0.3)                          # drain what was queued before
    last = h.board[-1].header.stamp
    assert last.sec + last.nanosec * 1e-9 <= cleaned_up       # the cycle stopped, the bus released


def test_torque_only_with_fresh_ok_safety_and_zero_when_it_stops(harness):
    h = harness()
    assert h.transition(Transition.TRANSITION_CONFIGURE) and h.transition(Transition.TRANSITION_ACTIVATE)
    h.torque_on = True
    h.spin_until(lambda: False, 0.3)
    assert all(b.commanded_torque == 0.0 for b in h.board)    # commands but no safety status: no torque
    h.safety = (SafetyStatus.LEVEL_OK, SafetyStatus.STOP_CATEGORY_NONE)
    assert h.until_board(lambda b: b.drive_state == BoardState.DRIVE_OPERATION_ENABLED and b.inhibit_flags == 0
                         and abs(b.commanded_torque - h.hold_torque()) < 0.1)
    assert h.until_board(lambda b: abs(b.measured_torque - b.commanded_torque) < 0.1)   # 0x6077 follows
    h.safety = None                                           # the safety monitor dies
    assert h.until_board(lambda b: b.commanded_torque == 0.0 and b.inhibit_flags & BoardState.INHIBIT_SAFETY_NOT_OK, 2.0)
    assert h.until_board(lambda b: b.drive_state == BoardState.DRIVE_SWITCHED_ON)   # Cat 0: brake on
    h.safety = (SafetyStatus.LEVEL_WARN, SafetyStatus.STOP_CATEGORY_2)  # WARN still allows torque
    assert h.until_board(lambda b: b.drive_state == BoardState.DRIVE_OPERATION_ENABLED and b.commanded_torque != 0.0)
    h.torque_on = False                                       # the controller stops commanding
    assert h.until_board(lambda b: b.commanded_torque == 0.0 and b.inhibit_flags & BoardState.INHIBIT_COMMAND_STALE)
    assert h.latest().fault_flags == 0


@pytest.mark.parametrize("category, states", [
    (SafetyStatus.STOP_CATEGORY_0, {BoardState.DRIVE_SWITCHED_ON}),
    (SafetyStatus.STOP_CATEGORY_1, {BoardState.DRIVE_QUICK_STOP_ACTIVE, BoardState.DRIVE_SWITCH_ON_DISABLED,
                                    BoardState.DRIVE_READY_TO_SWITCH_ON, BoardState.DRIVE_SWITCHED_ON})])
def test_safety_stop_categories(harness, category, states):
    h = harness(autostart=True)
    assert h.state() == "active"
    h.safety, h.torque_on = (SafetyStatus.LEVEL_OK, SafetyStatus.STOP_CATEGORY_NONE), True
    assert h.until_board(lambda b: b.drive_state == BoardState.DRIVE_OPERATION_ENABLED and b.commanded_torque != 0.0)
    h.safety = (SafetyStatus.LEVEL_STOP, category)
    assert h.until_board(lambda b: b.drive_state in states and b.commanded_torque == 0.0)
    if category == SafetyStatus.STOP_CATEGORY_0:             # torque off at once, no ramp
        assert BoardState.DRIVE_QUICK_STOP_ACTIVE not in {b.drive_state for b in h.board}
    assert h.latest().fault_flags == 0


def test_fault_reported_latched_and_recovered_by_service(harness):
    h = harness(autostart=True)
    h.safety, h.torque_on = (SafetyStatus.LEVEL_OK, SafetyStatus.STOP_CATEGORY_NONE), True
    assert h.until_board(lambda b: b.drive_state == BoardState.DRIVE_OPERATION_ENABLED)
    h.driver._stack.emulator.inject_emcy(0x4310)
    assert h.until_board(lambda b: b.fault_flags & BoardState.FAULT_EMCY and b.commanded_torque == 0.0)
    assert h.latest().last_emcy_code == 0x4310
    assert h.spin_until(lambda: any("0x4310" in e for e in h.events), 2.0)
    assert not h.trigger("enable").success                    # latched: recover first
    response = h.trigger("recover")
    assert response.success, response.message
    assert h.until_board(lambda b: b.fault_flags == 0 and b.drive_state == BoardState.DRIVE_SWITCH_ON_DISABLED)
    h.spin_until(lambda: False, 0.1)
    assert h.latest().drive_state == BoardState.DRIVE_SWITCH_ON_DISABLED   # never re-enabled by itself
    assert h.trigger("enable").success
    assert h.until_board(lambda b: b.drive_state == BoardState.DRIVE_OPERATION_ENABLED)
    assert h.trigger("halt").success
    assert h.until_board(lambda b: b.drive_state == BoardState.DRIVE_SWITCH_ON_DISABLED)
    h.diagnostics.clear()
    assert h.spin_until(lambda: h.diagnostics, 3.0)
    status = {s.name: s for s in h.diagnostics[-1].status}
    assert {"driver: cycle timing", "driver: bus", "driver: drive state", "driver: fault history"} <= set(status)
    history = " ".join(kv.value for kv in status["driver: fault history"].values)
    assert "EMCY" in history and "cleared" in history


def test_init_service_resets_and_configures_the_drive(harness):
    h = harness()
    assert not h.trigger("init").success                      # not configured
    assert h.transition(Transition.TRANSITION_CONFIGURE)
    response = h.trigger("init")
    assert response.success, response.message
    assert h.until_board(lambda b: b.drive_state == BoardState.DRIVE_SWITCH_ON_DISABLED and b.fault_flags == 0)


def test_bad_parameters_are_rejected_with_the_reason(harness):
    h = harness()
    driver = h.driver
    result = driver.set_parameters([Parameter("over_torque", value=10.0)])[0]
    assert not result.successful and "over_torque" in result.reason and "max_torque" in result.reason
    result = driver.set_parameters([Parameter("backend", value="serial")])[0]
    assert not result.successful and "sim_can" in result.reason
    result = driver.set_parameters([Parameter("can_interface", value="serial")])[0]
    assert not result.successful and "socketcan" in result.reason      # wired adapters only
    result = driver.set_parameters([Parameter("cycle_period", value=0.5)])[0]
    assert not result.successful                              # outside the descriptor's range
    result = driver.set_parameters([Parameter("master_node_id", value=2)])[0]
    assert not result.successful and "differ" in result.reason
    assert driver.get_parameter("over_torque").value == 38.0  # nothing changed
    assert driver.set_parameters([Parameter("over_speed", value=2.0)])[0].successful
    assert h.transition(Transition.TRANSITION_CONFIGURE)
    result = driver.set_parameters([Parameter("over_speed", value=1.0)])[0]
    assert not result.successful and "configure" in result.reason


def test_socketcan_unavailable_fails_configure_without_fallback(harness):
    h = harness(backend="socketcan", allow_sim_fallback=False)
    assert not h.transition(Transition.TRANSITION_CONFIGURE)
    assert h.state() == "unconfigured"


def test_socketcan_unavailable_falls_back_loudly(harness):
    h = harness(backend="socketcan", allow_sim_fallback=True)
    assert h.transition(Transition.TRANSITION_CONFIGURE)
    assert h.until_board(lambda b: b.simulated)
    assert h.spin_until(lambda: any("FALLING BACK" in e for e in h.events), 2.0)
    assert h.spin_until(lambda: h.diagnostics, 3.0)
    state = [s for s in h.diagnostics[-1].status if s.name == "driver: drive state"][0]
    assert "FALLING BACK" in state.message and state.level == state.WARN


def test_inject_fault_service_takes_the_fault_as_an_enum(harness):
    from swingboard_msgs.srv import InjectFault

    h = harness(autostart=True, fault_injection=True)
    assert h.until_board(lambda b: b.drive_state != 0, 10.0)
    client = h.node.create_client(InjectFault, f"/{names.DRIVER}/inject_fault")
    refused = h.call(client, InjectFault.Request(fault=InjectFault.Request.FAULT_EMCY))   # no emcy_code
    assert not refused.success and "emcy_code" in refused.message
    response = h.call(client, InjectFault.Request(fault=InjectFault.Request.FAULT_EMCY, emcy_code=0x8611))
    assert response.success and "0x8611" in response.message
    assert h.until_board(lambda b: b.fault_flags & BoardState.FAULT_EMCY and b.last_emcy_code == 0x8611, 10.0)
