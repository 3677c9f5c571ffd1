"""Therapy session state machine of the trajectory generator (no rclpy).

States (SessionStatus.state)::

    IDLE --start--> WARMUP --(range reached)--> RUNNING --(cycles/duration done, stop)--> RETURNING --> IDLE
                    WARMUP/RUNNING --pause--> PAUSING --> PAUSED --resume--> WARMUP/RUNNING
    any session state --safety STOP--> FAULTED --start (after the safety reset)--> WARMUP
                                       FAULTED --stop--> IDLE

Time: ``now`` is the wall clock (``time.monotonic()``, s). The plan is a list of segments in
profile time; a :class:`~.motion_profile.ProfileClock` maps wall time to profile time. Pause,
stop and load reversal slow the clock down to rate 0 over ``stop_time`` (a smooth stop on the
planned path, IEC 60204-1 Category 2), so the reference never leaves the path and stays C2;
resume ramps the rate back to 1 and the plan continues where it stopped. A late call of
:meth:`Session.sample` samples at the true time: the plan is evaluated, never stepped.

Cycles: a cycle starts at the extension end, moves to the flexion end, holds, moves back to the
extension end and holds. Each cycle is planned when it begins, with the settings of that moment
(so speed and hold changes apply at the next cycle boundary); the range ends move by at most
``range_step_deg`` per cycle towards their target (warm-up, after a load reversal, and when the
range is changed: a ramp). The crank mode follows the range: both ends on the dead centres (full
swing) -> continuous rotation; otherwise oscillating within the stroke the board is on.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from . import motion_profile as mp
from .motion_profile import (CONTINUOUS, OSCILLATING, AcceptedRange, BoardMove, CrankMove, Hold,
                             ProfileClock, Quintic, Reference, StrokeMap, accept_range,
                             check_motion_limits, rest_to_rest, scale_reference)
from .therapy_profiles import READ_ONLY, SESSION_FIXED, SETTINGS, TherapySettings

IDLE, WARMUP, RUNNING, PAUSING, PAUSED, RETURNING, FAULTED = range(7)
STATE_NAMES = ("IDLE", "WARMUP", "RUNNING", "PAUSING", "PAUSED", "RETURNING", "FAULTED")
SESSION_STATES = (WARMUP, RUNNING, PAUSING, PAUSED, RETURNING)

MIN_MOVE_TIME = 0.5          # s, shortest planned move
AT_DEAD_CENTRE = 1e-7        # rad of crank angle
AT_REST = 1e-9               # rad/s
HEADING_FLEXION = (mp.PHASE_TO_FLEXION, mp.PHASE_HOLD_FLEXION)


@dataclass(frozen=True)
class Setpoint:
    """What the node publishes as TherapySetpoint (SI, wall-time derivatives)."""

    crank_angle: float
    crank_velocity: float
    crank_acceleration: float
    board_angle: float
    board_velocity: float
    phase: int
    cycle: int


@dataclass(frozen=True)
class Status:
    """What the node publishes as SessionStatus."""

    state: int
    state_name: str
    profile: str
    crank_mode: str
    cycle: int
    cycles_total: int
    elapsed: float
    remaining: float
    range_flexion: float
    range_extension: float
    last_event: str


@dataclass(frozen=True)
class Result:
    """Outcome of a command or a settings change: success and the reason / message."""

    success: bool
    message: str


class PlanError(ValueError):
    """A motion the limits do not allow; the message says which limit."""


class Session:
    """The session state machine and cycle planner.

    Parameters
    ----------
    linkage : swingboard_dynamics.Linkage
        Kinematics (board-space inverse kinematics, E point motion).
    settings : TherapySettings
        Initial settings; they are validated by :meth:`check_settings` before a start.
    require_safety_ok : bool
        Refuse a start until a safety status OK/WARN has been received.
    """

    def __init__(self, linkage, settings: TherapySettings, require_safety_ok: bool = True):
        self.linkage = linkage
        self.strokes = StrokeMap(linkage)
        self.reach = (self.strokes.board_min, self.strokes.board_max)
        self.settings = settings
        self.require_safety_ok = require_safety_ok
        self.state = IDLE
        self.events: list[str] = []
        self.last_event = ""
        self._measured: float | None = None
        self._bad_measurement = False
        self._safety_stop: bool | None = None
        self._hold: Reference | None = None
        self._clock: ProfileClock | None = None
        self._segments: list = []
        self._index = 0
        self._pending: str | None = None      # what to do when the running rate ramp ends
        self._queued: str | None = None       # a command that waits for the running ramp to end
        self._returning = False
        self._warmed_up = False
        self._target: AcceptedRange | None = None
        self._range: AcceptedRange | None = None          # range of the cycle being run
        self._first_range: AcceptedRange | None = None
        self._reduced_cycles_left = 0
        self._cycle = 0
        self._session_start = 0.0
        self._cycle_duration = 0.0
        self._stop_reason = ""

    # ------------------------------------------------------------------ inputs
    def observe_board(self, crank_angle: float) -> None:
        """Latest measured (unwrapped) crank angle from BoardState; a non-finite one is ignored."""
        if not math.isfinite(crank_angle):
            if not self._bad_measurement:
                self._event(f"ignored a non-finite measured crank angle ({crank_angle!r})")
            self._bad_measurement = True
            return
        self._bad_measurement = False
        self._measured = float(crank_angle)
        if self._hold is None or self.state == FAULTED or (self.state == IDLE and self._safety_stop):
            self._hold = self._reference_at_rest(self._measured)

    def observe_safety(self, stop: bool, reason: str = "") -> None:
        """Latest SafetyStatus verdict: ``stop`` True for level STOP."""
        self._safety_stop = bool(stop)
        if stop and self.state in SESSION_STATES:
            self.fault(reason or "safety STOP")

    @property
    def measured_crank_angle(self) -> float | None:
        """The latest measured crank angle (rad, unwrapped), None before the first board state."""
        return self._measured

    @property
    def safety_ok(self) -> bool:
        """True once the latest safety status was OK or WARN."""
        return self._safety_stop is False

    # ------------------------------------------------------------------ commands
    def start(self, now: float, reason: str = "") -> Result:
        """Start a session from where the board is (IDLE or FAULTED after the safety reset)."""
        if self.state not in (IDLE, FAULTED):
            return Result(False, f"a session is already {STATE_NAMES[self.state]}")
        if self._measured is None:
            return Result(False, "no board state received yet: the crank position is unknown")
        if self._safety_stop or (self.require_safety_ok and self._safety_stop is None):
            return Result(False, "safety status is STOP (or not received): reset the safety "
                                 "monitor first")
        problem = self.check_settings(self.settings)
        if problem:
            return Result(False, problem)
        settings = self.settings
        self._target = self._accepted(settings)
        first = self._scaled_range(self._target, settings.warmup_start_fraction)
        q0 = self._measured
        try:
            segments = self._connector(0.0, q0, self._start_point(q0, first), mp.PHASE_TO_START)
        except PlanError as error:
            return Result(False, f"cannot move to the first position: {error}")
        self._clock = ProfileClock(now, 0.0, 1.0)
        self._segments, self._index = segments or [self._hold_segment(0.0, q0, mp.PHASE_TO_START, 0.0)], 0
        self._range, self._first_range, self._reduced_cycles_left, self._cycle = None, first, 0, 0
        self._pending = self._queued = None
        self._returning = False
        self._warmed_up = first == self._target
        self._session_start = 0.0
        self.state = self._moving_state()
        self._event(f"session started ({settings.profile}, {self._target.mode} target range "
                    f"{self._range_text(self._target)}, warm-up from {self._range_text(first)}"
                    + (f"; {self._target.note}" if self._target.note else "") + ")"
                    + (f": {reason}" if reason else ""))
        return Result(True, "session started")

    def pause(self, now: float, reason: str = "") -> Result:
        if self.state not in (WARMUP, RUNNING):
            return Result(False, f"cannot pause: session is {STATE_NAMES[self.state]}")
        self._request(now, "pause")
        self._event("pausing" + (f": {reason}" if reason else ""))
        return Result(True, "pausing: smooth stop in place")

    def resume(self, now: float, reason: str = "") -> Result:
        if self.state == PAUSING:
            self._queued = "resume"
            self._event("resume requested while pausing" + (f": {reason}" if reason else ""))
            return Result(True, "resuming once the pause has come to rest")
        if self.state != PAUSED:
            return Result(False, f"cannot resume: session is {STATE_NAMES[self.state]}")
        self._clock.ramp_to(now, 1.0, self.settings.stop_time)
        self.state = self._moving_state()
        self._event("resumed" + (f": {reason}" if reason else ""))
        return Result(True, "resumed")

    def stop(self, now: float, reason: str = "") -> Result:
        """End the session: smooth stop on the path, then return to the rest position."""
        if self.state == FAULTED:
            self.state = IDLE
            self._event("fault acknowledged, session ended" + (f": {reason}" if reason else ""))
            return Result(True, "session ended; holding where the board is")
        if self.state == IDLE:
            return Result(False, "no session is running")
        if self.state == RETURNING:
            return Result(False, "already returning to the rest position")
        self._stop_reason = reason or "stop requested"
        if self.state == PAUSED:
            tau = self._clock.at(now)[0]
            self._begin_return(now, tau)
        else:
            self._request(now, "stop")
        self.state = RETURNING
        self._event("stopping, returning to rest" + (f": {reason}" if reason else ""))
        return Result(True, "stopping: returning to the rest position")

    def load_reversal(self, now: float, reason: str = "") -> Result:
        """Patient resistance: stop smoothly, go back, run reduced cycles, widen again."""
        if self.state not in (WARMUP, RUNNING):
            return Result(False, f"no load reversal while {STATE_NAMES[self.state]}")
        if "reversal" in (self._pending, self._queued):
            return Result(False, "a load reversal is already in progress")
        self._request(now, "reversal")
        self._event("load reversal" + (f": {reason}" if reason else ""))
        return Result(True, "load reversal: reversing with a reduced range")

    # ------------------------------------------------------------------ settings
    def update_settings(self, settings: TherapySettings) -> Result:
        """Accept new settings (all checks pass) or refuse them with the reason; nothing changes then."""
        old, new = self.settings.as_dict(), settings.as_dict()
        changed = [name for name in new if new[name] != old[name]]
        for name in changed:
            if SETTINGS[name].applies == READ_ONLY:
                return Result(False, f"{name} is read-only (set it at start-up)")
            if SETTINGS[name].applies == SESSION_FIXED and self.state in SESSION_STATES:
                return Result(False, f"{name} cannot change while a session is "
                                     f"{STATE_NAMES[self.state]}: stop the session first")
        problem = self.check_settings(settings)
        if problem:
            return Result(False, problem)
        self.settings = settings
        if self.state in SESSION_STATES:
            target = self._accepted(settings)
            self._target = target
        if changed:
            self._event("settings changed: " + ", ".join(f"{name}={new[name]!r}" for name in changed))
        return Result(True, "")

    def check_settings(self, settings: TherapySettings) -> str:
        """'' if ``settings`` give a runnable therapy, else the reason naming the limit."""
        accepted = self._accepted(settings)
        if isinstance(accepted, str):
            return accepted
        low, high = max(self.reach[0], settings.envelope[0]), min(self.reach[1], settings.envelope[1])
        if not low <= settings.rest_angle <= high:
            return (f"rest_deg={settings.rest_deg:g} is outside the reach and envelope "
                    f"[{math.degrees(low):+.1f}, {math.degrees(high):+.1f}] deg")
        if settings.speed_mode == "cycle_period":
            moving = settings.cycle_period - settings.hold_flexion - settings.hold_extension
            if moving < 2.0 * MIN_MOVE_TIME:
                return (f"cycle_period={settings.cycle_period:g} s leaves {moving:.2f} s for the two "
                        f"moves after the holds: at least {2 * MIN_MOVE_TIME:g} s needed")
        ranges = [("set range", self._scaled_range(accepted, 1.0)),
                  ("warm-up range", self._scaled_range(accepted, settings.warmup_start_fraction)),
                  ("load-reversal range", self._scaled_range(accepted, settings.reversal_range_fraction))]
        if accepted.mode == CONTINUOUS:  # the widest oscillation before the switch to rotation
            ranges.append(("widest oscillating range", AcceptedRange(*self._inner(), OSCILLATING)))
        for label, cycle_range in ranges:
            start = self._start_point(self.strokes.q_min + 0.5 * self.strokes.rising_length, cycle_range)
            segments = self._cycle_segments(0.0, (start, 0.0, 0.0), cycle_range, settings, 1, False)
            reason = check_motion_limits(segments, self.linkage, settings.limits,
                                         f"{label} {self._range_text(cycle_range)}", settings.stop_time)
            if reason:
                return reason
        return ""

    # ------------------------------------------------------------------ outputs
    def sample(self, now: float) -> Setpoint | None:
        """The reference at wall time ``now``; None until a board state has arrived."""
        if self._hold is None:
            return None
        if self.state in (IDLE, FAULTED):
            return self._hold_setpoint()
        self._finish_ramp(now)
        if self.state in (IDLE, FAULTED):
            return self._hold_setpoint()
        tau, rate, rate_slope = self._clock.at(now)
        self._check_duration(now, tau)
        segment = self._segment_at(tau)
        if segment is None:
            return self._hold_setpoint()
        reference = scale_reference(segment.reference(tau - segment.start_time), rate, rate_slope)
        phase = {PAUSING: mp.PHASE_PAUSING, PAUSED: mp.PHASE_PAUSED}.get(self.state, segment.phase)
        if self._pending in ("stop", "reversal"):
            phase = mp.PHASE_PAUSING
        return Setpoint(reference.crank_angle, reference.crank_velocity, reference.crank_acceleration,
                        reference.board_angle, reference.board_velocity, phase, segment.cycle)

    def status(self, now: float) -> Status:
        settings = self.settings
        shown = self._range or self._first_range or self._accepted_or_none(settings)
        elapsed = remaining = 0.0
        if self.state in SESSION_STATES and self._clock is not None:
            tau = self._clock.at(now)[0]
            elapsed = tau - self._session_start
            remaining = self._remaining(tau, elapsed)
        elif self.state == FAULTED:
            remaining = -1.0
        return Status(self.state, STATE_NAMES[self.state], settings.profile,
                      shown.mode if shown else "", self._cycle, settings.cycles, elapsed, remaining,
                      shown.flexion_end if shown else 0.0, shown.extension_end if shown else 0.0,
                      self.last_event)

    def drain_events(self) -> list[str]:
        events, self.events = self.events, []
        return events

    # ------------------------------------------------------------------ internals: state
    def _event(self, text: str) -> None:
        self.last_event = text
        self.events.append(text)

    def fault(self, reason: str) -> None:
        """Freeze the reference at the measured position and go FAULTED (safety STOP, internal error)."""
        q = self._measured if self._measured is not None else self._hold.crank_angle
        self._hold = self._reference_at_rest(q)
        self._segments, self._index, self._clock = [], 0, None
        self._pending = self._queued = None
        self.state = FAULTED
        self._event(f"FAULTED ({reason}): reference frozen at the measured crank angle {q:.4f} rad")

    def _moving_state(self) -> int:
        return RUNNING if self._warmed_up else WARMUP

    def _request(self, now: float, action: str) -> None:
        """Start the smooth stop for ``action`` now, or after the ramp that is running."""
        if self._clock.ramp_end is not None:
            self._queued = action
            return
        self._pending = action
        self._clock.ramp_to(now, 0.0, self.settings.stop_time)
        if action == "pause":
            self.state = PAUSING
        elif action == "stop":
            self.state = RETURNING

    def _finish_ramp(self, now: float) -> None:
        """Act on a rate ramp that ended before ``now``, as of the moment it ended."""
        end = self._clock.ramp_end
        if end is None or now < end:
            return
        rate = self._clock.target_rate
        tau = self._clock.at(end)[0]
        self._clock.reset(end, tau, rate)
        action, self._pending = self._pending, None
        queued, self._queued = self._queued, None
        if rate == 0.0:  # came to rest on the path
            if "stop" in (action, queued):
                self._begin_return(end, tau)
            elif action == "reversal":
                self._begin_reversal(end, tau)
                if queued == "pause":
                    self._request(end, "pause")
            elif queued == "resume":
                self._clock.ramp_to(end, 1.0, self.settings.stop_time)
                self.state = self._moving_state()
                self._event("resumed")
            else:
                self.state = PAUSED
                self._event("paused")
        elif queued in ("pause", "stop", "reversal"):  # a resume ramp ended
            self._request(end, queued)
        self._finish_ramp(now)

    def _check_duration(self, now: float, tau: float) -> None:
        duration = self.settings.session_duration
        if (duration > 0.0 and self.state in (WARMUP, RUNNING) and self._pending is None
                and tau - self._session_start >= duration):
            self._stop_reason = "session duration reached"
            self._request(now, "stop")
            self.state = RETURNING
            self._event("session duration reached: returning to rest")

    def _remaining(self, tau: float, elapsed: float) -> float:
        settings = self.settings
        if settings.session_duration > 0.0:
            return max(settings.session_duration - elapsed, 0.0)
        if settings.cycles > 0 and self._cycle_duration > 0.0:
            plan_left = max(self._segments[-1].end_time - tau, 0.0) if self._segments else 0.0
            return plan_left + max(settings.cycles - self._cycle, 0) * self._cycle_duration
        return -1.0

    # ------------------------------------------------------------------ internals: plan
    def _segment_at(self, tau: float):
        """The segment covering profile time ``tau``, planning further cycles as needed."""
        while tau >= self._segments[self._index].end_time:
            if self._index + 1 < len(self._segments):
                self._index += 1
                continue
            last = self._segments[self._index]
            if self._returning:
                self._hold = self._reference_at_rest(last.end_state()[0])
                self._segments, self._index, self._clock = [], 0, None
                self._returning = False
                self.state = IDLE
                self._event(f"at rest, session over ({self._stop_reason})")
                return None
            self._plan_next(last.end_time, last.end_state())
        return self._segments[self._index]

    def _plan_next(self, start_time: float, state) -> None:
        settings = self.settings
        self._segments, self._index = self._segments[self._index:], 0
        if settings.cycles and self._cycle >= settings.cycles:
            self._stop_reason = f"{settings.cycles} cycles done"
            self._event(f"{settings.cycles} cycles done: returning to rest")
            self.state = RETURNING
            self._append_return(start_time, state)
            return
        self._cycle += 1
        self._range = self._next_range()
        last = bool(settings.cycles) and self._cycle >= settings.cycles
        try:
            segments = self._fit_cycle(start_time, state, self._range, settings, last)
        except PlanError as error:
            self._cycle -= 1
            self._stop_reason = str(error)
            self._event(f"cycle cannot be planned within the limits ({error}): returning to rest")
            self.state = RETURNING
            self._append_return(start_time, state)
            return
        self._segments.extend(segments)
        self._cycle_duration = segments[-1].end_time - start_time
        if self._range == self._target and not self._warmed_up:
            self._warmed_up = True
            if self.state == WARMUP:
                self.state = RUNNING
                self._event(f"warm-up done at cycle {self._cycle}: full range {self._range_text(self._range)}")

    def _fit_cycle(self, start_time, state, cycle_range, settings, last):
        """The cycle's segments; slowed down (x1.5 per try) if a ramp step breaks a limit."""
        reason = ""
        for attempt in range(8):
            segments = self._cycle_segments(start_time, state, cycle_range, settings, self._cycle,
                                            last, slow=1.5 ** attempt)
            reason = check_motion_limits(segments, self.linkage, settings.limits, "cycle", settings.stop_time)
            if not reason:
                return segments
        raise PlanError(reason)

    def _append_return(self, start_time, state) -> None:
        """Plan the move to the rest position from ``state`` (decelerating first if moving)."""
        q, qd, _ = state
        segments = []
        try:
            if abs(qd) > AT_REST:
                duration = self.settings.stop_time
                segments.append(CrankMove(start_time, Quintic(state, (q + 0.5 * qd * duration, 0.0, 0.0),
                                                              duration),
                                          self.linkage, mp.PHASE_RETURN_TO_REST, self._cycle))
                start_time, q = segments[-1].end_time, segments[-1].end_state()[0]
            segments += self._connector(start_time, q, self._rest_point(q), mp.PHASE_RETURN_TO_REST)
        except PlanError as error:
            self._event(f"return to rest not possible within the limits ({error}): holding in place")
        if not segments:
            segments.append(self._hold_segment(start_time, q, mp.PHASE_RETURN_TO_REST, 0.0))
        self._segments.extend(segments)
        self._returning = True

    def _begin_return(self, now: float, tau: float) -> None:
        """From standstill at profile time ``tau``: replace the plan by the move to rest."""
        q = self._current_crank_angle(tau)
        self._segments, self._index = [], 0
        self._clock.reset(now, tau, 1.0)
        self.state = RETURNING
        self._append_return(tau, (q, 0.0, 0.0))

    def _begin_reversal(self, now: float, tau: float) -> None:
        """From standstill: go back to the end the board came from, then run reduced cycles.

        The move back is a crank move (the crank turns back, also in continuous mode); the
        reduced range (reversal_range_fraction of the set range) then holds for reversal_cycles
        cycles and widens by range_step_deg per cycle."""
        segment = self._segment_at(tau)
        if segment is None:
            return
        heading_flexion = segment.phase in HEADING_FLEXION
        q = segment.crank_state(tau - segment.start_time)[0]
        settings = self.settings
        reduced = self._scaled_range(self._target, min(settings.reversal_range_fraction, 0.999))
        current = self._range or self._first_range
        self._clock.reset(now, tau, 1.0)
        start, _, rising = self.strokes.interval(q)
        if heading_flexion:
            plan = [(current.extension_end, mp.PHASE_TO_EXTENSION, settings.hold_extension)]
        else:
            plan = [(current.flexion_end, mp.PHASE_TO_FLEXION, settings.hold_flexion),
                    (reduced.extension_end, mp.PHASE_TO_EXTENSION, settings.hold_extension)]
        segments, state, time = [], (q, 0.0, 0.0), tau
        for number, (board_target, phase, hold) in enumerate(plan):
            if number == 0:
                target = self.strokes.crank_angle_on_stroke(board_target, start, rising)
                move = self._connector(time, q, target, phase)
            else:
                move = self._move(time, state, board_target, start, rising, settings, phase, self._cycle)
            segments += self._with_hold(move, hold, phase + 1)
            if segments:
                time, state = segments[-1].end_time, segments[-1].end_state()
        self._segments = segments or [self._hold_segment(tau, q, segment.phase, 0.0)]
        self._index = 0
        self._range = reduced
        self._reduced_cycles_left = settings.reversal_cycles
        self._event(f"load reversal: back to the {'extension' if heading_flexion else 'flexion'} end, "
                    f"then range {self._range_text(reduced)} for {settings.reversal_cycles} cycles, "
                    f"then widening")

    def _current_crank_angle(self, tau: float) -> float:
        segment = self._segment_at(tau)
        if segment is None:
            return self._hold.crank_angle
        return segment.crank_state(tau - segment.start_time)[0]

    # ------------------------------------------------------------------ internals: ranges
    def _accepted(self, settings: TherapySettings):
        return accept_range(settings.flexion_end, settings.extension_end, self.reach, settings.envelope,
                            settings.dead_centre_margin, settings.range_limit_policy == "clamp")

    def _accepted_or_none(self, settings):
        accepted = self._accepted(settings)
        return None if isinstance(accepted, str) else accepted

    def _inner(self) -> tuple[float, float]:
        margin = self.settings.dead_centre_margin
        return self.reach[0] + margin, self.reach[1] - margin

    def _scaled_range(self, target: AcceptedRange, fraction: float) -> AcceptedRange:
        """``target`` shrunk about its middle to ``fraction`` (kept inside the dead-centre margin)."""
        if fraction >= 1.0:
            return target
        middle = 0.5 * (target.flexion_end + target.extension_end)
        low, high = self._inner()
        return AcceptedRange(max(middle - fraction * (middle - target.extension_end), low),
                             min(middle + fraction * (target.flexion_end - middle), high), OSCILLATING)

    def _next_range(self) -> AcceptedRange:
        """The next cycle's range: one step (range_step_deg per end) closer to the target."""
        current, target = self._range, self._target
        if current is None:
            return self._first_range
        if self._reduced_cycles_left > 0:
            self._reduced_cycles_left -= 1
            return current
        if current == target:
            return target
        low, high = self._inner()
        step = self.settings.range_step

        def approach(value, goal):
            return min(max(value + max(min(goal - value, step), -step), low), high)

        if target.mode == CONTINUOUS:
            if current.mode == OSCILLATING and current.extension_end <= low and current.flexion_end >= high:
                return target
            return AcceptedRange(approach(current.extension_end, low), approach(current.flexion_end, high),
                                 OSCILLATING)
        return AcceptedRange(approach(current.extension_end, target.extension_end),
                             approach(current.flexion_end, target.flexion_end), OSCILLATING)

    @staticmethod
    def _range_text(cycle_range: AcceptedRange) -> str:
        return (f"[{math.degrees(cycle_range.extension_end):+.1f}, "
                f"{math.degrees(cycle_range.flexion_end):+.1f}] deg")

    # ------------------------------------------------------------------ internals: segments
    def _reference_at_rest(self, crank_angle: float) -> Reference:
        return Reference(crank_angle, 0.0, 0.0, float(self.linkage.board_angle(crank_angle)), 0.0)

    def _hold_setpoint(self) -> Setpoint:
        hold = self._hold
        phase = mp.PHASE_FROZEN if (self.state == FAULTED or self._safety_stop) else mp.PHASE_IDLE
        return Setpoint(hold.crank_angle, 0.0, 0.0, hold.board_angle, 0.0, phase, self._cycle)

    def _hold_segment(self, start_time, crank_angle, phase, duration, cycle=None) -> Hold:
        return Hold(start_time, duration, crank_angle, float(self.linkage.board_angle(crank_angle)), phase,
                    self._cycle if cycle is None else cycle)

    def _start_point(self, crank_angle: float, cycle_range: AcceptedRange) -> float:
        """Crank angle of the first cycle's start (its extension end) on the board's stroke."""
        start, _, rising = self.strokes.interval(crank_angle)
        return self.strokes.crank_angle_on_stroke(cycle_range.extension_end, start, rising)

    def _rest_point(self, crank_angle: float) -> float:
        start, _, rising = self.strokes.interval(crank_angle)
        return self.strokes.crank_angle_on_stroke(self.settings.rest_angle, start, rising)

    def _stroke_time(self, settings: TherapySettings, board_distance: float, slow: float = 1.0) -> float:
        if settings.speed_mode == "cycle_period":
            moving = settings.cycle_period - settings.hold_flexion - settings.hold_extension
            return slow * max(0.5 * moving, MIN_MOVE_TIME)
        return slow * max(board_distance / settings.board_speed, MIN_MOVE_TIME)

    def _connector(self, start_time: float, q0: float, q1: float, phase: int) -> list:
        """Rest-to-rest crank move within one stroke (start, return to rest), within the limits.

        Its duration: the board distance at board_speed_deg_s, and the crank distance at the
        crank speed of the full swing at that board speed; lengthened until E's limits hold."""
        if abs(q1 - q0) < 1e-9:
            return []
        settings = self.settings
        board_distance = abs(float(self.linkage.board_angle(q1)) - float(self.linkage.board_angle(q0)))
        swing_time = (self.reach[1] - self.reach[0]) / settings.board_speed
        duration = max(board_distance / settings.board_speed, abs(q1 - q0) * swing_time / math.pi,
                       2.0 * MIN_MOVE_TIME)
        reason = ""
        for _ in range(10):
            move = CrankMove(start_time, rest_to_rest(q0, q1, duration), self.linkage, phase, self._cycle)
            reason = check_motion_limits([move], self.linkage, settings.limits, "move")
            if not reason:
                return [move]
            duration *= 1.5
        raise PlanError(reason)

    def _move(self, start_time, state, board_target, stroke_start, rising, settings, phase, cycle,
              slow=1.0):
        """A move to ``board_target`` on the given stroke, from ``state`` = (q, qd, qdd).

        Board-space quintic when it starts at rest away from the dead centres; otherwise a crank
        quintic (from a dead centre or while the crank still turns: the board-to-crank mapping is
        singular there)."""
        q, qd, qdd = state
        q_target = self.strokes.crank_angle_on_stroke(board_target, stroke_start, rising)
        board_now = float(self.linkage.board_angle(q))
        low, high = self._inner()
        if abs(qd) > AT_REST:
            duration = 2.0 * abs(q_target - q) / abs(qd)  # a deceleration, no overshoot
            return CrankMove(start_time, Quintic((q, qd, qdd), (q_target, 0.0, 0.0), duration),
                             self.linkage, phase, cycle)
        if not (low - 1e-12 <= board_now <= high + 1e-12 and low <= board_target <= high):
            return self._connector(start_time, q, q_target, phase)
        duration = self._stroke_time(settings, abs(board_target - board_now), slow)
        return BoardMove(start_time, rest_to_rest(board_now, board_target, duration), self.strokes,
                         stroke_start, rising, phase, cycle)

    def _with_hold(self, move, hold_time: float, hold_phase: int) -> list:
        segments = move if isinstance(move, list) else [move]
        if not segments:
            return []
        if hold_time > 0.0:
            last = segments[-1]
            q = last.end_state()[0]
            segments.append(self._hold_segment(last.end_time, q, hold_phase, hold_time, last.cycle))
        return segments

    def _cycle_segments(self, start_time, state, cycle_range, settings, cycle, last, slow=1.0):
        if cycle_range.mode == CONTINUOUS:
            return self._continuous_cycle(start_time, state, settings, cycle, last, slow)
        return self._oscillating_cycle(start_time, state, cycle_range, settings, cycle, slow)

    def _oscillating_cycle(self, start_time, state, cycle_range, settings, cycle, slow):
        q, qd, _ = state
        start, _, rising = self.strokes.interval(q + (1e-6 if abs(qd) > AT_REST else 0.0))
        segments, time = [], start_time
        for board_target, phase, hold in ((cycle_range.flexion_end, mp.PHASE_TO_FLEXION, settings.hold_flexion),
                                          (cycle_range.extension_end, mp.PHASE_TO_EXTENSION,
                                           settings.hold_extension)):
            move = self._move(time, state, board_target, start, rising, settings, phase, cycle, slow)
            segments += self._with_hold(move, hold, phase + 1)
            time, state = segments[-1].end_time, segments[-1].end_state()
        return segments

    def _continuous_cycle(self, start_time, state, settings, cycle, last, slow):
        """Crank turning one way: rising stroke to the flexion dead centre, falling stroke back.

        At the dead centres the crank passes at the speed pi/T (T = one stroke's time; the two
        strokes add up to one turn) when no hold is set there, else it stops for the hold."""
        q, qd, qdd = state
        stroke_time = self._stroke_time(settings, self.reach[1] - self.reach[0], slow)
        pass_speed = math.pi / stroke_time
        segments, time = [], start_time
        dead_centre, is_flexion = self.strokes.next_dead_centre(q)
        if not is_flexion:  # on the falling stroke (after oscillating there): first finish it
            segments.append(CrankMove(time, Quintic((q, qd, qdd), (dead_centre, 0.0, 0.0),
                                                    self._crank_time(q, dead_centre, stroke_time)),
                                      self.linkage, mp.PHASE_TO_EXTENSION, cycle))
            time, (q, qd, qdd) = segments[-1].end_time, segments[-1].end_state()
            dead_centre, is_flexion = self.strokes.next_dead_centre(q)
        flexion_speed = 0.0 if settings.hold_flexion > 0.0 else pass_speed
        segments += self._with_hold(
            CrankMove(time, Quintic((q, qd, qdd), (dead_centre, flexion_speed, 0.0),
                                    self._crank_time(q, dead_centre, stroke_time)),
                      self.linkage, mp.PHASE_TO_FLEXION, cycle),
            settings.hold_flexion, mp.PHASE_HOLD_FLEXION)
        time, (q, qd, qdd) = segments[-1].end_time, segments[-1].end_state()
        extension_dc, _ = self.strokes.next_dead_centre(q)
        extension_speed = 0.0 if (settings.hold_extension > 0.0 or last) else pass_speed
        segments += self._with_hold(
            CrankMove(time, Quintic((q, qd, qdd), (extension_dc, extension_speed, 0.0), stroke_time),
                      self.linkage, mp.PHASE_TO_EXTENSION, cycle),
            settings.hold_extension, mp.PHASE_HOLD_EXTENSION)
        return segments

    def _crank_time(self, q0: float, q1: float, stroke_time: float) -> float:
        """Duration of a crank move over part of a stroke: its crank distance at the full stroke's
        mean crank speed."""
        full = self.strokes.rising_length
        return max(abs(q1 - q0) / full * stroke_time, MIN_MOVE_TIME)
