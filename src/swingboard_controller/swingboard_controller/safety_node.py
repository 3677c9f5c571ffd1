"""``safety_monitor`` node: a thin rclpy shell around :class:`~swingboard_controller.safety_monitor.SafetyMonitor`.

Subscribes the board state, setpoint, torque command (each evaluated on arrival), the patient's
hand switch and the session status; serves the emergency stop and the reset; publishes
``SafetyStatus`` at ``publish_rate`` (the heartbeat) and at once whenever the level, stop category
or latch changes, ``/diagnostics`` (one status per check) and ``/swingboard/events``.
Parameters: docs/safety.md and config/safety_monitor.yaml.

The three host-rate inputs are taken by an intake thread, which waits on their subscriptions and wakes
on every arrival (at the latest after ``intake_period``), taking all queued messages in order:
rclpy's executor costs about twice as much CPU per message, and polling (it took every 0.5 ms
before) cost a wake-up 2000 times a second whatever the rate. Their subscriptions are
this node's own (``ros2 node info /safety_monitor`` lists them) in a
:class:`~swingboard_common.intake.TakenByThread` callback group, which no executor runs.
Everything else runs in the executor; one lock serialises both threads' use of the monitor.

Simulated time (``use_sim_time``, the simulated bed's lockstep): the monitor answers every
BoardState with the SafetyStatus stamped at its instant, having judged, in stamp order, every
setpoint and torque command of the steps before (it waits for the ones answering the previous
board state while their publishers are in step), so its verdict is the same in every run. Every
time it judges with is the instant of the message at hand (or the node clock, if later). There is
no status timer then: simulated time only moves with the board state.
"""
from __future__ import annotations

import collections
import threading
import traceback

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from std_msgs.msg import Bool, String

from swingboard_common import names, qos
from swingboard_common.entry import run_node
from swingboard_common.intake import TakenByThread, taken_by_thread, wait_for_messages
from swingboard_common.parameters import ParameterSpec, declare_parameters, validate_parameters
from swingboard_common.safety_auth import SafetyKeyError, StatusAuthenticator, key_from_parameter, sign_safety
from swingboard_common.simtime import stamp_ns, to_stamp, uses_sim_time
from swingboard_controller.priority import raise_process_priority
from swingboard_controller.safety_checks import LEVEL_OK, LEVEL_STOP, LEVEL_WARN
from swingboard_controller.safety_monitor import (LIMIT_DEFINITIONS, LIMITS_BY_NAME, BoardSample, SafetyLimits,
                                                  SafetyMonitor, SetpointSample, TorqueSample,
                                                  validate_hard_limits)
from swingboard_msgs.msg import (BoardState, Fault, SafetyStatus, SessionStatus, TherapySetpoint,
                                 TorqueCommand)
from swingboard_msgs.srv import Command

BASE_SPECS = (
    ParameterSpec("publish_rate", 100.0, "Hz, rate of SafetyStatus (the heartbeat)", 10.0, 1000.0,
                  read_only=True),
    ParameterSpec("diagnostics_rate", 1.0, "Hz, rate of the /diagnostics array", 0.1, 10.0, read_only=True),
    ParameterSpec("intake_period", 0.05, "s, the longest the intake thread waits for a board state, setpoint "
                  "or torque command before it looks whether the node is shutting down (it wakes on every "
                  "arrival and takes all queued messages)", 0.001, 0.5, read_only=True),
    ParameterSpec("linkage_config", "", "path to the linkage design YAML; empty = swingboard_dynamics "
                  "default_config()", read_only=True),
    ParameterSpec("patient_load_mass", -1.0, "kg, patient load at the board for the interaction torque model; "
                  "-1 = the linkage design's load", -1.0, 50.0, read_only=True),
    ParameterSpec("safety_key_file", "", "path of the bed's safety key (swingboard-session creates it, "
                  "mode 0600): SafetyStatus is signed with it and only SessionStatus authenticated with "
                  "it is taken; empty = authentication off (development only)", read_only=True),
    ParameterSpec("realtime_priority", 45, "SCHED_FIFO priority (1-99) the monitor process asks for, above the "
                  "driver's realtime_priority (40), so the "
                  "control nodes cannot starve it; 0 = do not ask (swingboard_controller.priority)", 0, 99,
                  read_only=True),
    ParameterSpec("priority_nice", -10, "nice value asked for when SCHED_FIFO is refused or not asked for; "
                  "0 = none", -20, 0, read_only=True),
    ParameterSpec("patient_load_distance", 0.40, "m, patient load centre of mass from D along the rocker "
                  "(used when patient_load_mass >= 0)", 0.0, 2.0, read_only=True),
)
FUTURE_NS = 1_000_000_000   # lockstep: an input stamped this far beyond the board state is judged at once
_DIAGNOSTIC_LEVEL = {LEVEL_OK: DiagnosticStatus.OK, LEVEL_WARN: DiagnosticStatus.WARN,
                     LEVEL_STOP: DiagnosticStatus.ERROR}


def hard_limit_specs() -> list[ParameterSpec]:
    """Read-only hard ceilings (config), one per settable limit."""
    return [ParameterSpec(f"hard_{d.name}", d.hard, f"{d.unit}, hard ceiling of {d.name} (read-only; "
                          "may lower, never raise, the shipped ceiling)", d.minimum, d.hard, read_only=True)
            for d in LIMIT_DEFINITIONS]


def limit_specs(hard_limits: dict[str, float]) -> list[ParameterSpec]:
    """The settable limits, each ranged [minimum, its hard ceiling]."""
    return [ParameterSpec(d.name, min(d.default, hard_limits[d.name]), f"{d.unit}, {d.description}; "
                          "narrowing applies at once, widening is refused while a session runs",
                          d.minimum, hard_limits[d.name]) for d in LIMIT_DEFINITIONS]


def _seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def board_sample(message: BoardState, received: float | None = None) -> BoardSample:
    position, velocity, acceleration = (message.board_point_position, message.board_point_velocity,
                                        message.board_point_acceleration)
    return BoardSample(
        stamp=_seconds(message.header.stamp), crank_angle=message.crank_angle,
        crank_velocity=message.crank_velocity, crank_acceleration=message.crank_acceleration,
        measured_torque=message.measured_torque, commanded_torque=message.commanded_torque,
        fault_flags=message.fault_flags, drive_state=message.drive_state, last_emcy_code=message.last_emcy_code,
        other_fields={"rocker_angle": message.rocker_angle, "rocker_velocity": message.rocker_velocity,
                      "board_angle": message.board_angle, "board_point_position.x": position.x,
                      "board_point_position.y": position.y, "board_point_velocity.x": velocity.x,
                      "board_point_velocity.y": velocity.y, "board_point_acceleration.x": acceleration.x,
                      "board_point_acceleration.y": acceleration.y}, received=received)


def setpoint_sample(message: TherapySetpoint, received: float | None = None) -> SetpointSample:
    return SetpointSample(stamp=_seconds(message.header.stamp), crank_angle=message.crank_angle,
                          crank_velocity=message.crank_velocity, crank_acceleration=message.crank_acceleration,
                          board_angle=message.board_angle, board_velocity=message.board_velocity,
                          received=received)


def torque_sample(message: TorqueCommand, received: float | None = None) -> TorqueSample:
    return TorqueSample(stamp=_seconds(message.header.stamp), torque=message.torque,
                        feedforward_torque=message.feedforward_torque, feedback_torque=message.feedback_torque,
                        received=received)


class SafetyMonitorNode(Node):
    """The safety monitor on the graph (see the module docstring)."""

    def __init__(self, context=None, clock=None, raise_priority=False, **kwargs):
        super().__init__(names.SAFETY_MONITOR, context=context, **kwargs)
        # Every time is the node clock's (simulated time with use_sim_time); tests may inject one.
        self._clock_now = clock or (lambda: self.get_clock().now().nanoseconds * 1e-9)
        self._lockstep = uses_sim_time(self)
        self._instant_ns = 0                  # lockstep: the instant of the message being judged
        self._queued = {name: collections.deque() for name in ("board", "setpoint", "torque")}
        self._answer_ns = {"setpoint": -1, "torque": -1}
        self._in_step = {"setpoint": True, "torque": True}
        self._previous_board_ns = -1
        base = declare_parameters(self, BASE_SPECS)
        try:
            self._key = key_from_parameter(base["safety_key_file"])
        except SafetyKeyError as error:
            raise ValueError(str(error)) from None
        self._session_auth = StatusAuthenticator(self._key)
        hard = declare_parameters(self, hard_limit_specs())
        hard_limits = validate_hard_limits({name[len("hard_"):]: value for name, value in hard.items()})
        values = declare_parameters(self, limit_specs(hard_limits))
        self._specs = {spec.name: spec for spec in (*BASE_SPECS, *hard_limit_specs(), *limit_specs(hard_limits))}
        limits = SafetyLimits.defaults().replaced(values, hard_limits)
        self.monitor = SafetyMonitor(limits, *self._model(base), hard_limits=hard_limits,
                                     stall_threshold=3.0 / base["publish_rate"])
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._status_publisher = self.create_publisher(SafetyStatus, names.SAFETY_STATUS, qos.STATUS)
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, 10)
        self._events_publisher = self.create_publisher(String, names.EVENTS, qos.STATUS)
        self._sequence = 0
        self._published = None  # (level, category, latched) last published
        self._lock = threading.RLock()

        # Before the intake thread exists (it inherits the policy) and before any input is judged.
        self.priority = None
        if raise_priority:   # the monitor's own process only (never a test process hosting the node)
            self.priority = raise_process_priority(base["realtime_priority"], base["priority_nice"])
            (self.get_logger().info if self.priority.above_normal else self.get_logger().warning)(
                self.priority.text)
            self._events_publisher.publish(String(data=f"{names.SAFETY_MONITOR}: {self.priority.text}"))
        # The 1 kHz inputs: no executor runs them; the intake thread takes their messages.
        intake = TakenByThread()
        self._inputs = [(self.create_subscription(kind, topic, taken_by_thread, qos.CONTROL,
                                                  callback_group=intake),
                         handler) for kind, topic, handler in (
            (BoardState, names.BOARD_STATE, self._on_board_state),
            (TherapySetpoint, names.SETPOINT, self._on_setpoint),
            (TorqueCommand, names.TORQUE_COMMAND, self._on_torque_command))]
        self._input_names = {id(subscription): name for (subscription, _), name in
                             zip(self._inputs, ("board", "setpoint", "torque"))}
        self.create_subscription(Bool, names.HAND_SWITCH, self._on_hand_switch, qos.STATUS)
        self.create_subscription(SessionStatus, names.SESSION_STATUS, self._on_session_status, qos.LATCHED)
        self.create_service(Command, names.EMERGENCY_STOP, self._on_emergency_stop)
        self.create_service(Command, names.SAFETY_RESET, self._on_reset)
        if not self._lockstep:
            self.create_timer(1.0 / base["publish_rate"], self._on_status_timer)
        self.create_timer(1.0 / base["diagnostics_rate"], self._on_diagnostics_timer)
        self._guarded("start-up", lambda now: self.monitor.evaluate(now), always_publish=True)
        self._stop_intake = threading.Event()
        self._intake_thread = threading.Thread(target=self._take_loop, args=(base["intake_period"],),
                                               name="safety-intake", daemon=True)
        self._intake_thread.start()

    def destroy_node(self):
        self._stop_intake.set()
        if self._intake_thread.is_alive():
            self._intake_thread.join(timeout=2.0)
        super().destroy_node()

    def _take_loop(self, period: float) -> None:
        """Intake thread: wait until an input message arrives (or ``period`` s pass), then evaluate
        every queued input message in arrival order per topic."""
        subscriptions = [subscription for subscription, _ in self._inputs]
        while not self._stop_intake.is_set():
            try:
                wait_for_messages(self.context, subscriptions, period)
                for subscription, handler in self._inputs:
                    while (taken := subscription.handle.take_message(subscription.msg_type, False)) is not None:
                        if self._lockstep:
                            self._queue(self._input_names[id(subscription)], taken[0])
                        else:
                            handler(taken[0])
                if self._lockstep:
                    self._judge_steps()
            except Exception as error:  # shutting down (context gone), or a take failed
                if self._stop_intake.is_set() or not self.context.ok():
                    return
                with self._lock:
                    self.monitor.internal_error(f"taking input messages failed: {error}", self._now())

    # ------------------------------------------------------------- lockstep
    def _now(self) -> float:
        """The time the monitor judges at: in lockstep the instant of the newest input judged (the
        node clock runs ahead of the judging by a step at times, which would make the verdict
        depend on arrival order), unless the node clock is ahead by more than the monitor's stall
        threshold: then simulated time went on without the monitor (stopped, or out of step) and
        it judges at the present, so that it sees the gap (901 monitor_not_run)."""
        if not self._lockstep:
            return self._clock_now()
        return self._judged_ns() * 1e-9

    def _judged_ns(self) -> int:
        """Lockstep: the instant judged (see :meth:`_now`), integer ns."""
        clock_ns = self.get_clock().now().nanoseconds
        late = clock_ns - self._instant_ns > self.monitor.stall_threshold * 1e9
        return clock_ns if late else self._instant_ns

    def _queue(self, name: str, message) -> None:
        self._queued[name].append(message)
        if name != "board":
            stamp = stamp_ns(message.header.stamp)
            self._answer_ns[name] = max(self._answer_ns[name], stamp)
            if stamp >= self._previous_board_ns:
                self._in_step[name] = True

    def _judge_steps(self) -> None:
        """Judge the queued inputs in stamp order; answer each board state with a status."""
        boards = self._queued["board"]
        while boards:
            board_ns = stamp_ns(boards[0].header.stamp)
            waiting = [name for name, in_step in self._in_step.items()
                       if in_step and self._previous_board_ns >= 0 and self._answer_ns[name] < self._previous_board_ns]
            if waiting:
                if len(boards) == 1:
                    return                       # the previous step's answers are still to come
                for name in waiting:             # the driver went on without them (its stall limit)
                    self._in_step[name] = False
            # Before the board state: what was stamped before it, and what claims a time far
            # beyond it (judged at once: its stamp is implausible, it belongs to no step).
            earlier = sorted(((stamp_ns(m.header.stamp), order, m) for order, name in enumerate(("setpoint", "torque"))
                              for m in self._queued[name]
                              if not 0 <= stamp_ns(m.header.stamp) - board_ns <= FUTURE_NS),
                             key=lambda item: (item[0], item[1]))
            for stamp, order, message in earlier:
                self._queued[("setpoint", "torque")[order]].remove(message)
                self._instant_ns = max(self._instant_ns, min(stamp, board_ns))
                (self._on_setpoint if order == 0 else self._on_torque_command)(message)
            message = boards.popleft()
            self._instant_ns = max(self._instant_ns, board_ns)
            self._guarded("board state",
                          lambda now: self.monitor.board_state(board_sample(message, self._stamp_now()), now),
                          always_publish=True)
            self._previous_board_ns = board_ns

    @staticmethod
    def _model(base):
        from swingboard_dynamics import Linkage, LinkageDynamics, PatientLoad, default_config, load_config

        config = load_config(base["linkage_config"]) if base["linkage_config"] else default_config()
        linkage = Linkage(config)
        if base["patient_load_mass"] < 0.0:
            return linkage, LinkageDynamics(config, linkage=linkage)
        load = PatientLoad(mass=base["patient_load_mass"], distance=base["patient_load_distance"])
        return linkage, LinkageDynamics(config, load=load, linkage=linkage)

    # ------------------------------------------------------------- callbacks
    def _on_board_state(self, message: BoardState) -> None:
        self._guarded("board state",
                      lambda now: self.monitor.board_state(board_sample(message, self._stamp_now()), now))

    def _on_setpoint(self, message: TherapySetpoint) -> None:
        self._guarded("setpoint",
                      lambda now: self.monitor.setpoint(setpoint_sample(message, self._stamp_now()), now))

    def _on_torque_command(self, message: TorqueCommand) -> None:
        self._guarded("torque command",
                      lambda now: self.monitor.torque_command(torque_sample(message, self._stamp_now()), now))

    def _on_hand_switch(self, message: Bool) -> None:
        self._guarded("hand switch", lambda now: self.monitor.hand_switch(bool(message.data), now))

    def _on_session_status(self, message: SessionStatus) -> None:
        if not self._session_auth.accept_session(message):   # forged or replayed: it unlocks nothing
            if self._session_auth.rejected == 1:
                self._events_publisher.publish(String(data="safety_monitor: a SessionStatus that is not "
                                                           "authentic was ignored (reported once)"))
            return
        self._guarded("session status", lambda now: self.monitor.session(message.state, now, message.state_name))

    def _on_emergency_stop(self, request: Command.Request, response: Command.Response) -> Command.Response:
        self._guarded("emergency stop", lambda now: self.monitor.emergency_stop(request.reason, now))
        response.success, response.message = True, "STOP Category 1 latched"
        return response

    def _on_reset(self, request: Command.Request, response: Command.Response) -> Command.Response:
        outcome = {}
        self._guarded("reset", lambda now: outcome.update(result=self.monitor.reset(request.reason, now)),
                      always_publish=True)
        response.success, response.message = outcome.get("result", (False, "reset failed: internal error"))
        return response

    def _on_status_timer(self) -> None:
        self._guarded("status timer", lambda now: self.monitor.evaluate(now), always_publish=True)

    def _stamp_now(self) -> float:
        """The receipt time an input is judged against (the time base of the inputs' header
        stamps), s: the node's ROS clock, or in lockstep the instant judged (the same in every run)."""
        return self._now() if self._lockstep else self.get_clock().now().nanoseconds * 1e-9

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        checked = validate_parameters(self._specs, parameters)
        if not checked.successful:
            return checked
        changes = {p.name: p.value for p in parameters if p.name in LIMITS_BY_NAME}
        if not changes:
            return SetParametersResult(successful=True)
        with self._lock:
            successful, message = self.monitor.update_limits(changes)
            self._flush_events()
        return SetParametersResult(successful=successful, reason="" if successful else message)

    # --------------------------------------------------------------- outputs
    def _guarded(self, what: str, action, always_publish: bool = False) -> None:
        """Run ``action(now)`` under the lock; any exception latches an internal-error STOP (Category 0)."""
        with self._lock:
            now = self._now()
            try:
                action(now)
            except Exception as error:  # the monitor must never die silently on bad input
                self.get_logger().error(f"evaluating {what} failed: {traceback.format_exc()}")
                self.monitor.internal_error(f"evaluating {what} failed: {type(error).__name__}: {error}", now)
            verdict = self.monitor.verdict
            if always_publish or (verdict.level, verdict.stop_category, verdict.latched) != self._published:
                self._publish_status()
            self._flush_events()

    def _publish_status(self) -> None:
        verdict = self.monitor.verdict
        now = self._now()
        now_ns = self.get_clock().now().nanoseconds
        if self._lockstep:
            now_ns = self._judged_ns()                  # the instant judged: the step this answers
            now = now_ns * 1e-9
        message = SafetyStatus(level=verdict.level, stop_category=verdict.stop_category, latched=verdict.latched)
        to_stamp(message.header.stamp, now_ns)
        # no spatial data: no frame (docs/architecture.md, "Frames")
        for active in verdict.faults:
            since = now_ns - int(max(0.0, now - active.since) * 1e9)
            fault = Fault(code=active.fault.code, name=active.fault.name, text=active.text, level=active.level,
                          stop_category=active.fault.category)
            fault.since.sec, fault.since.nanosec = divmod(max(0, since), 1_000_000_000)
            message.active_faults.append(fault)
        self._sequence += 1
        message.sequence = self._sequence
        sign_safety(self._key, message)
        self._status_publisher.publish(message)
        self._published = (verdict.level, verdict.stop_category, verdict.latched)

    def _flush_events(self) -> None:
        for text in self.monitor.drain_events():
            if "STOP" in text or "refused" in text:
                self.get_logger().warning(text)
            else:
                self.get_logger().info(text)
            self._events_publisher.publish(String(data=f"{names.SAFETY_MONITOR}: {text}"))

    def _on_diagnostics_timer(self) -> None:
        with self._lock:
            array = self._diagnostics()
        self._diagnostics_publisher.publish(array)

    def _diagnostics(self) -> DiagnosticArray:
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        verdict = self.monitor.verdict
        summary = DiagnosticStatus(name=f"{names.SAFETY_MONITOR}: verdict", hardware_id="swingboard",
                                   level=_DIAGNOSTIC_LEVEL[verdict.level], message=verdict.describe()[:500])
        summary.values = [KeyValue(key="sequence", value=str(self._sequence)),
                          KeyValue(key="latched", value=str(verdict.latched)),
                          KeyValue(key="armed", value=str(self.monitor.armed)),
                          KeyValue(key="priority", value=self.priority.text if self.priority else "not raised "
                                   "(node not in its own process)")]
        array.status.append(summary)
        for fault, result, latched in self.monitor.reports():
            level = LEVEL_STOP if latched else result.level
            status = DiagnosticStatus(name=f"{names.SAFETY_MONITOR}: {fault.name}", hardware_id="swingboard",
                                      level=_DIAGNOSTIC_LEVEL[level],
                                      message=result.text + (" (latched)" if latched else ""))
            status.values = [KeyValue(key="code", value=str(fault.code)),
                             KeyValue(key="stop_category", value=str(fault.category)),
                             KeyValue(key="value", value=f"{result.value:.6g}"),
                             KeyValue(key="limit", value=f"{result.limit:.6g}"),
                             KeyValue(key="latched", value=str(latched))]
            array.status.append(status)
        return array


def main(args=None) -> int:
    return run_node(lambda: SafetyMonitorNode(raise_priority=True), args=args, lean=True)


if __name__ == "__main__":
    raise SystemExit(main())
