"""trajectory_generator node with real rclpy: setpoints, session services, parameters through the
standard SetParameters service, reaction to a STOP SafetyStatus. No rate assertions (shared cores)."""
import math
import pathlib

import pytest
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter

from swingboard_common import names, qos
from swingboard_controller.motion_profile import PHASE_FROZEN, PHASE_IDLE, PHASE_TO_START
from swingboard_controller.trajectory_node import TrajectoryGeneratorNode
from swingboard_msgs.msg import BoardState, SafetyStatus, SessionStatus, TherapySetpoint
from swingboard_msgs.srv import Command

pytestmark = pytest.mark.node
REPO = pathlib.Path(__file__).resolve().parents[3]
FAST = [Parameter("flexion_deg", value=12.0), Parameter("extension_deg", value=12.0),
        Parameter("board_speed_deg_s", value=12.0), Parameter("hold_flexion", value=0.2),
        Parameter("hold_extension", value=0.2), Parameter("stop_time", value=0.3),
        Parameter("cycles", value=0)]


class Bench:
    """The test's side of the graph: board state and safety status in, setpoints and status out."""

    def __init__(self, ros_nodes, parameters=(), cli_args=None):
        self.generator = ros_nodes.node(TrajectoryGeneratorNode, parameter_overrides=list(parameters),
                                        cli_args=cli_args)
        self.node = ros_nodes.node("trajectory_test_bench")
        self.executor = ros_nodes.executor(self.generator, self.node)
        self.setpoints, self.statuses = [], []
        self.node.create_subscription(TherapySetpoint, names.SETPOINT, self.setpoints.append, qos.CONTROL)
        self.node.create_subscription(SessionStatus, names.SESSION_STATUS, self.statuses.append, qos.LATCHED)
        self.board_publisher = self.node.create_publisher(BoardState, names.BOARD_STATE, qos.CONTROL)
        self.safety_publisher = self.node.create_publisher(SafetyStatus, names.SAFETY_STATUS, qos.STATUS)
        self.safety_level = None
        self.sequence = 0
        self.node.create_timer(0.05, self._publish_safety)
        self.clients = {name: self.node.create_client(Command, name) for name in
                        (names.SESSION_START, names.SESSION_PAUSE, names.SESSION_RESUME, names.SESSION_STOP,
                         names.LOAD_REVERSAL)}
        self.set_client = self.node.create_client(SetParameters, f"/{names.TRAJECTORY_GENERATOR}/set_parameters")
        self.get_client = self.node.create_client(GetParameters, f"/{names.TRAJECTORY_GENERATOR}/get_parameters")

    def _publish_safety(self):
        if self.safety_level is not None:
            self.sequence += 1
            message = SafetyStatus(level=self.safety_level, sequence=self.sequence,
                                   stop_category=SafetyStatus.STOP_CATEGORY_NONE)
            self.safety_publisher.publish(message)

    def board(self, crank_angle):
        self.board_publisher.publish(BoardState(crank_angle=crank_angle))

    def spin_until(self, spin, predicate, timeout=30.0):
        return spin(self.executor, predicate, timeout)

    def call(self, spin, client, request, timeout=30.0):
        assert client.wait_for_service(timeout_sec=timeout)
        future = client.call_async(request)
        assert spin(self.executor, future.done, timeout), "no service response"
        return future.result()

    def command(self, spin, name, reason="test"):
        return self.call(spin, self.clients[name], Command.Request(reason=reason))

    def set(self, spin, **values):
        request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                    for k, v in values.items()])
        return self.call(spin, self.set_client, request).results

    def get(self, spin, *parameter_names):
        response = self.call(spin, self.get_client, GetParameters.Request(names=list(parameter_names)))
        return [Parameter.from_parameter_msg(_named(n, v)).value for n, v in zip(parameter_names, response.values)]

    def state(self):
        return self.statuses[-1].state_name if self.statuses else None


def _named(name, value):
    from rcl_interfaces.msg import Parameter as ParameterMessage
    return ParameterMessage(name=name, value=value)


def test_no_setpoint_before_a_board_state_then_ordered_setpoints_hold_it(ros_nodes, spin):
    bench = Bench(ros_nodes, FAST)
    bench.spin_until(spin, lambda: False, timeout=0.5)
    assert bench.setpoints == []                                   # crank position unknown: silence
    bench.board(2.5)
    assert bench.spin_until(spin, lambda: len(bench.setpoints) >= 100)
    stamps = [m.header.stamp.sec * 1e9 + m.header.stamp.nanosec for m in bench.setpoints]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    assert {(m.crank_angle, m.crank_velocity, m.phase) for m in bench.setpoints} == {(2.5, 0.0, PHASE_IDLE)}
    assert bench.setpoints[-1].profile == "head"
    assert bench.spin_until(spin, lambda: bench.state() == "IDLE")


def test_session_services_run_pause_resume_and_stop(ros_nodes, spin):
    bench = Bench(ros_nodes, FAST)
    bench.board(1.5)
    assert bench.spin_until(spin, lambda: bench.setpoints)
    refused = bench.command(spin, names.SESSION_START)
    assert not refused.success and "safety" in refused.message      # no SafetyStatus yet
    bench.safety_level = SafetyStatus.LEVEL_OK
    assert bench.spin_until(spin, lambda: bench.generator.session.safety_ok)
    started = bench.command(spin, names.SESSION_START, "therapist")
    assert started.success, started.message
    count = len(bench.setpoints)
    assert bench.spin_until(spin, lambda: bench.state() == "WARMUP")
    assert bench.spin_until(spin, lambda: len(bench.setpoints) > count + 200)
    moving = [m for m in bench.setpoints[count:] if m.phase != PHASE_IDLE]
    assert moving[0].crank_angle == pytest.approx(1.5, abs=0.015) and moving[0].phase == PHASE_TO_START
    # a smooth move, no jump: between two received setpoints (the subscriber may miss some, the
    # host may stall) the reference moves no further than its top speed allows in the stamp gap
    top_speed = max(abs(m.crank_velocity) for m in moving)
    for a, b in zip(moving, moving[1:]):
        gap = (b.header.stamp.sec - a.header.stamp.sec) + (b.header.stamp.nanosec - a.header.stamp.nanosec) * 1e-9
        assert abs(b.crank_angle - a.crank_angle) <= top_speed * (gap + 2e-3)   # stamp jitter
    assert not bench.command(spin, names.SESSION_START).success     # already running
    assert bench.command(spin, names.SESSION_PAUSE).success
    assert bench.spin_until(spin, lambda: bench.state() == "PAUSED")
    paused_at = bench.setpoints[-1].crank_angle
    bench.spin_until(spin, lambda: False, timeout=0.3)
    assert bench.setpoints[-1].crank_angle == paused_at and bench.setpoints[-1].crank_velocity == 0.0
    assert bench.command(spin, names.SESSION_RESUME).success
    assert bench.spin_until(spin, lambda: bench.state() in ("WARMUP", "RUNNING"))
    reversal = bench.command(spin, names.LOAD_REVERSAL, "resistance")
    assert reversal.success, reversal.message
    assert bench.spin_until(spin, lambda: "load reversal" in bench.statuses[-1].last_event)
    assert bench.command(spin, names.SESSION_STOP).success
    assert bench.spin_until(spin, lambda: bench.state() == "RETURNING")
    assert bench.spin_until(spin, lambda: bench.state() == "IDLE", timeout=30.0)
    assert bench.setpoints[-1].board_angle == pytest.approx(0.0, abs=1e-6)   # rest_deg 0


def test_parameters_through_set_parameters_accept_or_reject_with_the_reason(ros_nodes, spin):
    bench = Bench(ros_nodes, FAST)
    [ok] = bench.set(spin, hold_flexion=3.5)
    assert ok.successful
    [beyond] = bench.set(spin, flexion_deg=30.0)
    assert not beyond.successful and "beyond the mechanism's reach" in beyond.reason
    assert "dead centre at +25.9 deg" in beyond.reason
    [fast] = bench.set(spin, board_speed_deg_s=110.0)
    assert not fast.successful and "board point E" in fast.reason and "exceeds the limit" in fast.reason
    [out_of_range] = bench.set(spin, hold_extension=1000.0)
    assert not out_of_range.successful and "900" in out_of_range.reason          # the descriptor's range
    [read_only] = bench.set(spin, envelope_flexion_deg=10.0)
    assert not read_only.successful and "read-only" in read_only.reason
    [choice] = bench.set(spin, speed_mode="fastest")
    assert not choice.successful and "board_speed, cycle_period" in choice.reason
    assert bench.get(spin, "hold_flexion", "flexion_deg", "board_speed_deg_s") == [3.5, 12.0, 12.0]
    assert bench.generator.session.settings.flexion_deg == 12.0                   # motion unchanged


def test_session_fixed_parameters_are_refused_while_a_session_runs(ros_nodes, spin):
    bench = Bench(ros_nodes, FAST)
    bench.safety_level = SafetyStatus.LEVEL_OK
    bench.board(1.5)
    assert bench.spin_until(spin, lambda: bench.generator.session.safety_ok and bench.setpoints)
    assert bench.command(spin, names.SESSION_START).success
    [cycles] = bench.set(spin, cycles=5)
    assert not cycles.successful and "cycles cannot change while a session is" in cycles.reason
    [profile] = bench.set(spin, profile="arm")
    assert not profile.successful and "profile cannot change while a session is" in profile.reason
    [live] = bench.set(spin, flexion_deg=14.0)
    assert live.successful                                          # range: ramps in over the cycles
    assert bench.get(spin, "cycles", "profile", "flexion_deg") == [0, "head", 14.0]


def test_profile_and_preset_load_their_settings_while_idle(ros_nodes, spin):
    bench = Bench(ros_nodes, FAST + [Parameter("presets_directory", value=str(REPO / "config" / "presets"))])
    [arm] = bench.set(spin, profile="arm")
    assert arm.successful, arm.reason
    assert bench.spin_until(spin, lambda: bench.generator.get_parameter("flexion_deg").value == 22.0)
    assert bench.get(spin, "profile", "flexion_deg", "extension_deg", "board_speed_deg_s") == ["arm", 22.0, 22.0, 3.0]
    [preset] = bench.set(spin, preset="head_gentle")
    assert preset.successful, preset.reason
    assert bench.spin_until(spin, lambda: bench.generator.get_parameter("hold_flexion").value == 5.0)
    assert bench.get(spin, "profile", "flexion_deg", "cycles") == ["head", 12.0, 8]
    [missing] = bench.set(spin, preset="no_such_preset")
    assert not missing.successful and "cannot read preset" in missing.reason


def test_safety_stop_freezes_the_reference_at_the_measured_position(ros_nodes, spin):
    bench = Bench(ros_nodes, FAST)
    bench.safety_level = SafetyStatus.LEVEL_OK
    bench.board(1.5)
    assert bench.spin_until(spin, lambda: bench.generator.session.safety_ok and bench.setpoints)
    assert bench.command(spin, names.SESSION_START).success
    bench.spin_until(spin, lambda: False, timeout=1.0)
    bench.board(1.61)                                               # where the board really is
    assert bench.spin_until(spin, lambda: bench.generator.session.measured_crank_angle == 1.61)
    bench.safety_level = SafetyStatus.LEVEL_STOP
    assert bench.spin_until(spin, lambda: bench.state() == "FAULTED")
    assert bench.spin_until(spin, lambda: bench.setpoints[-1].phase == PHASE_FROZEN)
    frozen = bench.setpoints[-1]
    assert (frozen.crank_angle, frozen.crank_velocity, frozen.crank_acceleration) == (1.61, 0.0, 0.0)
    assert "FAULTED" in bench.statuses[-1].last_event
    bench.board(1.58)                                               # the Category 1 ramp ends here
    assert bench.spin_until(spin, lambda: bench.setpoints[-1].crank_angle == 1.58)
    refused = bench.command(spin, names.SESSION_START)
    assert not refused.success and "safety" in refused.message
    bench.safety_level = SafetyStatus.LEVEL_OK                      # the monitor was reset
    assert bench.spin_until(spin, lambda: bench.generator.session.safety_ok)
    bench.spin_until(spin, lambda: False, timeout=0.2)
    assert bench.setpoints[-1].crank_angle == 1.58                  # nothing moves by itself
    count = len(bench.setpoints)
    restarted = bench.command(spin, names.SESSION_START, "after reset")
    assert restarted.success, restarted.message
    assert bench.spin_until(spin, lambda: len(bench.setpoints) > count + 5)
    first = next(m for m in bench.setpoints[count:] if m.phase == PHASE_TO_START)
    # from where the board is (a KEEP_LAST subscriber may miss the very first few setpoints)
    assert first.crank_angle == pytest.approx(1.58, abs=0.015)


def test_lost_safety_heartbeat_faults_a_running_session(ros_nodes, spin):
    bench = Bench(ros_nodes, FAST + [Parameter("safety_timeout", value=0.2)])
    bench.safety_level = SafetyStatus.LEVEL_OK
    bench.board(1.5)
    assert bench.spin_until(spin, lambda: bench.generator.session.safety_ok and bench.setpoints)
    assert bench.command(spin, names.SESSION_START).success
    bench.safety_level = None                                       # the monitor died
    assert bench.spin_until(spin, lambda: bench.state() == "FAULTED")
    assert "stale" in bench.statuses[-1].last_event


def test_params_file_is_loaded(ros_nodes, spin):
    bench = Bench(ros_nodes, cli_args=["--ros-args", "--params-file",
                                       str(REPO / "config" / "trajectory_generator.yaml")])
    assert bench.get(spin, "flexion_deg", "extension_deg", "range_limit_policy") == [20.0, 22.0, "reject"]
    assert bench.generator.session.check_settings(bench.generator.session.settings) == ""
