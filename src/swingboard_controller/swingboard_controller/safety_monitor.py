"""The safety monitor's logic: inputs -> checks -> latched verdict (no rclpy, time passed in).

:class:`SafetyMonitor` shares no state with the controller. From the measured crank state it
computes, through ``swingboard_dynamics`` (passed in: a ``Linkage`` and a ``LinkageDynamics``),
the board angle, the speed and acceleration of board point E and the patient interaction torque,
and judges them with the checks of :mod:`swingboard_controller.safety_checks`.

Rules (docs/system-design.md, docs/safety.md):

* Level STOP if any cause is present or any fault is latched; WARN if a check warns (near a
  limit, or a Category 2 pause); else OK.
* Stop category of a STOP: the lowest category among the STOP faults (Category 0 wins over 1).
* Start-up: until every watched input has arrived once the monitor reports STOP (not latched,
  "X not yet received"). From the first verdict that is not STOP on ("armed"), every STOP latches.
  The hand switch, the emergency stop service and internal errors latch always.
* A latch is cleared only by :meth:`SafetyMonitor.reset`, refused (with the causes) while any
  STOP cause is present.
* Limits (:class:`SafetyLimits`) may be narrowed at any time and apply at once; widening any of
  them is refused while a session runs.

Times: ``now`` arguments are seconds on the caller's monotonic clock; header ``stamp`` fields
are seconds on the publishers' clock (only compared with each other).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from swingboard_controller import safety_checks as checks
from swingboard_controller.safety_checks import (CATEGORY_2, CATEGORY_NONE, FAULTS, LEVEL_NAMES, LEVEL_OK,
                                                 LEVEL_STOP, LEVEL_WARN, CheckResult, FaultCode)

STANDARD_GRAVITY = 9.80665  # m/s^2


@dataclass(frozen=True)
class LimitDefinition:
    """One settable limit: its default, its hard ceiling (read-only from config) and its floor."""

    name: str
    default: float
    hard: float
    minimum: float
    unit: str
    description: str


LIMIT_DEFINITIONS: tuple[LimitDefinition, ...] = tuple(LimitDefinition(*fields) for fields in (
    ("board_flexion_limit", math.radians(28.0), math.radians(32.0), 0.0, "rad",
     "largest board angle (flexion, +) of the range envelope"),
    ("board_extension_limit", math.radians(38.0), math.radians(42.0), 0.0, "rad",
     "magnitude of the most negative board angle (extension) of the range envelope"),
    ("board_range_margin", math.radians(3.0), math.radians(5.0), 0.0, "rad",
     "beyond the envelope by up to this much is WARN, further is STOP"),
    ("max_board_speed", 1.0, 1.0, 0.01, "m/s", "speed limit of board point E"),
    ("max_board_acceleration", 0.5 * STANDARD_GRAVITY, 0.5 * STANDARD_GRAVITY, 0.01, "m/s^2",
     "acceleration limit of board point E"),
    ("board_acceleration_persistence", 0.02, 0.1, 0.0, "s",
     "time E acceleration must stay above its limit before it trips (estimated signal)"),
    ("max_commanded_torque", 35.0, 40.0, 0.1, "N*m", "limit of the crank torque command"),
    ("max_measured_torque", 38.0, 45.0, 0.1, "N*m", "limit of the measured crank torque"),
    ("measured_torque_persistence", 0.01, 0.05, 0.0, "s",
     "time the measured torque must stay above its limit before it trips"),
    ("max_tracking_error", math.radians(5.0), math.radians(10.0), 0.001, "rad",
     "window of board angle setpoint minus measured board angle"),
    ("tracking_error_persistence", 0.05, 0.2, 0.0, "s",
     "time the tracking error must stay outside its window before it trips"),
    ("max_interaction_torque", 15.0, 25.0, 0.1, "N*m",
     "limit of the patient interaction torque at the crank (measured minus model torque)"),
    ("interaction_torque_persistence", 0.2, 0.5, 0.0, "s",
     "time the interaction torque must stay above its limit before it trips"),
    ("board_state_timeout", 0.1, 1.0, 0.002, "s", "watchdog timeout of /swingboard/board_state"),
    ("setpoint_timeout", 0.2, 1.0, 0.002, "s", "watchdog timeout of /swingboard/setpoint"),
    ("torque_command_timeout", 0.1, 1.0, 0.002, "s", "watchdog timeout of /swingboard/torque_command"),
    ("plausible_crank_velocity", 35.0, 60.0, 1.0, "rad/s",
     "fastest crank speed the machine can reach (motor top speed / ratio); beyond is implausible"),
    ("plausible_crank_acceleration", 2000.0, 5000.0, 10.0, "rad/s^2",
     "largest crank acceleration the machine can reach, for the velocity jump check"),
    ("crank_angle_jump_tolerance", 0.02, 0.1, 0.0, "rad",
     "crank angle change allowed on top of plausible_crank_velocity * dt"),
    ("crank_velocity_jump_tolerance", 2.0, 10.0, 0.0, "rad/s",
     "crank velocity change allowed on top of plausible_crank_acceleration * dt"),
    ("warn_fraction", 0.9, 1.0, 0.1, "1", "fraction of a limit above which its check warns"),
    ("max_monitor_gap", 0.1, 1.0, 0.005, "s",
     "longest time the monitor itself may go without running (between two evaluations, on its clock: "
     "simulated time in lockstep); longer is the Category 0 fault monitor_not_run"),
))
LIMITS_BY_NAME = {definition.name: definition for definition in LIMIT_DEFINITIONS}


@dataclass(frozen=True)
class SafetyLimits:
    """The settable limits; every one of them is "wider" when larger."""

    board_flexion_limit: float
    board_extension_limit: float
    board_range_margin: float
    max_board_speed: float
    max_board_acceleration: float
    board_acceleration_persistence: float
    max_commanded_torque: float
    max_measured_torque: float
    measured_torque_persistence: float
    max_tracking_error: float
    tracking_error_persistence: float
    max_interaction_torque: float
    interaction_torque_persistence: float
    board_state_timeout: float
    setpoint_timeout: float
    torque_command_timeout: float
    plausible_crank_velocity: float
    plausible_crank_acceleration: float
    crank_angle_jump_tolerance: float
    crank_velocity_jump_tolerance: float
    warn_fraction: float
    max_monitor_gap: float = 0.1

    @classmethod
    def defaults(cls) -> "SafetyLimits":
        return cls(**{d.name: d.default for d in LIMIT_DEFINITIONS})

    def replaced(self, changes: dict[str, float], hard: dict[str, float] | None = None) -> "SafetyLimits":
        """A copy with ``changes`` applied; ValueError (one clear message) if any is out of range.

        ``hard`` gives the hard ceilings (default: the definitions' ``hard`` values).
        """
        hard = hard or {}
        for name, value in changes.items():
            definition = LIMITS_BY_NAME.get(name)
            if definition is None:
                raise ValueError(f"{name}: not a safety limit")
            ceiling = hard.get(name, definition.hard)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{name}={value!r}: not a finite number")
            if not definition.minimum <= value <= ceiling:
                raise ValueError(f"{name}={value:g} {definition.unit} outside "
                                 f"[{definition.minimum:g}, {ceiling:g}] (hard limit {ceiling:g})")
        return dataclasses.replace(self, **{name: float(value) for name, value in changes.items()})

    def widened(self, other: "SafetyLimits") -> list[str]:
        """Names of the limits that ``other`` makes wider (larger) than ``self``."""
        return [f.name for f in dataclasses.fields(self) if getattr(other, f.name) > getattr(self, f.name)]


@dataclass(frozen=True)
class BoardSample:
    """The fields of one BoardState the monitor uses (SI units, stamp in s)."""

    stamp: float
    crank_angle: float
    crank_velocity: float
    crank_acceleration: float
    measured_torque: float
    commanded_torque: float = 0.0
    fault_flags: int = 0
    drive_state: int = checks.DRIVE_STATE_OPERATION_ENABLED
    last_emcy_code: int = 0
    other_fields: dict[str, float] = field(default_factory=dict)  # only checked for being finite
    received: float | None = None  # receiver's clock (the stamps' time base) at reception


@dataclass(frozen=True)
class SetpointSample:
    """The fields of one TherapySetpoint the monitor uses."""

    stamp: float
    crank_angle: float
    crank_velocity: float
    crank_acceleration: float
    board_angle: float
    board_velocity: float = 0.0
    received: float | None = None  # receiver's clock (the stamps' time base) at reception


@dataclass(frozen=True)
class TorqueSample:
    """The fields of one TorqueCommand the monitor uses."""

    stamp: float
    torque: float
    feedforward_torque: float = 0.0
    feedback_torque: float = 0.0
    received: float | None = None  # receiver's clock (the stamps' time base) at reception


@dataclass(frozen=True)
class ActiveFault:
    """One fault in a verdict: present now, or latched after its cause cleared."""

    fault: FaultCode
    level: int
    text: str
    since: float          # monitor clock, s, when it tripped
    latched: bool         # held by the latch
    present: bool         # its cause is present now


@dataclass(frozen=True)
class Verdict:
    level: int
    stop_category: int
    latched: bool
    faults: tuple[ActiveFault, ...]

    @property
    def level_name(self) -> str:
        return LEVEL_NAMES[self.level]

    def describe(self) -> str:
        head = self.level_name + ("" if self.stop_category == CATEGORY_NONE else f" Cat {self.stop_category}")
        return head + "".join(f"; {f.fault.code} {f.fault.name}: {f.text}" for f in self.faults)


def validate_hard_limits(hard_limits: dict[str, float]) -> dict[str, float]:
    """All hard ceilings, with the given ones (read-only config) applied; ValueError if invalid.

    A configured ceiling may lower a shipped one, never raise it: a wider ceiling is a code change.
    """
    merged = {d.name: d.hard for d in LIMIT_DEFINITIONS}
    for name, value in hard_limits.items():
        definition = LIMITS_BY_NAME.get(name)
        if definition is None:
            raise ValueError(f"hard_{name}: not a safety limit")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"hard_{name}={value!r}: not a finite number")
        if not definition.minimum <= value <= definition.hard:
            raise ValueError(f"hard_{name}={value:g} {definition.unit} outside "
                             f"[{definition.minimum:g}, {definition.hard:g}] (the shipped ceiling)")
        merged[name] = float(value)
    return merged


# Session states (swingboard_msgs/SessionStatus) in which the bed moves under a session.
SESSION_IDLE, SESSION_WARMUP, SESSION_RUNNING, SESSION_PAUSING, SESSION_PAUSED, SESSION_RETURNING = range(6)
SESSION_FAULTED = 6
SESSION_ACTIVE_STATES = frozenset({SESSION_WARMUP, SESSION_RUNNING, SESSION_PAUSING, SESSION_PAUSED,
                                   SESSION_RETURNING})
ALWAYS_LATCH = frozenset({"hand_switch", "emergency_stop", "monitor_internal_error"})
# 105 trips once the board was off its setpoint for tracking_error_persistence s within the last
# tracking_error_persistence / TRACKING_PERSISTENCE_FRACTION s (ThresholdCheck.persistence_fraction).
TRACKING_PERSISTENCE_FRACTION = 0.5
WATCHED_INPUTS = ("board_state", "setpoint", "torque_command")


class SafetyMonitor:
    """Latching safety verdict over the measured state, the setpoint and the torque command.

    Parameters
    ----------
    limits : SafetyLimits
        Initial limits.
    linkage : swingboard_dynamics.Linkage
        Kinematics (``board_angle``, ``board_point_motion``).
    dynamics : swingboard_dynamics.LinkageDynamics
        Model with the patient load (``feedforward_torque``), for the interaction torque.
    hard_limits : dict, optional
        Hard ceilings per limit name (read-only config); default: the definitions' ``hard``.
    stall_threshold : float
        s; a gap longer than this between two evaluations means the monitor itself did not run
        (a scheduling stall of its process). That gap is not counted against the input watchdogs:
        their messages were queued, not missing, and while the monitor is stalled its own
        heartbeat stops, so the driver and the controller withhold torque anyway. A dead input
        still trips its watchdog one timeout after the monitor runs again. A gap longer than the
        limit ``max_monitor_gap`` is itself a fault (901 ``monitor_not_run``, Category 0): the bed
        went unwatched for longer than the monitor's own bound.
    """

    def __init__(self, limits: SafetyLimits, linkage, dynamics, hard_limits: dict[str, float] | None = None,
                 stall_threshold: float = 0.03):
        self._linkage = linkage
        self.stall_threshold = stall_threshold
        self._last_evaluation: float | None = None
        self._dynamics = dynamics
        self.hard_limits = validate_hard_limits(hard_limits or {})
        SafetyLimits.defaults().replaced(dataclasses.asdict(limits), self.hard_limits)  # validates
        self.limits = limits
        self._range = checks.RangeCheck(limits.board_flexion_limit, limits.board_extension_limit,
                                        limits.board_range_margin)
        self._thresholds = {
            "board_speed": checks.ThresholdCheck("E speed", "m/s", limits.max_board_speed),
            "board_acceleration": checks.ThresholdCheck("E acceleration", "m/s^2", limits.max_board_acceleration),
            "commanded_torque": checks.ThresholdCheck("crank torque command", "N*m", limits.max_commanded_torque),
            "measured_torque": checks.ThresholdCheck("measured crank torque", "N*m", limits.max_measured_torque),
            # 105: the time off the window is summed over twice the persistence time, so a
            # setpoint that alternates (samples back in the window among those off it) still
            # trips; sparse samples off it (noise, < half the time) do not.
            "tracking_error": checks.ThresholdCheck("board tracking error", "rad", limits.max_tracking_error,
                                                    persistence_fraction=TRACKING_PERSISTENCE_FRACTION),
            "interaction_torque": checks.ThresholdCheck("interaction torque", "N*m",
                                                        limits.max_interaction_torque),
            "crank_velocity_implausible": checks.ThresholdCheck("crank velocity", "rad/s",
                                                                limits.plausible_crank_velocity),
        }
        self._finite = {name: checks.FiniteCheck(name.replace("_", " ")) for name in WATCHED_INPUTS}
        self._order = {name: checks.TimestampOrderCheck(name.replace("_", " ")) for name in WATCHED_INPUTS}
        self._angle_jump = checks.JumpCheck("crank angle", "rad", limits.plausible_crank_velocity,
                                            limits.crank_angle_jump_tolerance)
        self._velocity_jump = checks.JumpCheck("crank velocity", "rad/s", limits.plausible_crank_acceleration,
                                               limits.crank_velocity_jump_tolerance)
        self._watchdogs = {
            "board_state": checks.Watchdog("board state", limits.board_state_timeout),
            "setpoint": checks.Watchdog("setpoint", limits.setpoint_timeout),
            "torque_command": checks.Watchdog("torque command", limits.torque_command_timeout),
        }
        self._apply_limits(limits)
        self._results: dict[str, CheckResult] = {name: checks.OK_NOT_EVALUATED for name in FAULTS}
        self._since: dict[str, float] = {}
        self._latched: dict[str, ActiveFault] = {}
        self._armed = False
        self._session_state: int | None = None
        self._setpoint: SetpointSample | None = None
        self._events: list[str] = []
        self._verdict: Verdict | None = None
        self.board_motion = (math.nan, math.nan, math.nan)  # last (board angle, E speed, E acceleration)
        self._drive_enabled = False  # the last board state had the drive in Operation enabled

    # ----------------------------------------------------------------- inputs
    def board_state(self, sample: BoardSample, now: float) -> Verdict:
        """A BoardState arrived at ``now``: run every check on the measured state."""
        self._watchdogs["board_state"].feed(now)
        fields = {"stamp": sample.stamp, "crank_angle": sample.crank_angle,
                  "crank_velocity": sample.crank_velocity, "crank_acceleration": sample.crank_acceleration,
                  "measured_torque": sample.measured_torque, "commanded_torque": sample.commanded_torque,
                  **sample.other_fields}
        self._driver_checks(sample)
        if self._plausible("board_state", fields, sample.stamp, sample.received):
            self._results["crank_angle_jump"] = self._angle_jump.update(sample.stamp, sample.crank_angle)
            self._results["crank_velocity_jump"] = self._velocity_jump.update(sample.stamp, sample.crank_velocity)
            self._results["crank_velocity_implausible"] = self._thresholds["crank_velocity_implausible"].update(
                sample.crank_velocity, now)
            self._motion_checks(sample, now)
        return self.evaluate(now)

    def setpoint(self, sample: SetpointSample, now: float) -> Verdict:
        """A TherapySetpoint arrived at ``now``."""
        self._watchdogs["setpoint"].feed(now)
        fields = {"stamp": sample.stamp, "crank_angle": sample.crank_angle, "crank_velocity": sample.crank_velocity,
                  "crank_acceleration": sample.crank_acceleration, "board_angle": sample.board_angle,
                  "board_velocity": sample.board_velocity}
        if self._plausible("setpoint", fields, sample.stamp, sample.received):
            self._setpoint = sample
            self._track(now)
        return self.evaluate(now)

    def torque_command(self, sample: TorqueSample, now: float) -> Verdict:
        """A TorqueCommand arrived at ``now``."""
        self._watchdogs["torque_command"].feed(now)
        fields = {"stamp": sample.stamp, "torque": sample.torque, "feedforward_torque": sample.feedforward_torque,
                  "feedback_torque": sample.feedback_torque}
        if self._plausible("torque_command", fields, sample.stamp, sample.received):
            self._results["commanded_torque"] = self._thresholds["commanded_torque"].update(sample.torque, now)
        return self.evaluate(now)

    def hand_switch(self, pressed: bool, now: float) -> Verdict:
        """The patient's hand switch: ``pressed`` = STOP (latches, Category 1)."""
        self._results["hand_switch"] = (CheckResult(LEVEL_STOP, "hand switch pressed") if pressed
                                        else CheckResult(LEVEL_OK, "hand switch released"))
        return self.evaluate(now)

    def emergency_stop(self, reason: str, now: float) -> Verdict:
        """The therapist's emergency stop: latches a Category 1 STOP at once."""
        text = f"emergency stop requested: {reason or 'no reason given'}"
        previous = self._latched.get("emergency_stop")
        self._latched["emergency_stop"] = ActiveFault(FAULTS["emergency_stop"], LEVEL_STOP, text,
                                                      previous.since if previous else now, True, False)
        self._event(f"STOP latched: 501 emergency_stop: {text}")
        return self.evaluate(now)

    def internal_error(self, text: str, now: float) -> Verdict:
        """The caller failed to evaluate an input (exception): latches a Category 0 STOP."""
        self._latched["monitor_internal_error"] = ActiveFault(FAULTS["monitor_internal_error"], LEVEL_STOP,
                                                              text, now, True, False)
        self._event(f"STOP latched: 900 monitor_internal_error: {text}")
        return self.evaluate(now)

    def session(self, state: int, now: float, state_name: str = "") -> Verdict:
        """SessionStatus.state arrived: tracks whether a session runs; pause -> WARN Category 2."""
        if state != self._session_state:
            self._event(f"session state {state_name or state}")
        self._session_state = state
        if state in (SESSION_PAUSING, SESSION_PAUSED):
            self._results["session_pause"] = CheckResult(LEVEL_WARN, f"session {state_name or state}: "
                                                         "Category 2 stop, power kept")
        else:
            self._results["session_pause"] = CheckResult(LEVEL_OK, f"session {state_name or state}")
        return self.evaluate(now)

    @property
    def session_running(self) -> bool:
        """A session moves the bed (no SessionStatus received yet counts as no session)."""
        return self._session_state in SESSION_ACTIVE_STATES

    # ---------------------------------------------------------------- commands
    def reset(self, reason: str, now: float) -> tuple[bool, str]:
        """Clear the latch; refused, naming every cause, while any STOP cause is present."""
        verdict = self.evaluate(now)
        causes = [f for f in verdict.faults if f.present and f.level == LEVEL_STOP]
        if causes:
            message = "reset refused: cause present: " + "; ".join(
                f"{f.fault.code} {f.fault.name}: {f.text}" for f in causes)
            self._event(message)
            return False, message
        if not self._latched:
            return True, "nothing latched"
        cleared = ", ".join(f"{f.fault.code} {f.fault.name}" for f in self._latched.values())
        self._latched.clear()
        message = f"reset ({reason or 'no reason given'}): cleared {cleared}"
        self._event(message)
        self.evaluate(now)
        return True, message

    def update_limits(self, changes: dict[str, float]) -> tuple[bool, str]:
        """Change limits; narrowing applies at once, widening is refused while a session runs."""
        try:
            new = self.limits.replaced(changes, self.hard_limits)
        except ValueError as error:
            return False, str(error)
        widened = self.limits.widened(new)
        if widened and self.session_running:
            text = ", ".join(f"{name} {getattr(self.limits, name):g} -> {getattr(new, name):g}" for name in widened)
            message = f"refused: widening {text} while a session runs"
            self._event(message)
            return False, message
        changed = [f"{name} {getattr(self.limits, name):g} -> {getattr(new, name):g}"
                   for name in changes if getattr(new, name) != getattr(self.limits, name)]
        self._apply_limits(new)
        self.limits = new
        message = "limits changed: " + (", ".join(changed) or "none")
        self._event(message)
        return True, message

    # ----------------------------------------------------------------- output
    def evaluate(self, now: float) -> Verdict:
        """Update the watchdogs at ``now``, latch new STOPs, and compose the verdict."""
        self._excuse_own_stall(now)
        for name, watchdog in self._watchdogs.items():
            self._results[name + "_watchdog"] = watchdog.update(now)
        faults = []
        for name, result in self._results.items():
            if result.level == LEVEL_OK:
                if name in self._since:
                    del self._since[name]
                continue
            since = self._since.setdefault(name, now)
            latch = result.level == LEVEL_STOP and (self._armed or name in ALWAYS_LATCH)
            if latch and name not in self._latched:
                self._latched[name] = ActiveFault(FAULTS[name], LEVEL_STOP, result.text, since, True, False)
                self._event(f"STOP latched: {FAULTS[name].code} {name}: {result.text}")
            faults.append(ActiveFault(FAULTS[name], result.level, result.text, since,
                                      name in self._latched, True))
        present = {f.fault.name for f in faults}
        faults.extend(dataclasses.replace(f, text=f"latched ({f.text})", present=False)
                      for name, f in self._latched.items() if name not in present)
        stops = [f for f in faults if f.level == LEVEL_STOP]
        if stops:
            level, category = LEVEL_STOP, min(f.fault.category for f in stops)
        elif faults:
            level = LEVEL_WARN
            category = CATEGORY_2 if any(f.fault.category == CATEGORY_2 for f in faults) else CATEGORY_NONE
        else:
            level, category = LEVEL_OK, CATEGORY_NONE
        verdict = Verdict(level, category, bool(self._latched), tuple(sorted(faults, key=lambda f: f.fault.code)))
        if level != LEVEL_STOP and not self._armed:
            self._armed = True
            self._event("armed: every input received, every STOP latches from now on")
        previous = self._verdict
        if previous is None or (previous.level, previous.stop_category) != (level, category):
            self._event(f"safety {verdict.describe()}")
        self._verdict = verdict
        return verdict

    @property
    def verdict(self) -> Verdict | None:
        """The last verdict composed (None before the first evaluation)."""
        return self._verdict

    @property
    def armed(self) -> bool:
        return self._armed

    def reports(self) -> list[tuple[FaultCode, CheckResult, bool]]:
        """Per check: its fault code, its latest result, whether it is latched (for diagnostics)."""
        return [(FAULTS[name], result, name in self._latched) for name, result in self._results.items()]

    def drain_events(self) -> list[str]:
        """Human-readable events since the last call (trips, resets, limit changes, ...)."""
        events, self._events = self._events, []
        return events

    # ---------------------------------------------------------------- helpers
    def _event(self, text: str) -> None:
        self._events.append(text)
        del self._events[:-1000]  # nobody draining must not grow memory without bound

    def _excuse_own_stall(self, now: float) -> None:
        last = self._last_evaluation
        if last is None or now > last:
            self._last_evaluation = now
        gap = now - last if last is not None else 0.0
        bound = self.limits.max_monitor_gap
        if gap > bound:
            self._results["monitor_not_run"] = CheckResult(
                LEVEL_STOP, f"monitor did not run for {gap:.3f} s (bound {bound:g} s)", gap, bound)
        elif self._results["monitor_not_run"].level != LEVEL_OK:
            self._results["monitor_not_run"] = CheckResult(
                LEVEL_OK, f"monitor running (last gap {gap:.3f} s, bound {bound:g} s)", gap, bound)
        if gap > self.stall_threshold:
            for watchdog in self._watchdogs.values():
                watchdog.excuse(last, gap)
            self._event(f"monitor did not run for {gap:.3f} s: not counted against the input watchdogs"
                        + (f"; beyond its bound {bound:g} s: 901 monitor_not_run" if gap > bound else ""))

    def _plausible(self, name: str, fields: dict[str, float], stamp: float, received: float | None = None) -> bool:
        """Finite fields and stamps in order (and not from the future); False means the sample
        must not be used further."""
        finite = self._results[name + "_not_finite"] = self._finite[name].update(fields)
        if finite.level != LEVEL_OK:
            return False
        ordered = self._results[name + "_time_backwards"] = self._order[name].update(stamp, received)
        return ordered.level == LEVEL_OK

    def _driver_checks(self, sample: BoardSample) -> None:
        flags, state = sample.fault_flags, sample.drive_state
        if isinstance(flags, int) and flags >= 0:
            self._results["driver_fault_flags"] = checks.driver_fault_flags_result(flags, sample.last_emcy_code)
        else:
            self._results["driver_fault_flags"] = CheckResult(LEVEL_STOP, f"driver fault flags {flags!r} invalid")
        self._results["drive_fault_state"] = checks.drive_state_result(state)

    def _motion_checks(self, sample: BoardSample, now: float) -> None:
        q, qd, qdd = sample.crank_angle, sample.crank_velocity, sample.crank_acceleration
        try:
            board_angle = float(self._linkage.board_angle(q))
            _, velocity, acceleration = self._linkage.board_point_motion(q, qd, qdd)
            speed = math.hypot(float(velocity[0]), float(velocity[1]))
            acceleration_norm = math.hypot(float(acceleration[0]), float(acceleration[1]))
            model_torque = float(self._dynamics.feedforward_torque(q, qd, qdd))
        except (ValueError, ArithmeticError) as error:
            self._results["kinematics_failed"] = CheckResult(
                LEVEL_STOP, f"linkage model failed at crank angle {q:.4g} rad: {error}", q)
            return
        self._results["kinematics_failed"] = CheckResult(LEVEL_OK, "linkage model evaluated", q)
        self.board_motion = (board_angle, speed, acceleration_norm)
        self._drive_enabled = sample.drive_state == checks.DRIVE_STATE_OPERATION_ENABLED
        self._results["board_range"] = self._range.update(board_angle)
        self._results["board_speed"] = self._thresholds["board_speed"].update(speed, now)
        self._results["board_acceleration"] = self._thresholds["board_acceleration"].update(acceleration_norm, now)
        self._results["measured_torque"] = self._thresholds["measured_torque"].update(sample.measured_torque, now)
        self._track(now)
        interaction = self._thresholds["interaction_torque"]
        if sample.drive_state == checks.DRIVE_STATE_OPERATION_ENABLED:
            self._results["interaction_torque"] = interaction.update(sample.measured_torque - model_torque, now)
        else:
            # Brake holding or ramping down: the model's torque balance does not apply.
            self._results["interaction_torque"] = interaction.idle("drive not in Operation enabled: not evaluated")

    def _track(self, now: float) -> None:
        """Tracking error of the latest setpoint against the latest measured board angle."""
        tracking = self._thresholds["tracking_error"]
        measured = self.board_motion[0]
        if self._setpoint is None or math.isnan(measured):
            self._results["tracking_error"] = tracking.idle("no setpoint and board state yet: not evaluated")
        elif not self._drive_enabled:
            # Brake holding (or ramping down): the board cannot follow, so nothing runs away.
            self._results["tracking_error"] = tracking.idle("drive not in Operation enabled: not evaluated")
        else:
            self._results["tracking_error"] = tracking.update(self._setpoint.board_angle - measured, now)

    def _apply_limits(self, limits: SafetyLimits) -> None:
        self._range.flexion_limit = limits.board_flexion_limit
        self._range.extension_limit = limits.board_extension_limit
        self._range.margin = limits.board_range_margin
        for name, limit, persistence in (
                ("board_speed", limits.max_board_speed, 0.0),
                ("board_acceleration", limits.max_board_acceleration, limits.board_acceleration_persistence),
                ("commanded_torque", limits.max_commanded_torque, 0.0),
                ("measured_torque", limits.max_measured_torque, limits.measured_torque_persistence),
                ("tracking_error", limits.max_tracking_error, limits.tracking_error_persistence),
                ("interaction_torque", limits.max_interaction_torque, limits.interaction_torque_persistence),
                ("crank_velocity_implausible", limits.plausible_crank_velocity, 0.0)):
            check = self._thresholds[name]
            check.limit, check.persistence = limit, persistence
            check.warn_fraction = 1.0 if name == "crank_velocity_implausible" else limits.warn_fraction
        self._angle_jump.max_rate = limits.plausible_crank_velocity
        self._angle_jump.tolerance = limits.crank_angle_jump_tolerance
        self._velocity_jump.max_rate = limits.plausible_crank_acceleration
        self._velocity_jump.tolerance = limits.crank_velocity_jump_tolerance
        self._watchdogs["board_state"].timeout = limits.board_state_timeout
        self._watchdogs["setpoint"].timeout = limits.setpoint_timeout
        self._watchdogs["torque_command"].timeout = limits.torque_command_timeout
