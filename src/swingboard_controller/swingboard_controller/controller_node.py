"""The ``controller`` node: a thin rclpy shell around :class:`ModelBasedController`.

On each BoardState (/swingboard/board_state) it computes a TorqueCommand from the latest
TherapySetpoint, and publishes ControllerState (tracking errors, torque breakdown) beside it. It
gives zero torque, with the reason in ControllerState and an event on /swingboard/events, while:
the board state is older than ``max_state_age`` (a watchdog timer also covers board states that
stop arriving), the SafetyStatus is not OK/WARN or is stale (stamp age or sequence not advancing
within ``safety_timeout``). While the drive is not in Operation enabled it commands the model's
holding torque (source ``controller/standby``), which the driver applies only once it enables,
so the brake never releases onto a zero command. Without a fresh setpoint
(none yet, or it stopped arriving) the controller holds the board where it is (reference frozen
at the measured crank angle, event and WARN diagnostics) rather than drop it: a drive enabled
with zero torque lets gravity swing the board; the safety monitor decides about stops.
Sustained patient resistance calls /swingboard/session/load_reversal (async, never blocking).
Parameters: docs/controller.md and config/controller.yaml.
"""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rcl_interfaces.msg import SetParametersResult
from std_msgs.msg import String
from swingboard_common import names, qos
from swingboard_common.entry import run_node
from swingboard_common.intake import TakenByThread, taken_by_thread
from swingboard_common.parameters import ParameterSpec, declare_parameters, validate_choices
from swingboard_common.safety_auth import SafetyKeyError, StatusAuthenticator, key_from_parameter
from swingboard_common.session_limits import FixedLimit, SessionLimits
from swingboard_common.simtime import stamp_ns, take_queued, uses_sim_time
from swingboard_dynamics import ConfigError, LinkageDynamics, PatientLoad, default_config, load_config
from swingboard_msgs.msg import (BoardState, ControllerState, LoadEstimate, SafetyStatus, SessionStatus,
                                 TherapySetpoint, TorqueCommand)
from swingboard_msgs.srv import Command

from .control_law import MODES, ControlSettings, PidGains, Reference
from .interaction import InteractionSettings
from .load_identification import IdentificationSettings
from .model_based_controller import INTERACTION_SOURCES, BoardSample, ModelBasedController

PROFILES = ("head", "arm")
EVENT_REPEAT_TIME = 2.0                  # s, shortest interval between two events of one cause

PARAMETERS = [
    ParameterSpec("linkage_config", "", "path to the linkage design YAML; empty = swingboard_dynamics' "
                  "shipped defaults (= config/linkage.yaml)", read_only=True),
    ParameterSpec("mode", "ff_pid", "control law when the host closes the loop (drive in CST): ff_pid "
                  "(feed-forward + PID), pid_only, ff_only; changes are blended over transition_time", choices=MODES),
    ParameterSpec("outer_correction", False, "drive in CSP/CSV (it closes the position/velocity loops): true = "
                  "the host PID of `mode` stays on as an outer correction added to the torque feed-forward, "
                  "false = the command is the model's torque feed-forward alone"),
    ParameterSpec("proportional_gain", 68.0, "N*m/rad at the crank on the crank angle error", 0.0, 1e4),
    ParameterSpec("integral_gain", 128.0, "N*m/(rad*s) at the crank on the integrated angle error", 0.0, 1e5),
    ParameterSpec("derivative_gain", 7.2, "N*m*s/rad at the crank on the velocity error", 0.0, 1e3),
    ParameterSpec("derivative_filter_time", 0.002, "s, time constant of the low-pass on the velocity "
                  "error (0 = none)", 0.0, 0.1),
    ParameterSpec("integral_limit", 10.0, "N*m, bound of the integral part", 0.0, 200.0),
    ParameterSpec("torque_limit", 0.0, "N*m at the crank, command bound; 0 = the motor's peak torque "
                  "through the reducer; more than that is refused", 0.0, 1e4),
    ParameterSpec("torque_rate_limit", 2000.0, "N*m/s at the crank, bound of the command's rate", 1.0, 1e6),
    ParameterSpec("transition_time", 0.2, "s, bumpless blend on enable and on gain or mode changes",
                  0.0, 5.0),
    ParameterSpec("max_time_step", 0.003, "s, longest measured step the integral/filter/rate limit "
                  "advance by (a missed cycle never kicks)", 0.0005, 0.05),
    ParameterSpec("max_state_age", 0.02, "s, older board state -> zero torque", 0.002, 1.0),
    ParameterSpec("setpoint_timeout", 0.05, "s, older (or no) setpoint -> hold the board at the "
                  "measured position", 0.002, 1.0),
    ParameterSpec("safety_timeout", 0.1, "s, SafetyStatus older (stamp or last sequence change) -> zero "
                  "torque", 0.01, 2.0),
    ParameterSpec("watchdog_period", 0.01, "s, period of the board-state watchdog timer", 0.001, 0.5,
                  read_only=True),
    ParameterSpec("patient_load_mass", -1.0, "kg, the patient's load on the board (head or arm); -1 = the "
                  "profile's nominal load (head 4.5 kg, arm 3.0 kg)", -1.0, 30.0),
    ParameterSpec("patient_load_distance", -1.0, "m, the load's centre of mass from D along the rocker; "
                  "-1 = the profile's nominal (head 0.40 m, arm 0.35 m)", -1.0, 1.5),
    ParameterSpec("adaptation_enabled", False, "use the online load estimate in the feed-forward"),
    ParameterSpec("identification_memory_time", 20.0, "s, forgetting time constant of the load "
                  "estimate", 1.0, 3600.0),
    ParameterSpec("excitation_threshold", 0.1, "N*m, RMS torque the recent motion must show in two "
                  "load directions before the estimate moves", 0.0, 10.0),
    ParameterSpec("interaction_threshold", 3.0, "N*m at the crank, patient interaction torque counted "
                  "as resistance", 0.1, 100.0),
    ParameterSpec("interaction_hold_time", 0.3, "s, resistance this long -> load reversal", 0.0, 10.0),
    ParameterSpec("interaction_filter_time", 0.02, "s, low-pass on the interaction torque", 0.0, 1.0),
    ParameterSpec("interaction_cooldown", 5.0, "s, shortest time between two load reversals", 0.0, 600.0),
    ParameterSpec("interaction_torque_source", "measured", "torque compared with the model: the drive's "
                  "measured torque or the commanded one", choices=INTERACTION_SOURCES),
    ParameterSpec("load_reversal_enabled", True, "request a load reversal on sustained resistance"),
    ParameterSpec("load_estimate_period", 0.1, "s, period of LoadEstimate", 0.01, 10.0, read_only=True),
    ParameterSpec("safety_key_file", "", "path of the bed's safety key (swingboard-session creates it, "
                  "mode 0600): only SafetyStatus and SessionStatus authenticated with it are taken; "
                  "empty = authentication off (development only)", read_only=True),
]
SPECS = {spec.name: spec for spec in PARAMETERS}
# Fixed while a session runs (swingboard_common.session_limits): narrowing allowed, widening refused.
FIXED_IN_SESSION = (
    FixedLimit("safety_timeout"), FixedLimit("max_state_age"), FixedLimit("setpoint_timeout"),
    FixedLimit("proportional_gain"), FixedLimit("integral_gain"), FixedLimit("derivative_gain"),
    FixedLimit("integral_limit"), FixedLimit("torque_limit", zero_is_widest=True),
    FixedLimit("torque_rate_limit"), FixedLimit("max_time_step"),
    FixedLimit("interaction_threshold"), FixedLimit("interaction_hold_time"),
    FixedLimit("load_reversal_enabled", wider="false"),
)


def stamp_seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


# kg, m from D along the rocker: the nominal patient load of each profile (patient_load_* = -1).
NOMINAL_LOADS = {"head": (4.5, 0.40), "arm": (3.0, 0.35)}


def build_parts(values: dict, crank_torque_limit: float, gyration_radius_sq: float) -> dict:
    """Law, detector and identification settings and the two loads from parameter values.

    Raises ValueError with the reason when a value or a combination is not acceptable.
    """
    torque_limit = values["torque_limit"] or crank_torque_limit
    if torque_limit > crank_torque_limit + 1e-9:
        raise ValueError(f"torque_limit {torque_limit} N*m exceeds the motor's peak torque through the "
                         f"reducer, {crank_torque_limit:.2f} N*m")
    gains = PidGains(values["proportional_gain"], values["integral_gain"], values["derivative_gain"])
    gains.validate()
    settings = ControlSettings(
        torque_limit=torque_limit, torque_rate_limit=values["torque_rate_limit"],
        integral_limit=values["integral_limit"], derivative_filter_time=values["derivative_filter_time"],
        max_time_step=values["max_time_step"], max_state_age=values["max_state_age"],
        transition_time=values["transition_time"])
    settings.validate()
    interaction = InteractionSettings(
        threshold=values["interaction_threshold"], hold_time=values["interaction_hold_time"],
        filter_time=values["interaction_filter_time"], cooldown=values["interaction_cooldown"])
    interaction.validate()
    identification = IdentificationSettings(memory_time=values["identification_memory_time"],
                                            excitation_threshold=values["excitation_threshold"])
    identification.validate()
    loads = {}
    for profile in PROFILES:
        nominal_mass, nominal_distance = NOMINAL_LOADS[profile]
        mass = values["patient_load_mass"] if values["patient_load_mass"] >= 0.0 else nominal_mass
        distance = (values["patient_load_distance"] if values["patient_load_distance"] >= 0.0
                    else nominal_distance)
        loads[profile] = PatientLoad(mass=mass, distance=distance, inertia=mass * gyration_radius_sq)
    return {"gains": gains, "settings": settings, "interaction": interaction,
            "identification": identification, "loads": loads}


class ControllerNode(Node):
    """Model-based crank torque controller (see the module docstring)."""

    def __init__(self, context=None, **kwargs):
        super().__init__(names.CONTROLLER, context=context, **kwargs)
        self._values = declare_parameters(self, PARAMETERS)
        path = self._values["linkage_config"]
        try:
            config = load_config(path) if path else default_config()
        except (ConfigError, OSError) as error:
            raise ValueError(f"linkage_config {path!r}: {error}") from None
        self._dynamics = LinkageDynamics(config)
        nominal = config.load
        self._gyration_radius_sq = nominal.inertia / nominal.mass if nominal.mass > 0.0 else 0.0
        parts = build_parts(self._values, self._dynamics.crank_torque_limit, self._gyration_radius_sq)
        self._loads = parts["loads"]
        self._profile = "head"
        self._controller = self._make_controller(parts)

        # Every time is the node clock's (simulated time with use_sim_time, see swingboard_common.simtime).
        self._setpoint = None            # (msg, received)
        self._hold = None                # Reference frozen at the measured position (setpoint stale)
        self._safety = None              # (level, stamp s, received, sequence changed at)
        self._last_sequence = None
        self._last_board = None          # (stamp s, received)
        self._drive_applying = False
        self._target = (math.nan, 0.0)   # (crank angle target, velocity feed-forward) of the command
        self._reason_key = None
        self._reason_reported = {}       # zero-torque cause -> time of its last event
        # Lockstep (simulated time): the command answering board state k is computed with the
        # setpoint and safety status of step k, which answer the same board state; while a
        # participant answers every step ("in step") the controller waits for its answer.
        self._lockstep = uses_sim_time(self)
        self._pending = None             # board state waiting for the step's setpoint / safety status
        self._answer_stamp = {"setpoint": -1, "safety": -1}
        self._in_step = {"setpoint": True, "safety": True}
        self._last_board_ns = -1
        self._counts = {"cycles": 0, "zero_torque": 0, "saturated": 0, "load_reversals": 0}

        self._torque_pub = self.create_publisher(TorqueCommand, names.TORQUE_COMMAND, qos.CONTROL)
        self._state_pub = self.create_publisher(ControllerState, names.CONTROLLER_STATE, qos.CONTROL)
        self._estimate_pub = self.create_publisher(LoadEstimate, names.LOAD_ESTIMATE, qos.LATCHED)
        self._events_pub = self.create_publisher(String, names.EVENTS, qos.STATUS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.STATUS)
        self._board_subscription = self.create_subscription(BoardState, names.BOARD_STATE, self._on_board_state,
                                                            qos.CONTROL_LATEST)
        # On wall time the setpoint and the safety statuses that have arrived are taken when a board
        # state is computed, instead of an executor round per message: nothing is computed between
        # two board states, and each round costs a few hundred microseconds of CPU here (they were
        # 350 of 710 rounds a second). In lockstep they answer the step and run as callbacks.
        wall = not self._lockstep
        intake = {"callback_group": TakenByThread()} if wall else {}
        self._setpoint_subscription = self.create_subscription(
            TherapySetpoint, names.SETPOINT, taken_by_thread if wall else self._on_setpoint, qos.CONTROL_LATEST,
            **intake)
        self._safety_subscription = self.create_subscription(
            SafetyStatus, names.SAFETY_STATUS, taken_by_thread if wall else self._on_safety, qos.STATUS, **intake)
        self._session_limits = SessionLimits(FIXED_IN_SESSION)
        try:
            key = key_from_parameter(self._values["safety_key_file"])
        except SafetyKeyError as error:
            raise ValueError(str(error)) from None
        self._safety_auth, self._session_auth = StatusAuthenticator(key), StatusAuthenticator(key)
        self.create_subscription(SessionStatus, names.SESSION_STATUS, self._on_session_status, qos.LATCHED)
        self._reversal_client = self.create_client(Command, names.LOAD_REVERSAL)
        self.create_timer(self._values["watchdog_period"], self._watchdog)
        self.create_timer(self._values["load_estimate_period"], self._publish_estimate)
        self.create_timer(1.0, self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._event(f"controller: started, mode {self._values['mode']}, torque limit "
                    f"{parts['settings'].torque_limit:.2f} N*m, adaptation "
                    f"{'on' if self._values['adaptation_enabled'] else 'off'}")

    def _make_controller(self, parts) -> ModelBasedController:
        values = self._values
        return ModelBasedController(
            self._dynamics, self._loads[self._profile], parts["gains"], parts["settings"], values["mode"],
            identification=parts["identification"], interaction=parts["interaction"],
            adaptation_enabled=values["adaptation_enabled"],
            adaptation_period=values["load_estimate_period"],
            interaction_source=values["interaction_torque_source"],
            outer_correction=values["outer_correction"])

    # ----- parameters -----
    def _validate_parameters(self, parameters) -> SetParametersResult:
        result = validate_choices(SPECS, parameters)
        if not result.successful:
            return result
        candidate = dict(self._values)
        for parameter in parameters:
            if parameter.name in SPECS:
                value = parameter.value
                if isinstance(SPECS[parameter.name].default, float) and isinstance(value, int) \
                        and not isinstance(value, bool):
                    value = float(value)
                if not isinstance(value, type(SPECS[parameter.name].default)):
                    return SetParametersResult(successful=False,
                                               reason=f"{parameter.name} must be a "
                                                      f"{type(SPECS[parameter.name].default).__name__}")
                candidate[parameter.name] = value
        try:
            build_parts(candidate, self._dynamics.crank_torque_limit, self._gyration_radius_sq)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        refusal = self._session_limits.refusal(self._values, {p.name: candidate[p.name] for p in parameters
                                                              if p.name in SPECS})
        if refusal:
            self._event(f"controller: {refusal}")
            return SetParametersResult(successful=False, reason=refusal)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters) -> None:
        changed = []
        for parameter in parameters:
            if parameter.name in SPECS:
                value = parameter.value
                if isinstance(SPECS[parameter.name].default, float) and isinstance(value, int):
                    value = float(value)
                if self._values[parameter.name] != value:
                    changed.append(f"{parameter.name}={value}")
                self._values[parameter.name] = value
        if not changed:
            return
        parts = build_parts(self._values, self._dynamics.crank_torque_limit, self._gyration_radius_sq)
        controller = self._controller
        controller.law.set_settings(parts["settings"])
        controller.law.set_gains(parts["gains"])          # bumpless: blended over transition_time
        controller.configure_modes(host_mode=self._values["mode"], outer_correction=self._values["outer_correction"])
        controller.detector.set_settings(parts["interaction"])
        controller.interaction_source = self._values["interaction_torque_source"]
        if parts["identification"] != controller.identifier.settings:
            controller.identifier.set_settings(parts["identification"])
        controller.set_adaptation(self._values["adaptation_enabled"])
        if parts["loads"][self._profile] != self._loads[self._profile]:
            controller.set_load(parts["loads"][self._profile])
        self._loads = parts["loads"]
        self._event("controller: parameters set: " + ", ".join(changed))

    # ----- inputs -----
    def _on_setpoint(self, msg: TherapySetpoint) -> None:
        self._setpoint = (msg, self._receipt(msg))
        self._answered("setpoint", msg)
        if msg.profile in PROFILES and msg.profile != self._profile:
            self._profile = msg.profile
            self._controller.set_load(self._loads[msg.profile])
            load = self._loads[msg.profile]
            self._event(f"controller: profile {msg.profile}: nominal load {load.mass:.2f} kg at "
                        f"{load.distance:.3f} m")

    def _on_session_status(self, msg: SessionStatus) -> None:
        if self._session_auth.accept_session(msg):
            self._session_limits.observe_session(msg.state)
        elif self._session_auth.rejected == 1:
            self._event("controller: a SessionStatus that is not authentic was ignored (reported once)")

    def _on_safety(self, msg: SafetyStatus) -> None:
        if not self._safety_auth.accept_safety(msg):      # forged or replayed: not from our monitor
            if self._safety_auth.rejected == 1:
                self._event("controller: a SafetyStatus that is not authentic was ignored (reported once)")
            return
        received = self._receipt(msg)
        changed_at = received if msg.sequence != self._last_sequence else (
            self._safety[3] if self._safety else None)
        self._last_sequence = msg.sequence
        self._safety = (msg.level, stamp_seconds(msg.header.stamp), received, changed_at)
        self._answered("safety", msg)

    # ----- lockstep -----
    def _answered(self, name: str, msg) -> None:
        """A setpoint / safety status arrived: compute the board state that waited for it."""
        if not self._lockstep:
            return
        stamp = stamp_ns(msg.header.stamp)
        self._answer_stamp[name] = max(self._answer_stamp[name], stamp)
        board = self._pending
        if board is not None and stamp >= stamp_ns(board.header.stamp):
            self._in_step[name] = True
        elif board is None and stamp >= self._last_board_ns:
            self._in_step[name] = True
        if board is not None and not self._waiting(board):
            self._pending = None
            self._compute(board)

    def _waiting(self, board: BoardState) -> list[str]:
        stamp = stamp_ns(board.header.stamp)
        return [name for name, in_step in self._in_step.items() if in_step and self._answer_stamp[name] < stamp]

    def _on_board_state(self, msg: BoardState) -> None:
        self._last_board = (stamp_seconds(msg.header.stamp), self._receipt(msg))
        self._last_board_ns = stamp_ns(msg.header.stamp)
        if self._lockstep:
            if self._pending is not None:
                # The driver went on without this controller's answer (its stall limit): the
                # participants it waited for are out of step until they answer a step again.
                for name in self._waiting(self._pending):
                    self._in_step[name] = False
                    self._event(f"controller: lockstep: no {name} answering the board state of "
                                f"t = {self._last_board[0]:.3f} s: not waiting for it until it answers again")
                pending, self._pending = self._pending, None
                self._compute(pending)
            if self._waiting(msg):
                self._pending = msg
                return
        else:
            take_queued(self._setpoint_subscription, self._on_setpoint)
            take_queued(self._safety_subscription, self._on_safety)
        self._compute(msg)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _receipt(self, msg) -> float:
        """When an input counts as received, s: the node clock, or in lockstep the message's own
        instant (the step it answers), so that no freshness judgement depends on arrival order."""
        return stamp_seconds(msg.header.stamp) if self._lockstep else self._now()

    def _inhibit_reason(self, now: float, monotonic: float) -> str:
        timeout = self._values["safety_timeout"]
        if self._safety is None:
            return "no safety status received"
        level, stamp, received, changed_at = self._safety
        if not (monotonic - received < timeout and abs(now - stamp) < timeout):
            return f"safety status stale (older than {timeout * 1e3:.0f} ms)"
        if changed_at is None or monotonic - changed_at >= timeout:
            return f"safety status sequence not advancing for {timeout * 1e3:.0f} ms"
        if level not in (SafetyStatus.LEVEL_OK, SafetyStatus.LEVEL_WARN):
            return "safety status STOP"
        return ""

    def _compute(self, msg: BoardState) -> None:
        stamp = stamp_seconds(msg.header.stamp)
        # The computation's time: the node clock, or in lockstep the board state's own instant
        # (the clock message of the step may be taken after the board state, or a later one
        # before it is computed).
        now = stamp if self._lockstep else self._now()
        monotonic = now
        if self._controller.configure_modes(drive_mode=msg.drive_mode):
            self._event(f"controller: drive in mode {msg.drive_mode}: control law {self._controller.law.mode}")
        reason = self._inhibit_reason(now, monotonic)
        setpoint = self._setpoint[0] if self._setpoint else None
        self._target = (math.nan, 0.0)
        if reason:
            result = self._controller.inhibit(reason)
        elif msg.drive_state != BoardState.DRIVE_OPERATION_ENABLED:
            # Safety is fine but the drive is not enabled yet: command the holding torque, so the
            # command the driver applies when it releases the brake already carries the board.
            result = self._controller.standby(msg.crank_angle)
            self._target = (msg.crank_angle, 0.0)
        else:
            # Where torque starts on enable: the torque the drive applies, or, when it applies none
            # (brake holding, or zero torque after an inhibit), the model's holding torque, so the
            # board neither sags at brake release nor keeps falling while the law blends in.
            applied = (msg.commanded_torque if self._drive_applying and msg.commanded_torque != 0.0
                       else self._controller.holding_torque(msg.crank_angle))
            sample = BoardSample(stamp, msg.crank_angle, msg.crank_velocity, msg.crank_acceleration,
                                 msg.measured_torque, applied)
            reference = self._reference(now, monotonic, msg)
            result = self._controller.step(reference, sample, now)
            # The position target and velocity feed-forward of this host period (a drive in CSP
            # closes its loops on them; in CST the driver uses the torque alone): the reference
            # carried forward from its setpoint's stamp to this command's stamp (now).
            lead = 0.0
            if self._hold is None and setpoint is not None:
                lead = min(max(now - stamp_seconds(setpoint.header.stamp), 0.0), self._values["setpoint_timeout"])
            self._target = (reference.crank_angle + reference.crank_velocity * lead, reference.crank_velocity)
        self._drive_applying = (msg.drive_state == BoardState.DRIVE_OPERATION_ENABLED
                                and msg.inhibit_flags == 0)
        if self._hold is not None:
            board_error = self._dynamics.linkage.board_angle(self._hold.crank_angle) - msg.board_angle
        else:
            board_error = setpoint.board_angle - msg.board_angle if setpoint is not None else 0.0
        self._publish(result, board_error, msg.header.stamp if self._lockstep else None)

    def _reference(self, now: float, monotonic: float, board: BoardState) -> Reference:
        """The setpoint's reference while it is fresh, else a hold at the measured crank angle."""
        timeout = self._values["setpoint_timeout"]
        setpoint, received = self._setpoint if self._setpoint else (None, -math.inf)
        if setpoint is not None and (monotonic - received < timeout
                                     and abs(now - stamp_seconds(setpoint.header.stamp)) < timeout):
            if self._hold is not None:
                self._hold = None
                self._event("controller: setpoint fresh again: following it")
            return Reference(setpoint.crank_angle, setpoint.crank_velocity, setpoint.crank_acceleration)
        if self._hold is None:
            self._hold = Reference(board.crank_angle, 0.0, 0.0)
            why = "no setpoint received" if setpoint is None else \
                f"setpoint stale (older than {timeout * 1e3:.0f} ms)"
            self._event(f"controller: {why}: holding the board at crank angle {board.crank_angle:.4f} rad")
        return self._hold

    def _watchdog(self) -> None:
        max_age = self._values["max_state_age"]
        take_queued(self._board_subscription, self._on_board_state)   # judge the newest board state
        if self._last_board is None:
            reason = "no board state received"
        else:
            stamp, received = self._last_board
            now = self._now()
            age = max(now - stamp, now - received)
            if age <= max_age:
                return
            reason = f"board state stale: age {age * 1e3:.1f} ms > {max_age * 1e3:.1f} ms"
        self._target = (math.nan, 0.0)
        self._publish(self._controller.inhibit(reason), 0.0)

    # ----- outputs -----
    def _publish(self, result, board_angle_error: float, stamp=None) -> None:
        output = result.output
        now_msg = self.get_clock().now().to_msg() if stamp is None else stamp
        mode = self._controller.law.mode
        command = TorqueCommand()
        command.header.stamp = now_msg
        command.header.frame_id = names.FRAME_GROUND   # torque about z at A
        command.torque = output.torque
        command.feedforward_torque = output.feedforward_torque
        command.feedback_torque = output.feedback_torque
        command.saturated = output.saturated
        command.torque_off = not output.torque_given
        command.crank_angle_target, command.crank_velocity_feedforward = \
            self._target if output.torque_given else (math.nan, 0.0)
        command.source = (f"controller/{mode}" if self._drive_applying else "controller/standby") \
            if output.torque_given else "controller/zero_torque"
        self._torque_pub.publish(command)

        state = ControllerState()
        state.header.stamp = now_msg
        state.header.frame_id = names.FRAME_GROUND
        state.mode = mode
        state.crank_angle_error = output.crank_angle_error
        state.crank_velocity_error = output.crank_velocity_error
        state.board_angle_error = board_angle_error
        breakdown = output.breakdown
        if breakdown is not None:
            state.inertial_torque = breakdown.inertial
            state.gravity_torque = breakdown.gravity
            state.damping_torque = breakdown.damping
            state.spring_torque = breakdown.spring
            state.friction_torque = breakdown.friction
            state.coulomb_torque = breakdown.coulomb
        state.proportional_torque = output.proportional_torque
        state.integral_torque = output.integral_torque
        state.derivative_torque = output.derivative_torque
        if result.interaction is not None:
            state.interaction_torque = result.interaction.filtered_torque
        state.zero_torque_reason = output.zero_torque_reason
        self._state_pub.publish(state)

        self._counts["cycles"] += 1
        self._counts["saturated"] += output.saturated
        self._counts["zero_torque"] += not output.torque_given
        key = output.zero_torque_reason.split(":")[0].split(" (")[0]
        if key != self._reason_key:
            self._reason_key = key
            # One event per cause and EVENT_REPEAT_TIME: causes alternating every cycle (a late
            # state while the drive is disabled) must not flood the event log.
            now = self._now()
            if now - self._reason_reported.get(key, -math.inf) >= EVENT_REPEAT_TIME:
                self._reason_reported[key] = now
                self._event(f"controller: zero torque: {output.zero_torque_reason}" if key
                            else f"controller: torque on ({mode})")
        if result.interaction is not None and result.interaction.reversal_requested:
            self._request_load_reversal(result.interaction.reason)

    def _request_load_reversal(self, reason: str) -> None:
        if not self._values["load_reversal_enabled"]:
            self._event(f"controller: {reason} (load reversal disabled)")
            return
        self._counts["load_reversals"] += 1
        if not self._reversal_client.service_is_ready():
            self._event(f"controller: {reason}; load reversal service {names.LOAD_REVERSAL} not available")
            return
        self._event(f"controller: {reason}; requesting load reversal")
        future = self._reversal_client.call_async(Command.Request(reason=reason))
        future.add_done_callback(self._on_reversal_response)

    def _on_reversal_response(self, future) -> None:
        try:
            response = future.result()
        except Exception as error:  # the call itself failed: say so, never raise in the executor
            self._event(f"controller: load reversal call failed: {error}")
            return
        self._event("controller: load reversal accepted" if response.success
                    else f"controller: load reversal refused: {response.message}")

    def _publish_estimate(self) -> None:
        estimate = self._controller.estimate()
        msg = LoadEstimate()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = names.FRAME_ROCKER       # the load's distance is along the rocker from D
        msg.enabled = self._controller.adaptation_enabled
        msg.excited = estimate.excited
        load = estimate.load
        msg.mass = load.mass if load is not None else math.nan
        msg.com_distance = load.distance if load is not None else math.nan
        msg.mass_stddev = estimate.mass_stddev
        msg.com_distance_stddev = estimate.distance_stddev
        msg.residual_rms = estimate.residual_rms
        self._estimate_pub.publish(msg)

    def _publish_diagnostics(self) -> None:
        output_reason = self._reason_key or ""
        status = DiagnosticStatus(name=f"{self.get_name()}: control", hardware_id="swingboard")
        status.level = DiagnosticStatus.WARN if output_reason or self._hold else DiagnosticStatus.OK
        status.message = (f"zero torque: {output_reason}" if output_reason else
                          "holding the board: no fresh setpoint" if self._hold else "torque on")
        status.values = [KeyValue(key=key, value=str(value)) for key, value in self._counts.items()]
        status.values.append(KeyValue(key="mode", value=self._controller.law.mode))
        status.values.append(KeyValue(key="profile", value=self._profile))
        load = self._controller.model_load
        status.values.append(KeyValue(key="feedforward_load", value=f"{load.mass:.2f} kg at {load.distance:.3f} m"))
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array)

    def _event(self, text: str) -> None:
        self.get_logger().info(text)
        self._events_pub.publish(String(data=text))


def main(args=None) -> int:
    return run_node(ControllerNode, args, lean=True)


__all__ = ["ControllerNode", "PARAMETERS", "build_parts", "main"]
