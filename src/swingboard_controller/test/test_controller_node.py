"""The controller node with real rclpy in closed loop with the simulated bed.

Test fixture (not product code): ``BedSimulator``, an rclpy node that stands in for the driver
and the trajectory generator, in lockstep with the controller: it publishes the head-profile
TherapySetpoint and the BoardState, and each TorqueCommand that answers steps
swingboard_dynamics.Plant by 1 ms (a zero-torque command: the holding brake keeps the crank
still) and publishes the next state. So plant time advances with the exchanges, not with the
wall clock, and a loaded shared machine slows the test down instead of degrading the loop. A
timer republishes the state when no answer came (start-up, lost message). SafetyStatus is
published on a wall-clock timer with an advancing sequence. Bounds are behavioural and generous.
"""
import math
import time

import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from swingboard_common import names, qos
from swingboard_dynamics import Linkage, LinkageDynamics, Plant, default_config
from swingboard_msgs.msg import (BoardState, ControllerState, LoadEstimate, SafetyStatus, TherapySetpoint,
                                 TorqueCommand)
from swingboard_msgs.srv import Command

from swingboard_controller.controller_node import ControllerNode

pytestmark = pytest.mark.node

AMPLITUDE = math.radians(15.0)
PERIOD = 6.0
DT = 0.001
LIVENESS = 120.0     # s of wall time for ~1 s of lockstep plant time on a very loaded host


def head_board_motion(t):
    """Board angle, velocity, acceleration of a smooth head-like swing (+-15 deg, 6 s period)."""
    w = 2.0 * math.pi / PERIOD
    return (AMPLITUDE * math.sin(w * t), AMPLITUDE * w * math.cos(w * t),
            -AMPLITUDE * w * w * math.sin(w * t))


class BedSimulator(Node):
    """Plant + setpoint + safety heartbeat on the graph (see the module docstring)."""

    def __init__(self, context=None, **kwargs):
        super().__init__("bed_simulator", context=context, **kwargs)
        config = default_config()
        self.linkage = Linkage(config)
        self.dynamics = LinkageDynamics(config, linkage=self.linkage)
        q0 = self.linkage.crank_angle_for_board_angle(0.0, "forward")
        self.plant = Plant(self.dynamics, q0, 0.0)
        self.plant_time = 0.0
        self.applied = 0.0
        self.external_torque = 0.0
        self.safety_level = SafetyStatus.LEVEL_OK
        self.safety_sequence_advances = True
        self.publish_board_state = True
        self.publish_setpoint = True
        self.command = None                 # (torque, received monotonic)
        self.commands = []                  # (monotonic, TorqueCommand)
        self.states = []                    # ControllerState
        self.estimates = []
        self.events = []
        self.errors = []                    # (plant time, board angle error rad)
        self._sequence = 0
        self._waiting = False
        self._published_at = -math.inf
        self._board_pub = self.create_publisher(BoardState, names.BOARD_STATE, qos.CONTROL)
        self._setpoint_pub = self.create_publisher(TherapySetpoint, names.SETPOINT, qos.CONTROL)
        self._safety_pub = self.create_publisher(SafetyStatus, names.SAFETY_STATUS, qos.STATUS)
        self.create_subscription(TorqueCommand, names.TORQUE_COMMAND, self._on_command, qos.CONTROL)
        self.create_subscription(ControllerState, names.CONTROLLER_STATE, self.states.append, qos.CONTROL)
        self.create_subscription(LoadEstimate, names.LOAD_ESTIMATE, self.estimates.append, qos.LATCHED)
        self.create_subscription(String, names.EVENTS, lambda m: self.events.append(m.data), qos.STATUS)
        self.create_timer(0.01, self._kick)
        self.create_timer(0.02, self._publish_safety)

    def _on_command(self, msg):
        self.commands.append((time.monotonic(), msg))
        if not self._waiting:
            return                          # a watchdog command between exchanges
        self._waiting = False
        if msg.source == "controller/zero_torque":
            self.applied = 0.0              # torque off: the brake holds the crank
            self.plant.reset(self.plant.crank_angle, 0.0)
        else:
            self.applied = msg.torque
            self.plant.step(self.applied, DT, self.external_torque)
            self.plant_time += DT
            b = head_board_motion(self.plant_time)[0]
            self.errors.append((self.plant_time, self.linkage.board_angle(self.plant.crank_angle) - b))
        self._publish_state()

    def _kick(self):
        if time.monotonic() - self._published_at > 0.02:
            self._publish_state()

    def _publish_safety(self):
        if self.safety_sequence_advances:
            self._sequence += 1
        msg = SafetyStatus(level=self.safety_level, sequence=self._sequence)
        msg.header.stamp = self.get_clock().now().to_msg()
        self._safety_pub.publish(msg)

    def reference(self, t):
        b, bd, bdd = head_board_motion(t)
        return (b, bd) + self.linkage.crank_motion_for_board_motion(b, bd, bdd, "forward")

    def _publish_state(self):
        self._published_at = time.monotonic()
        b, bd, q, qd, qdd = self.reference(self.plant_time)
        stamp = self.get_clock().now().to_msg()
        setpoint = TherapySetpoint(crank_angle=q, crank_velocity=qd, crank_acceleration=qdd,
                                   board_angle=b, board_velocity=bd, profile="head")
        setpoint.header.stamp = stamp
        if self.publish_setpoint:
            self._setpoint_pub.publish(setpoint)
        if not self.publish_board_state:
            return
        state = BoardState(crank_angle=self.plant.crank_angle, crank_velocity=self.plant.crank_velocity,
                           crank_acceleration=self.plant.crank_acceleration,
                           board_angle=self.linkage.board_angle(self.plant.crank_angle),
                           measured_torque=self.applied, commanded_torque=self.applied,
                           drive_state=BoardState.DRIVE_OPERATION_ENABLED, simulated=True)
        state.header.stamp = stamp
        self._waiting = True
        self._board_pub.publish(state)


# Timeouts for a shared, loaded 2-core machine (the shipped defaults are 20/50/100 ms): the tests
# check what happens when inputs stop or go bad, not how fast this host schedules Python.
LOADED_MACHINE = [Parameter("max_state_age", value=0.25), Parameter("setpoint_timeout", value=0.25),
                  Parameter("safety_timeout", value=0.5)]


@pytest.fixture
def bed(ros_nodes):
    controller = ros_nodes.node(ControllerNode, parameter_overrides=LOADED_MACHINE)
    simulator = ros_nodes.node(BedSimulator)
    executor = ros_nodes.executor(controller, simulator)
    return controller, simulator, executor


def test_tracks_a_head_profile_in_closed_loop(bed, spin):
    controller, simulator, executor = bed
    assert spin(executor, lambda: simulator.plant_time > 4.0, 2 * LIVENESS), "closed loop did not run"
    errors = [math.degrees(e) for t, e in simulator.errors if t > 1.0]
    assert len(errors) > 500
    rms = math.sqrt(sum(e * e for e in errors) / len(errors))
    # The in-process bench reaches ~0.001 deg. Here the law's measured time steps are wall-clock
    # ones (up to max_time_step, 3x the plant's 1 ms on a loaded host) and stalls trip the
    # watchdog into re-enables: a behavioural bound, well below the 15 deg swing.
    assert rms < 1.0, f"RMS board angle error {rms:.3f} deg"
    assert max(abs(e) for e in errors) < 3.0
    given = [msg for _, msg in simulator.commands if msg.source == "controller/ff_pid"]
    assert given and all(abs(msg.torque) <= controller._dynamics.crank_torque_limit for msg in given)
    assert any(abs(msg.feedforward_torque) > 1.0 for msg in given)       # gravity is fed forward
    state = simulator.states[-1]
    assert state.mode == "ff_pid" and state.zero_torque_reason == "" and state.gravity_torque != 0.0
    assert spin(executor, lambda: simulator.estimates, 5.0)


def test_zero_torque_when_board_state_goes_stale(bed, spin):
    controller, simulator, executor = bed
    assert spin(executor, lambda: simulator.plant_time > 1.0, LIVENESS)
    simulator.publish_board_state = False
    assert spin(executor, lambda: any("board state stale" in s.zero_torque_reason
                                      for s in simulator.states[-5:]), 10.0)
    commands_at = len(simulator.commands)
    assert spin(executor, lambda: len(simulator.commands) > commands_at + 10, 30.0)   # watchdog keeps on
    assert all(msg.torque == 0.0 and msg.source == "controller/zero_torque"
               for _, msg in simulator.commands[commands_at:])
    assert spin(executor, lambda: any("zero torque: board state stale" in e for e in simulator.events), 5.0)
    # Board state back: torque again, ramped in from the holding torque.
    simulator.publish_board_state = True
    assert spin(executor, lambda: simulator.commands[-1][1].source == "controller/ff_pid", 30.0)


def test_stale_setpoint_holds_the_board_where_it_is(bed, spin):
    controller, simulator, executor = bed
    assert spin(executor, lambda: simulator.plant_time > 1.0, LIVENESS)
    simulator.publish_setpoint = False
    assert spin(executor, lambda: any("holding the board" in e for e in simulator.events), 10.0)
    held_at = simulator.plant.crank_angle
    start = simulator.plant_time
    # Plant time advances only on torque-on answers (a zero-torque one brakes): torque stays on.
    assert spin(executor, lambda: simulator.plant_time > start + 0.5, LIVENESS)
    # Still where it was: the reference moved on by ~7 deg of board angle (~20 deg of crank).
    assert abs(math.degrees(simulator.plant.crank_angle - held_at)) < 2.0


@pytest.mark.parametrize("fault", ["stop", "frozen_sequence"])
def test_zero_torque_on_stop_or_dead_safety_status(bed, spin, fault):
    controller, simulator, executor = bed
    assert spin(executor, lambda: simulator.plant_time > 1.0, LIVENESS)
    if fault == "stop":
        simulator.safety_level = SafetyStatus.LEVEL_STOP
        expected = "safety status STOP"
    else:
        simulator.safety_sequence_advances = False
        expected = "sequence not advancing"
    assert spin(executor, lambda: simulator.states and expected in simulator.states[-1].zero_torque_reason,
                10.0)
    detected, commands_at = len(simulator.states), len(simulator.commands)
    assert spin(executor, lambda: len(simulator.states) > detected + 20, 30.0)
    # From then on no torque, and every state says why (a stall may add "stale" to the cause).
    assert all(msg.torque == 0.0 for _, msg in simulator.commands[commands_at:])
    assert all(s.zero_torque_reason for s in simulator.states[detected:])
    assert expected in simulator.states[-1].zero_torque_reason


def test_parameters_over_the_standard_service_rejected_with_reason(bed, spin, ros_nodes):
    controller, simulator, executor = bed
    client_node = ros_nodes.node("param_client")
    executor.add_node(client_node)
    client = client_node.create_client(SetParameters, f"/{names.CONTROLLER}/set_parameters")
    assert client.wait_for_service(timeout_sec=10.0)

    def set_parameter(name, value):
        if isinstance(value, str):
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
        else:
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        future = client.call_async(SetParameters.Request(
            parameters=[ParameterMsg(name=name, value=parameter_value)]))
        assert spin(executor, future.done, 10.0)
        return future.result().results[0]

    refused = set_parameter("torque_limit", 500.0)
    assert not refused.successful and "exceeds the motor's peak torque" in refused.reason
    refused = set_parameter("mode", "bang_bang")
    assert not refused.successful and "ff_pid" in refused.reason
    assert controller.get_parameter("mode").value == "ff_pid"
    accepted = set_parameter("mode", "pid_only")
    assert accepted.successful
    assert spin(executor, lambda: simulator.states and simulator.states[-1].mode == "pid_only", 5.0)
    assert spin(executor, lambda: any("parameters set: mode=pid_only" in e for e in simulator.events), 5.0)


def test_sustained_resistance_requests_a_load_reversal(bed, spin, ros_nodes):
    controller, simulator, executor = bed
    requests = []
    server_node = ros_nodes.node("fake_generator")

    def on_request(request, response):
        requests.append(request.reason)
        response.success = True
        return response

    server_node.create_service(Command, names.LOAD_REVERSAL, on_request)
    executor.add_node(server_node)
    assert spin(executor, lambda: simulator.plant_time > 1.5, LIVENESS)
    assert requests == []
    simulator.external_torque = -8.0          # the patient holds against the motion
    assert spin(executor, lambda: requests, 10.0), "no load reversal requested"
    assert "patient resistance" in requests[0]
    assert spin(executor, lambda: any("load reversal accepted" in e for e in simulator.events), 5.0)
    assert len(requests) == 1                 # one episode, one request (cooldown)
