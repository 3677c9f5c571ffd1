"""The safety monitor's individual checks: each one a threshold, a trip and a clear (no rclpy).

Every check maps to exactly one :class:`FaultCode` (stable numeric code, machine name, stop
category; the table is :data:`FAULTS` and docs/safety.md). A check only reports whether its cause
is present *now* (:class:`CheckResult`); latching, reset and stop-category arbitration live in
:mod:`swingboard_controller.safety_monitor`.

Conventions: SI units, times in seconds on one monotonic clock passed in by the caller (no check
reads a clock itself, so tests inject time). A non-finite value is always a STOP, never a pass:
every comparison here is written so that NaN cannot slip through as "not above the limit".
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass

# Mirrors swingboard_msgs/SafetyStatus (kept here so the logic needs no ROS import; the node tests
# check that they are equal).
LEVEL_OK = 0
LEVEL_WARN = 1
LEVEL_STOP = 2
LEVEL_NAMES = {LEVEL_OK: "OK", LEVEL_WARN: "WARN", LEVEL_STOP: "STOP"}

CATEGORY_0 = 0      # torque off at once
CATEGORY_1 = 1      # controlled ramp to standstill (drive quick stop), then torque off
CATEGORY_2 = 2      # controlled stop, power kept (generator's smooth stop): never a STOP
CATEGORY_NONE = 255


@dataclass(frozen=True)
class FaultCode:
    """A fault the monitor can report.

    Parameters
    ----------
    code : int
        Stable numeric code (never reused; documented in docs/safety.md).
    name : str
        Short machine name, also the diagnostic status name.
    category : int
        Stop category a STOP of this fault requests (``CATEGORY_0``/``1``), or ``CATEGORY_2``
        for a WARN-only condition.
    summary : str
        One line saying what the fault means.
    """

    code: int
    name: str
    category: int
    summary: str


def _faults(*entries):
    return {entry.name: entry for entry in (FaultCode(*fields) for fields in entries)}


FAULTS: dict[str, FaultCode] = _faults(
    # Motion limits (Category 1: the drive ramps to standstill, then disables).
    (100, "board_range", CATEGORY_1, "board angle outside the range envelope plus its margin"),
    (101, "board_speed", CATEGORY_1, "speed of board point E above its limit"),
    (102, "board_acceleration", CATEGORY_1, "acceleration of board point E above its limit"),
    (103, "commanded_torque", CATEGORY_1, "crank torque command above its limit"),
    (104, "measured_torque", CATEGORY_1, "measured crank torque above its limit"),
    (105, "tracking_error", CATEGORY_1, "board angle off its setpoint beyond the window"),
    (106, "interaction_torque", CATEGORY_1, "patient interaction torque above its limit"),
    # Plausibility (Category 0: the data cannot be trusted, torque off at once).
    (200, "board_state_not_finite", CATEGORY_0, "board state carries NaN or infinity"),
    (201, "setpoint_not_finite", CATEGORY_0, "setpoint carries NaN or infinity"),
    (202, "torque_command_not_finite", CATEGORY_0, "torque command carries NaN or infinity"),
    (210, "board_state_time_backwards", CATEGORY_0, "board state stamp earlier than the previous one"),
    (211, "setpoint_time_backwards", CATEGORY_0, "setpoint stamp earlier than the previous one"),
    (212, "torque_command_time_backwards", CATEGORY_0, "torque command stamp earlier than the previous one"),
    (220, "crank_angle_jump", CATEGORY_0, "crank angle jumped more than the crank can move"),
    (221, "crank_velocity_jump", CATEGORY_0, "crank velocity jumped more than the crank can accelerate"),
    (222, "crank_velocity_implausible", CATEGORY_0, "crank velocity beyond what the machine can reach"),
    (230, "kinematics_failed", CATEGORY_0, "the linkage model could not evaluate the measured state"),
    # The driver's own faults (Category 0).
    (300, "driver_fault_flags", CATEGORY_0, "the driver reports latched faults (BoardState.fault_flags)"),
    (301, "drive_fault_state", CATEGORY_0, "the drive is in Fault or Fault reaction active"),
    # Watchdogs on the inputs (Category 0: a dead input means nobody watches that signal).
    (400, "board_state_watchdog", CATEGORY_0, "no board state within its timeout"),
    (401, "setpoint_watchdog", CATEGORY_0, "no setpoint within its timeout"),
    (402, "torque_command_watchdog", CATEGORY_0, "no torque command within its timeout"),
    # Emergency stops (Category 1).
    (500, "hand_switch", CATEGORY_1, "the patient pressed the hand switch"),
    (501, "emergency_stop", CATEGORY_1, "emergency stop requested over the service"),
    # Category 2 (WARN only: the generator's smooth stop, power kept).
    (600, "session_pause", CATEGORY_2, "session pausing or paused (Category 2 stop, power kept)"),
    # The monitor itself.
    (900, "monitor_internal_error", CATEGORY_0, "the safety monitor failed to evaluate an input"),
    (901, "monitor_not_run", CATEGORY_0, "the safety monitor itself did not run for longer than its bound "
     "(its process starved or stopped)"),
)
FAULTS_BY_CODE: dict[int, FaultCode] = {fault.code: fault for fault in FAULTS.values()}


@dataclass(frozen=True)
class CheckResult:
    """What one check says about its latest input.

    ``level`` is LEVEL_OK, LEVEL_WARN or LEVEL_STOP; ``text`` names the measured value and the
    limit; ``value``/``limit`` are the numbers (NaN when not applicable).
    """

    level: int
    text: str
    value: float = math.nan
    limit: float = math.nan


OK_NOT_EVALUATED = CheckResult(LEVEL_OK, "not evaluated yet")


def _finite(value: float) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


class ThresholdCheck:
    """|value| must stay at or below ``limit``; STOP once it has been above for ``persistence`` s.

    Above ``warn_fraction * limit`` (or above the limit while the persistence time runs) is WARN.
    Clears (OK) as soon as the value is back at or below the limit.

    Parameters
    ----------
    label : str
        What the value is, for the text (e.g. "E speed").
    unit : str
        Unit of value and limit, for the text.
    limit : float
        Largest allowed magnitude, > 0.
    persistence : float
        s the value must stay above the limit before the check trips (0 = at once); filters
        single-sample noise of estimated signals (acceleration, interaction torque).
    warn_fraction : float
        Fraction of the limit above which the check warns, in (0, 1].
    persistence_fraction : float
        1 (default): the value must stay above without a break for ``persistence`` s; any sample
        at or below the limit restarts the time. Below 1: the time above is summed (each sample
        held until the next) over the last ``persistence / persistence_fraction`` s, and the check
        trips, while the value is above, once that sum reaches ``persistence``: a value above
        all the time trips after ``persistence`` s as before, but samples within the limit
        scattered among those above no longer keep it from ever tripping, while sparse samples
        above (less than ``persistence_fraction`` of the time) never trip it.
    """

    def __init__(self, label: str, unit: str, limit: float, persistence: float = 0.0,
                 warn_fraction: float = 0.9, persistence_fraction: float = 1.0):
        if not 0.0 < persistence_fraction <= 1.0:
            raise ValueError(f"persistence_fraction {persistence_fraction} is not in (0, 1]")
        self.label = label
        self.unit = unit
        self.limit = limit
        self.persistence = persistence
        self.warn_fraction = warn_fraction
        self.persistence_fraction = persistence_fraction
        self._above_since: float | None = None
        self._spans: collections.deque = collections.deque()   # [start, end] s above (fraction < 1)
        self._last: tuple[float, bool] | None = None           # (time, above) of the latest sample
        self.result = OK_NOT_EVALUATED

    def idle(self, text: str) -> CheckResult:
        """The value cannot be judged now (e.g. drive disabled): OK with ``text``, persistence reset."""
        self._above_since, self._last = None, None
        self._spans.clear()
        self.result = CheckResult(LEVEL_OK, text, math.nan, self.limit)
        return self.result

    def _time_above(self, above: bool, now: float) -> float:
        """persistence_fraction < 1: record this sample, return the time above (s) in the span."""
        spans, last = self._spans, self._last
        if last is not None and last[1] and now >= last[0]:
            if spans and spans[-1][1] == last[0]:
                spans[-1][1] = now                 # still above: the span goes on
            else:
                spans.append([last[0], now])
        self._last = (now, above)
        start = now - self.persistence / self.persistence_fraction
        while spans and spans[0][1] <= start:
            spans.popleft()
        return sum(end - max(begin, start) for begin, end in spans)

    def update(self, value: float, now: float) -> CheckResult:
        """Judge ``value`` (sign ignored) measured at ``now`` (s)."""
        if not _finite(value):
            self._above_since = None
            self.result = CheckResult(LEVEL_STOP, f"{self.label} is {value} (not finite)", value, self.limit)
            return self.result
        magnitude = abs(value)
        spanned = self.persistence_fraction < 1.0
        if magnitude <= self.warn_fraction * self.limit:
            # The common case at 1 kHz: no number formatting (diagnostics show value and limit).
            self._above_since = None
            if spanned and (self._spans or (self._last is not None and self._last[1])):
                self._time_above(False, now)
            else:
                self._last = (now, False)
            self.result = CheckResult(LEVEL_OK, self.label + " within its limit", magnitude, self.limit)
            return self.result
        text = f"{self.label} {magnitude:.4g} {self.unit} (limit {self.limit:.4g} {self.unit})"
        if spanned:
            above = magnitude > self.limit
            held = self._time_above(above, now)
            level = LEVEL_STOP if above and held >= self.persistence - 1e-9 else LEVEL_WARN
            if above and level == LEVEL_WARN:
                text += (f", above for {held:.3f} s of {self.persistence:.3f} s in the last "
                         f"{self.persistence / self.persistence_fraction:.3f} s")
        elif magnitude > self.limit:
            if self._above_since is None:
                self._above_since = now
            held = now - self._above_since
            level = LEVEL_STOP if held >= self.persistence else LEVEL_WARN
            if level == LEVEL_WARN:
                text += f", above for {held:.3f} s of {self.persistence:.3f} s"
        else:
            self._above_since = None
            level = LEVEL_WARN
        self.result = CheckResult(level, text, magnitude, self.limit)
        return self.result


class RangeCheck:
    """Board angle envelope: WARN outside [-extension, flexion], STOP beyond it by more than ``margin``.

    Parameters
    ----------
    flexion_limit : float
        rad, largest allowed board angle (flexion, > 0).
    extension_limit : float
        rad, magnitude of the most negative allowed board angle (extension, > 0).
    margin : float
        rad beyond the envelope tolerated as WARN before the check trips.
    """

    def __init__(self, flexion_limit: float, extension_limit: float, margin: float):
        self.flexion_limit = flexion_limit
        self.extension_limit = extension_limit
        self.margin = margin
        self.result = OK_NOT_EVALUATED

    def update(self, board_angle: float) -> CheckResult:
        """Judge a board angle (rad, + = flexion)."""
        low, high = -self.extension_limit, self.flexion_limit
        if not _finite(board_angle):
            self.result = CheckResult(LEVEL_STOP, f"board angle is {board_angle} (not finite)", board_angle)
            return self.result
        beyond = max(board_angle - high, low - board_angle, 0.0)
        if beyond == 0.0:
            self.result = CheckResult(LEVEL_OK, "board angle within the envelope", board_angle,
                                      high if board_angle > 0 else low)
            return self.result
        text = (f"board angle {math.degrees(board_angle):.2f} deg (envelope "
                f"{math.degrees(low):.2f}..{math.degrees(high):.2f} deg, margin "
                f"{math.degrees(self.margin):.2f} deg)")
        level = LEVEL_STOP if beyond > self.margin else LEVEL_WARN
        self.result = CheckResult(level, text, board_angle, high if board_angle > 0 else low)
        return self.result


class FiniteCheck:
    """Every field of one input message must be finite (NaN or inf -> STOP)."""

    def __init__(self, label: str):
        self.label = label
        self.result = OK_NOT_EVALUATED

    def update(self, fields: dict[str, float]) -> CheckResult:
        try:  # fast path: a NaN or inf anywhere makes the sum non-finite
            total_finite = math.isfinite(sum(fields.values()))
        except TypeError:
            total_finite = False
        bad = [] if total_finite else [f"{name}={value}" for name, value in fields.items() if not _finite(value)]
        if bad:
            self.result = CheckResult(LEVEL_STOP, f"{self.label}: not finite: {', '.join(bad)}")
        else:
            self.result = CheckResult(LEVEL_OK, f"{self.label}: all fields finite")
        return self.result


MAX_STAMP_AHEAD = 1.0   # s a header stamp may be ahead of the receiver's clock (same host, or /clock lag)


class TimestampOrderCheck:
    """Header stamps of one input must not go backwards (equal stamps are accepted).

    The reference is the latest stamp seen, so after one stamp from the future every earlier one
    trips until time has caught up: the data cannot be ordered, so they are not trusted.
    """

    def __init__(self, label: str):
        self.label = label
        self.latest: float | None = None
        self.result = OK_NOT_EVALUATED

    def update(self, stamp: float, reference: float | None = None,
               max_ahead: float = MAX_STAMP_AHEAD) -> CheckResult:
        """Judge a header stamp (s). Returns STOP for a non-finite or earlier stamp, and for one
        more than ``max_ahead`` ahead of ``reference`` (the receiver's clock of the same time base
        at reception, when known): such a stamp is rejected and not taken as the latest, so one
        message from the future does not make every later, correct one look backwards.
        """
        if not _finite(stamp):
            self.result = CheckResult(LEVEL_STOP, f"{self.label} stamp is {stamp}", stamp)
        elif reference is not None and _finite(reference) and stamp - reference > max_ahead:
            self.result = CheckResult(LEVEL_STOP, f"{self.label} stamp {stamp - reference:.3f} s in the future "
                                      f"(bound {max_ahead:g} s): rejected", stamp, reference + max_ahead)
        elif self.latest is not None and stamp < self.latest:
            self.result = CheckResult(LEVEL_STOP, f"{self.label} stamp went back by "
                                      f"{self.latest - stamp:.6f} s", stamp, self.latest)
        else:
            self.latest = stamp
            self.result = CheckResult(LEVEL_OK, f"{self.label} stamps in order", stamp)
        return self.result


class JumpCheck:
    """A signal may change between two samples by at most ``max_rate * dt + tolerance``.

    Parameters
    ----------
    label, unit : str
        For the text.
    max_rate : float
        Largest plausible rate of change (unit/s), e.g. the crank's top speed for the crank angle.
    tolerance : float
        Allowed change on top (unit): measurement noise and stamp jitter.
    """

    def __init__(self, label: str, unit: str, max_rate: float, tolerance: float):
        self.label = label
        self.unit = unit
        self.max_rate = max_rate
        self.tolerance = tolerance
        self._previous: tuple[float, float] | None = None
        self.result = OK_NOT_EVALUATED

    def update(self, stamp: float, value: float) -> CheckResult:
        """Judge ``value`` at header time ``stamp`` (s) against the previous finite sample."""
        if not (_finite(stamp) and _finite(value)):
            self.result = CheckResult(LEVEL_STOP, f"{self.label} sample not finite", value)
            return self.result
        if self._previous is None or stamp < self._previous[0]:
            # First sample, or out of order (TimestampOrderCheck reports that): restart from here.
            self._previous = (stamp, value)
            self.result = CheckResult(LEVEL_OK, f"{self.label}: no previous sample", value)
            return self.result
        previous_stamp, previous_value = self._previous
        change = abs(value - previous_value)
        allowed = self.max_rate * (stamp - previous_stamp) + self.tolerance
        self._previous = (stamp, value)
        if change <= allowed:
            self.result = CheckResult(LEVEL_OK, self.label + " change plausible", change, allowed)
        else:
            self.result = CheckResult(LEVEL_STOP, f"{self.label} changed {change:.4g} {self.unit} in "
                                      f"{stamp - previous_stamp:.4g} s (plausible {allowed:.4g} {self.unit})",
                                      change, allowed)
        return self.result


# BoardState.fault_flags bits, named for the text (values from swingboard_msgs/BoardState.msg).
DRIVER_FAULT_BITS = {
    1: "DRIVE_HEARTBEAT_LOST", 2: "MASTER_HEARTBEAT_LOST", 4: "SYNC_LOST", 8: "EMCY",
    16: "BUS_ERROR", 32: "STALE_FEEDBACK", 64: "OVER_SPEED", 128: "OVER_TORQUE",
    256: "FOLLOWING_ERROR", 512: "ENABLE_TIMEOUT", 1024: "DRIVE_FAULT",
}
DRIVE_STATE_FAULT_REACTION_ACTIVE = 6
DRIVE_STATE_FAULT = 7
DRIVE_STATE_OPERATION_ENABLED = 4


def driver_fault_flags_result(fault_flags: int, last_emcy_code: int = 0) -> CheckResult:
    """STOP while any driver fault bit is set; the text names the bits (and the last EMCY code)."""
    if fault_flags == 0:
        return CheckResult(LEVEL_OK, "no driver faults", 0.0)
    names = [name for bit, name in DRIVER_FAULT_BITS.items() if fault_flags & bit]
    unknown = fault_flags & ~sum(DRIVER_FAULT_BITS)
    if unknown:
        names.append(f"unknown bits 0x{unknown:x}")
    text = f"driver faults 0x{fault_flags:x}: {', '.join(names)}"
    if last_emcy_code:
        text += f" (last EMCY 0x{last_emcy_code:04x})"
    return CheckResult(LEVEL_STOP, text, float(fault_flags))


def drive_state_result(drive_state: int) -> CheckResult:
    """STOP while the CiA 402 drive is in Fault reaction active or Fault."""
    if drive_state in (DRIVE_STATE_FAULT, DRIVE_STATE_FAULT_REACTION_ACTIVE):
        name = "Fault" if drive_state == DRIVE_STATE_FAULT else "Fault reaction active"
        return CheckResult(LEVEL_STOP, f"drive state {name}", float(drive_state))
    return CheckResult(LEVEL_OK, f"drive state {drive_state}", float(drive_state))


class Watchdog:
    """One input topic must deliver a message at least every ``timeout`` s (monitor's clock).

    Before the first message it reports STOP "not yet received" (the start-up rule).
    """

    def __init__(self, label: str, timeout: float):
        self.label = label
        self.timeout = timeout
        self.last_received: float | None = None
        self.result = CheckResult(LEVEL_STOP, f"{label} not yet received")

    def feed(self, now: float) -> None:
        """A message arrived at ``now`` (s, monitor's monotonic clock)."""
        if self.last_received is None or now > self.last_received:
            self.last_received = now

    def excuse(self, start: float, duration: float) -> None:
        """Do not count ``duration`` s from ``start`` against this input (the monitor itself stalled)."""
        if self.last_received is not None and self.last_received <= start:
            self.last_received += duration

    def update(self, now: float) -> CheckResult:
        if self.last_received is None:
            self.result = CheckResult(LEVEL_STOP, f"{self.label} not yet received", math.inf, self.timeout)
            return self.result
        age = now - self.last_received
        if age > self.timeout:
            self.result = CheckResult(LEVEL_STOP, f"no {self.label} for {age:.3f} s (timeout "
                                      f"{self.timeout:.3f} s)", age, self.timeout)
        else:
            self.result = CheckResult(LEVEL_OK, self.label + " within its timeout", age, self.timeout)
        return self.result

    @property
    def received(self) -> bool:
        return self.last_received is not None
