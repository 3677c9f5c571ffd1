"""``trajectory_generator`` node: a thin rclpy shell around :class:`~swingboard_controller.session.Session`.

Publishes ``TherapySetpoint`` on its own timer at ``control_rate`` (sampling the session at the
node clock's present time: a late tick samples where the profile is now, it never jumps or
bursts); on simulated time (``use_sim_time``, the lockstep of the simulated bed) it answers every
BoardState with the setpoint sampled at that board state's instant instead, ``SessionStatus`` at ``status_rate`` (transient-local) and at once after a command,
``/swingboard/events`` and ``/diagnostics``. Subscribes ``BoardState`` (the measured, unwrapped
crank angle: nothing is published before the first one) and ``SafetyStatus`` (STOP, or no fresh
status within ``safety_timeout``, freezes the reference at the measured position). Serves the
session services (swingboard_msgs/srv/Command). Every therapy setting is a parameter; changes go
through :meth:`Session.update_settings` and are refused with its reason. See docs/trajectory.md.
"""
from __future__ import annotations

import collections
import os
import pathlib
import time
import traceback

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from swingboard_common import names, qos
from swingboard_common.entry import run_node
from swingboard_common.intake import TakenByThread, taken_by_thread
from swingboard_common.parameters import ParameterSpec, declare_parameters, validate_parameters
from swingboard_common.safety_auth import SafetyKeyError, StatusAuthenticator, key_from_parameter, sign_session
from swingboard_common.simtime import stamp_ns, take_queued, to_stamp, uses_sim_time
from swingboard_controller import session as sm
from swingboard_controller.therapy_profiles import (PROFILES, READ_ONLY, SETTINGS, PresetError,
                                                    TherapySettings, for_profile, load_preset)
from swingboard_msgs.msg import BoardState, SafetyStatus, SessionStatus, TherapySetpoint
from swingboard_msgs.srv import Command

# s of wall clock between two board states beyond which the driver has waited out its lockstep
# stall limit (driver lockstep_stall_limit, 2 s; a step takes milliseconds otherwise).
LOCKSTEP_STALL_HINT = 1.0

NODE_SPECS = (
    ParameterSpec("control_rate", 250.0, "Hz, rate of TherapySetpoint on wall time (the host control rate, = 1 / the "
                  "driver's control_period); on simulated time one per BoardState", 10.0, 2000.0, read_only=True),
    ParameterSpec("status_rate", 10.0, "Hz, rate of SessionStatus", 1.0, 50.0, read_only=True),
    ParameterSpec("linkage_config", "", "path to the linkage design YAML; empty = swingboard_dynamics "
                  "default_config() (= config/linkage.yaml)", read_only=True),
    ParameterSpec("safety_timeout", 0.5, "s, a SafetyStatus older than this counts as STOP", 0.05, 10.0,
                  read_only=True),
    ParameterSpec("require_safety_ok", True, "refuse a session start until a SafetyStatus OK/WARN arrived",
                  read_only=True),
    ParameterSpec("presets_directory", "", "directory of preset YAML files; empty = "
                  "$SWINGBOARD_ROOT/config/presets", read_only=True),
    ParameterSpec("safety_key_file", "", "path of the bed's safety key (swingboard-session creates it, "
                  "mode 0600): SessionStatus is signed with it and only SafetyStatus authenticated with "
                  "it is taken; empty = authentication off (development only)", read_only=True),
    ParameterSpec("start_at", -1.0, "s of the node clock at which a session starts by itself (once; the "
                  "simulated bed's reproducible sessions); < 0 = only the start service starts one", -1.0, 1e6,
                  read_only=True),
    ParameterSpec("preset", "", "load a therapist preset (file name in presets_directory, without .yaml, "
                  "or a path); refused while a session runs; empty = none"),
    ParameterSpec("course_id", "", "patient/course id the user chooses (no personal data): recorded with "
                  "the session, swingboard-report --course groups sessions by it; empty = none", read_only=True),
)


def setting_specs(settings: TherapySettings) -> list[ParameterSpec]:
    """One ParameterSpec per therapy setting, its default taken from ``settings``."""
    specs = []
    for name, info in SETTINGS.items():
        unit = f"{info.unit}, " if info.unit else ""
        specs.append(ParameterSpec(name, getattr(settings, name),
                                   f"{unit}{info.meaning} [change applies: {info.applies}]",
                                   info.minimum, info.maximum, read_only=info.applies == READ_ONLY,
                                   choices=info.choices))
    return specs


class TrajectoryGeneratorNode(Node):
    """The therapy trajectory generator on the graph (see the module docstring)."""

    def __init__(self, context=None, clock=None, **kwargs):
        super().__init__(names.TRAJECTORY_GENERATOR, context=context, **kwargs)
        # Every time is the node clock's (simulated time with use_sim_time); tests may inject one.
        self._now = clock or (lambda: self.get_clock().now().nanoseconds * 1e-9)
        self._lockstep = uses_sim_time(self)
        # Lockstep: safety statuses take effect in stamp order before the board state after them;
        # the status answering the previous board state is waited for while the monitor is in step.
        self._safety_queue = collections.deque()
        self._safety_answer_ns = -1
        self._safety_in_step = True
        self._previous_board_ns = -1
        self._pending_board = None
        self._board_arrival = None                    # monotonic s of the last board state's arrival
        self._base = declare_parameters(self, NODE_SPECS)
        try:
            self._key = key_from_parameter(self._base["safety_key_file"])
        except SafetyKeyError as error:
            raise ValueError(str(error)) from None
        self._safety_auth = StatusAuthenticator(self._key)
        self._status_sequence = 0
        specs = setting_specs(TherapySettings())
        profile = declare_parameters(self, [spec for spec in specs if spec.name == "profile"])["profile"]
        if profile not in PROFILES:
            raise ValueError(f"profile={profile!r} is not one of {', '.join(PROFILES)}")
        values = declare_parameters(self, [spec for spec in setting_specs(for_profile(profile))
                                           if spec.name != "profile"])
        settings = TherapySettings().updated({"profile": profile, **values})
        self.session = sm.Session(self._linkage(self._base["linkage_config"]), settings,
                                  require_safety_ok=self._base["require_safety_ok"])
        problem = self.session.check_settings(settings)
        if problem:
            self.get_logger().warning(f"the configured therapy cannot run (a start will be refused): {problem}")
        self._specs = {spec.name: spec for spec in (*NODE_SPECS, *specs)}
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._setpoint_publisher = self.create_publisher(TherapySetpoint, names.SETPOINT, qos.CONTROL)
        self._status_publisher = self.create_publisher(SessionStatus, names.SESSION_STATUS, qos.LATCHED)
        self._events_publisher = self.create_publisher(String, names.EVENTS, qos.STATUS)
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, 10)
        # On wall time the tick takes the board state and the safety statuses that have arrived
        # (nothing is published between two ticks), instead of an executor round per message: each
        # round costs a few hundred microseconds of CPU here, and they were 350 of 610 a second.
        # In lockstep they arrive as the step's events and run as callbacks.
        wall = not self._lockstep
        intake = {"callback_group": TakenByThread()} if wall else {}
        self._board_subscription = self.create_subscription(
            BoardState, names.BOARD_STATE, taken_by_thread if wall else self._on_board_state, qos.CONTROL_LATEST,
            **intake)
        self._safety_subscription = self.create_subscription(
            SafetyStatus, names.SAFETY_STATUS, taken_by_thread if wall else self._on_safety_status, qos.STATUS,
            **intake)
        for service, command in ((names.SESSION_START, self.session.start),
                                 (names.SESSION_PAUSE, self.session.pause),
                                 (names.SESSION_RESUME, self.session.resume),
                                 (names.SESSION_STOP, self.session.stop),
                                 (names.LOAD_REVERSAL, self.session.load_reversal)):
            self.create_service(Command, service, self._service(service, command))
        self._safety_stamp: float | None = None
        self._ticks = 0
        self._late_ticks = 0
        self._previous_tick: float | None = None
        self._longest_gap = 0.0
        self._sample_time = 0.0
        self._rate_window = (self._now(), 0)
        self._achieved_rate = 0.0
        self._apply_later: list[Parameter] = []
        self._apply_timer = None
        self._control_period = 1.0 / self._base["control_rate"]
        self._started_by_itself = self._base["start_at"] < 0.0
        if not self._lockstep:
            self.create_timer(self._control_period, self._on_control_tick)
        # Lockstep: SessionStatus goes out at the board-state instants that reach its period (its
        # content and stamp the same in every run); on wall time its own timer.
        self._status_period_ns = round(1e9 / self._base["status_rate"])
        self._next_status_ns = 0
        if not self._lockstep:
            self.create_timer(1.0 / self._base["status_rate"], self._publish_status)
        self.create_timer(1.0, self._on_diagnostics_timer)
        self._publish_status()

    @staticmethod
    def _linkage(path: str):
        from swingboard_dynamics import Linkage, default_config, load_config

        return Linkage(load_config(path) if path else default_config())

    # ------------------------------------------------------------- inputs
    def _on_board_state(self, message: BoardState) -> None:
        if not self._lockstep:
            self._guarded("board state", lambda: self.session.observe_board(message.crank_angle))
            return
        arrived, previous_arrival = time.monotonic(), self._board_arrival
        self._board_arrival = arrived
        if self._pending_board is not None:          # the driver went on without the status
            self._safety_in_step = False
            pending, self._pending_board = self._pending_board, None
            self._lockstep_step(pending)
        elif previous_arrival is not None and arrived - previous_arrival > LOCKSTEP_STALL_HINT:
            # The driver waited out its stall limit before this board state: it went on without
            # a participant, most likely the monitor this node waits for. Waiting for that status
            # now would cost the simulation a second stall limit (the wall clock decides only here,
            # in a run that has already lost a participant).
            self._safety_in_step = False
        if (self._safety_in_step and self._previous_board_ns >= 0
                and self._safety_answer_ns < self._previous_board_ns):
            self._pending_board = message
            return
        self._lockstep_step(message)

    def _lockstep_step(self, board: BoardState) -> None:
        """The lockstep: the statuses before this board state, the board state, its setpoint."""
        instant = stamp_ns(board.header.stamp)
        while self._safety_queue and stamp_ns(self._safety_queue[0].header.stamp) < instant:
            self._apply_safety(self._safety_queue.popleft())
        self._guarded("board state", lambda: self.session.observe_board(board.crank_angle))
        self._previous_board_ns = instant
        self._on_control_tick(instant)
        if instant >= self._next_status_ns:
            self._next_status_ns = instant - instant % self._status_period_ns + self._status_period_ns
            self._publish_status()

    def _on_safety_status(self, message: SafetyStatus) -> None:
        if not self._safety_auth.accept_safety(message):  # forged or replayed: not from our monitor
            if self._safety_auth.rejected == 1:
                self._events_publisher.publish(String(data=f"{names.TRAJECTORY_GENERATOR}: a SafetyStatus that "
                                                           "is not authentic was ignored (reported once)"))
            return
        if not self._lockstep:
            self._apply_safety(message)
            return
        stamp = stamp_ns(message.header.stamp)
        self._safety_queue.append(message)
        self._safety_answer_ns = max(self._safety_answer_ns, stamp)
        if stamp >= self._previous_board_ns:
            self._safety_in_step = True
        if self._pending_board is not None and self._safety_answer_ns >= self._previous_board_ns:
            pending, self._pending_board = self._pending_board, None
            self._lockstep_step(pending)

    def _apply_safety(self, message: SafetyStatus) -> None:
        # Its time: the receipt, or in lockstep its stamp (the instant it judged).
        self._safety_stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9 \
            if self._lockstep else self._now()
        stop = message.level == SafetyStatus.LEVEL_STOP
        reason = "; ".join(fault.text or fault.name for fault in message.active_faults) or "STOP"
        self._guarded("safety status", lambda: self.session.observe_safety(stop, f"safety STOP: {reason}"))

    def _service(self, name: str, command):
        def serve(request: Command.Request, response: Command.Response) -> Command.Response:
            # A command comes from outside, on the wall clock: it sees every safety status that
            # has arrived (in lockstep they otherwise wait for the next board state), so a start
            # right after an OK status is not refused as "STOP (or not received)".
            while self._safety_queue:
                self._apply_safety(self._safety_queue.popleft())
            self._take_inputs()
            outcome = {}
            self._guarded(name, lambda: outcome.update(result=command(self._present(), request.reason)))
            result = outcome.get("result", sm.Result(False, "internal error, see the log"))
            response.success, response.message = result.success, result.message
            if not result.success:
                self.get_logger().info(f"{name} refused: {result.message}")
            self._publish_status()
            return response
        return serve

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        checked = validate_parameters(self._specs, parameters)
        if not checked.successful:
            return checked
        changes = {p.name: p.value for p in parameters if p.name in SETTINGS}
        preset = next((p.value for p in parameters if p.name == "preset"), None)
        try:
            if preset:
                if self.session.state in sm.SESSION_STATES:
                    raise PresetError(f"a preset cannot be loaded while a session is "
                                      f"{sm.STATE_NAMES[self.session.state]}")
                changes = {**load_preset(self._preset_path(preset)), **changes}
            if "profile" in changes and changes["profile"] != self.session.settings.profile:
                if self.session.state in sm.SESSION_STATES:
                    raise PresetError(f"profile cannot change while a session is "
                                      f"{sm.STATE_NAMES[self.session.state]}: stop the session first")
                if changes["profile"] not in PROFILES:
                    raise PresetError(f"profile={changes['profile']!r} is not one of {', '.join(PROFILES)}")
                changes = {**PROFILES[changes["profile"]], **changes}
            settings = self.session.settings.updated(changes)
        except PresetError as error:
            return SetParametersResult(successful=False, reason=str(error))
        result = self.session.update_settings(settings)
        self._flush_events()
        if result.success:
            asked = {p.name for p in parameters}
            self._apply_later = [Parameter(name, value=value) for name, value in changes.items()
                                 if name not in asked and self.get_parameter(name).value != value]
            if self._apply_later:  # a profile or preset set further parameters: show them
                if self._apply_timer is not None:
                    self.destroy_timer(self._apply_timer)
                self._apply_timer = self.create_timer(0.0, self._apply_deferred)
        return SetParametersResult(successful=result.success, reason=result.message)

    def _apply_deferred(self) -> None:
        self.destroy_timer(self._apply_timer)
        self._apply_timer = None
        pending, self._apply_later = self._apply_later, []
        self.set_parameters_atomically(pending)

    def _preset_path(self, preset: str) -> pathlib.Path:
        if "/" in preset or preset.endswith(".yaml"):
            return pathlib.Path(preset)
        directory = self._base["presets_directory"] or os.path.join(
            os.environ.get("SWINGBOARD_ROOT", "."), "config", "presets")
        return pathlib.Path(directory) / f"{preset}.yaml"

    # ------------------------------------------------------------- outputs
    def _take_inputs(self) -> None:
        """Wall time: hand the board state and the safety statuses that have arrived to their callbacks."""
        if not self._lockstep:
            take_queued(self._board_subscription, self._on_board_state)
            take_queued(self._safety_subscription, self._on_safety_status)

    def _on_control_tick(self, instant_ns: int | None = None) -> None:
        if instant_ns is None:
            self._take_inputs()
            now, stamp_msg = self._now(), self.get_clock().now().to_msg()   # the stamp is the instant sampled
        else:
            now = instant_ns * 1e-9
            stamp_msg = to_stamp(TherapySetpoint().header.stamp, instant_ns)
        cost_started = time.perf_counter()
        if not self._started_by_itself and now >= self._base["start_at"]:
            self._started_by_itself = True
            self._guarded("start_at", lambda: self.session.start(now, f"start_at {self._base['start_at']:g} s"))
            self._publish_status()
        if self._previous_tick is not None:
            gap = now - self._previous_tick
            self._longest_gap = max(self._longest_gap, gap)
            self._late_ticks += gap > 1.5 * self._control_period
        self._previous_tick = now
        self._ticks += 1
        if self._safety_stamp is not None and now - self._safety_stamp > self._base["safety_timeout"]:
            take_queued(self._safety_subscription, self._on_safety_status)   # judge the newest status
        if (self._safety_stamp is not None and now - self._safety_stamp > self._base["safety_timeout"]
                and self.session.state in sm.SESSION_STATES):
            self.session.observe_safety(True, "safety status stale (no SafetyStatus within "
                                              f"{self._base['safety_timeout']:g} s)")
        outcome = {}
        self._guarded("control tick", lambda: outcome.update(point=self.session.sample(now)))
        point = outcome.get("point")
        self._sample_time += time.perf_counter() - cost_started
        if point is None:
            return
        message = TherapySetpoint(crank_angle=point.crank_angle, crank_velocity=point.crank_velocity,
                                  crank_acceleration=point.crank_acceleration, board_angle=point.board_angle,
                                  board_velocity=point.board_velocity, profile=self.session.settings.profile,
                                  cycle_index=point.cycle, phase=point.phase)
        message.header.stamp = stamp_msg
        message.header.frame_id = names.FRAME_GROUND
        self._setpoint_publisher.publish(message)
        if self.session.events:
            self._flush_events()

    def _present(self) -> float:
        """Now for what does not come with a board state (commands, SessionStatus), s: in lockstep
        the instant of the board state last answered (the node clock may be a step further, or
        not yet there), else the node clock."""
        if self._lockstep and self._previous_board_ns >= 0:
            return self._previous_board_ns * 1e-9
        return self._now()

    def _publish_status(self) -> None:
        status = self.session.status(self._present())
        message = SessionStatus(state=status.state, state_name=status.state_name, profile=status.profile,
                                crank_mode=status.crank_mode, cycle=status.cycle,
                                cycles_total=status.cycles_total, elapsed=status.elapsed,
                                remaining=status.remaining, range_flexion=status.range_flexion,
                                range_extension=status.range_extension, last_event=status.last_event)
        if self._lockstep and self._previous_board_ns >= 0:
            to_stamp(message.header.stamp, self._previous_board_ns)
        else:
            message.header.stamp = self.get_clock().now().to_msg()
        self._status_sequence += 1
        message.sequence = self._status_sequence
        sign_session(self._key, message)
        self._status_publisher.publish(message)
        self._flush_events()

    def _flush_events(self) -> None:
        for text in self.session.drain_events():
            if "FAULT" in text or "not possible" in text:
                self.get_logger().warning(text)
            else:
                self.get_logger().info(text)
            self._events_publisher.publish(String(data=f"{names.TRAJECTORY_GENERATOR}: {text}"))

    def _guarded(self, what: str, action) -> None:
        """Run ``action``; an exception (a bug) freezes the reference at the measured position."""
        try:
            action()
        except Exception as error:
            self.get_logger().error(f"{what} failed: {traceback.format_exc()}")
            if self.session.state in sm.SESSION_STATES:
                self.session.fault(f"internal error in {what}: {type(error).__name__}: {error}")
            self._flush_events()

    def _on_diagnostics_timer(self) -> None:
        now = self._now()
        started, ticks = self._rate_window
        self._achieved_rate = (self._ticks - ticks) / max(now - started, 1e-9)
        mean_cost = self._sample_time / max(self._ticks - ticks, 1)
        self._rate_window, self._sample_time = (now, self._ticks), 0.0
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        timing = DiagnosticStatus(name=f"{names.TRAJECTORY_GENERATOR}: setpoint timing", hardware_id="swingboard",
                                  level=DiagnosticStatus.OK if self._achieved_rate > 0.8 * self._base["control_rate"]
                                  else DiagnosticStatus.WARN,
                                  message=f"{self._achieved_rate:.0f} Hz of {self._base['control_rate']:g} Hz")
        timing.values = [KeyValue(key="achieved_rate", value=f"{self._achieved_rate:.1f}"),
                         KeyValue(key="late_ticks", value=str(self._late_ticks)),
                         KeyValue(key="longest_gap_s", value=f"{self._longest_gap:.4f}"),
                         KeyValue(key="mean_sample_cost_us", value=f"{mean_cost * 1e6:.1f}")]
        status = self.session.status(now)
        session = DiagnosticStatus(name=f"{names.TRAJECTORY_GENERATOR}: session", hardware_id="swingboard",
                                   level=DiagnosticStatus.ERROR if status.state == sm.FAULTED else DiagnosticStatus.OK,
                                   message=f"{status.state_name} {status.crank_mode} cycle {status.cycle}")
        session.values = [KeyValue(key="last_event", value=status.last_event[:200])]
        array.status = [timing, session]
        self._diagnostics_publisher.publish(array)
        self._longest_gap = 0.0


def main(args=None) -> int:
    return run_node(TrajectoryGeneratorNode, args=args, lean=True)


if __name__ == "__main__":
    raise SystemExit(main())
