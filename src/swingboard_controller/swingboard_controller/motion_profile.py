"""Board-angle motion primitives of the therapy trajectory generator (no rclpy).

Conventions
-----------
* Board angle ``b``: rad from the board's neutral, + = flexion (swingboard_dynamics' convention).
  The flexion end of a range is the larger board angle, the extension end the smaller one.
* Crank angle ``q``: rad, unwrapped (continuous rotation keeps increasing).
* Profile time ``tau``: s, the time the profile is planned in. The session maps the wall clock
  (``time.monotonic()``) to profile time through a :class:`ProfileClock`; pausing slows the
  profile clock down to rate 0, so the reference never leaves the planned path.

Building blocks
---------------
* :class:`Quintic`: a quintic polynomial joining two (position, velocity, acceleration) states,
  so consecutive pieces are C2 and the jerk is bounded. Used in board angle (oscillating crank
  within one stroke) and in crank angle (continuous rotation, and any move that starts or ends
  at a dead centre, where the board-to-crank mapping is singular).
* :class:`BoardMove`, :class:`CrankMove`, :class:`Hold`: timed segments that turn a profile time
  into a crank reference with swingboard_dynamics' kinematics (never re-derived here).
* :class:`StrokeMap`: the two strokes of the crank-rocker (board rising / falling with
  increasing crank angle) in unwrapped crank angle.
* :func:`check_motion_limits`: samples segments and measures board point E's speed, acceleration
  and jerk with ``Linkage.board_point_motion`` / ``board_point_jerk``.
* :func:`accept_range`: the accepted range = request ∩ mechanism reach ∩ configured envelope.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

TWO_PI = 2.0 * math.pi
STANDARD_GRAVITY = 9.80665  # m/s^2

# TherapySetpoint.phase values (kept numeric so this module needs no message import).
PHASE_IDLE = 0
PHASE_TO_START = 1
PHASE_TO_FLEXION = 2
PHASE_HOLD_FLEXION = 3
PHASE_TO_EXTENSION = 4
PHASE_HOLD_EXTENSION = 5
PHASE_RETURN_TO_REST = 6
PHASE_PAUSING = 7
PHASE_PAUSED = 8
PHASE_FROZEN = 9

CONTINUOUS = "continuous"
OSCILLATING = "oscillating"


class Quintic:
    """Quintic polynomial ``p(t)``, ``0 <= t <= duration``, with given boundary states.

    Parameters
    ----------
    start, end : tuple of float
        (position, velocity, acceleration) at ``t = 0`` and at ``t = duration``, in the units
        of the coordinate (rad, rad/s, rad/s^2 for angles).
    duration : float
        s, > 0.
    """

    __slots__ = ("duration", "_c")

    def __init__(self, start, end, duration: float):
        if not duration > 0.0:
            raise ValueError(f"move duration must be positive, got {duration}")
        p0, v0, a0 = (float(x) for x in start)
        p1, v1, a1 = (float(x) for x in end)
        t = float(duration)
        h = p1 - p0
        self.duration = t
        self._c = (
            p0, v0, 0.5 * a0,
            (20.0 * h - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t * t) / (2.0 * t ** 3),
            (-30.0 * h + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t * t) / (2.0 * t ** 4),
            (12.0 * h - 6.0 * (v1 + v0) * t + (a1 - a0) * t * t) / (2.0 * t ** 5),
        )

    def evaluate(self, t: float) -> tuple[float, float, float, float]:
        """(position, velocity, acceleration, jerk) at ``t``, clamped to [0, duration]."""
        t = min(max(t, 0.0), self.duration)
        c0, c1, c2, c3, c4, c5 = self._c
        p = c0 + t * (c1 + t * (c2 + t * (c3 + t * (c4 + t * c5))))
        v = c1 + t * (2.0 * c2 + t * (3.0 * c3 + t * (4.0 * c4 + t * 5.0 * c5)))
        a = 2.0 * c2 + t * (6.0 * c3 + t * (12.0 * c4 + t * 20.0 * c5))
        j = 6.0 * c3 + t * (24.0 * c4 + t * 60.0 * c5)
        return p, v, a, j


def rest_to_rest(start: float, end: float, duration: float) -> Quintic:
    """The minimum-jerk move from rest to rest (peak speed 1.875 x mean, peak accel 5.77 h/T^2)."""
    return Quintic((start, 0.0, 0.0), (end, 0.0, 0.0), duration)


@dataclass(frozen=True)
class Reference:
    """A crank and board reference at one instant, derivatives with respect to profile time."""

    crank_angle: float           # rad, unwrapped
    crank_velocity: float        # rad/s
    crank_acceleration: float    # rad/s^2
    board_angle: float           # rad from neutral, + = flexion
    board_velocity: float        # rad/s


class StrokeMap:
    """The crank-rocker's two strokes in unwrapped crank angle.

    With increasing crank angle the board rises from its minimum (extension dead centre, crank
    angle ``q_min + 2 pi k``) to its maximum (flexion dead centre) on the *rising* stroke and falls
    back on the *falling* stroke. ``stroke_name`` maps them to the names
    ``Linkage.crank_angle_for_board_angle`` uses ("forward" / "return"), found by asking it.
    """

    def __init__(self, linkage):
        self.linkage = linkage
        self.board_min, self.board_max = (float(x) for x in linkage.board_angle_limits())
        q_min, q_max = (float(x) for x in linkage.dead_centre_crank_angles())
        self.q_min = q_min
        self.rising_length = (q_max - q_min) % TWO_PI
        middle = 0.5 * (self.board_min + self.board_max)
        forward = float(linkage.crank_angle_for_board_angle(middle, "forward"))
        rising_is_forward = ((forward - q_min) % TWO_PI) < self.rising_length
        self.stroke_name = {True: "forward" if rising_is_forward else "return",
                            False: "return" if rising_is_forward else "forward"}

    def interval(self, crank_angle: float, rising: bool | None = None) -> tuple[float, float, bool]:
        """(start, end, rising) of the stroke containing ``crank_angle`` (unwrapped, start <= q <= end).

        On a dead centre (within 1e-9 rad) both strokes touch it: ``rising`` picks one."""
        eps = 1e-9
        turn_start = self.q_min + TWO_PI * math.floor((crank_angle - self.q_min) / TWO_PI)
        offset = crank_angle - turn_start
        if offset > TWO_PI - eps:
            turn_start, offset = turn_start + TWO_PI, offset - TWO_PI
        on_extension = abs(offset) < eps
        on_flexion = abs(offset - self.rising_length) < eps
        if rising is None or not (on_extension or on_flexion):
            rising = offset < self.rising_length
        if rising:
            return turn_start, turn_start + self.rising_length, True
        if on_extension:
            turn_start -= TWO_PI  # the falling stroke that ends on this dead centre
        return turn_start + self.rising_length, turn_start + TWO_PI, False

    def crank_angle_on_stroke(self, board_angle: float, stroke_start: float, rising: bool) -> float:
        """Unwrapped crank angle of ``board_angle`` on the stroke starting at ``stroke_start``."""
        if board_angle >= self.board_max:
            return stroke_start + (self.rising_length if rising else 0.0)
        if board_angle <= self.board_min:
            return stroke_start + (0.0 if rising else TWO_PI - self.rising_length)
        base = float(self.linkage.crank_angle_for_board_angle(board_angle, self.stroke_name[rising]))
        return stroke_start + (base - stroke_start) % TWO_PI

    def next_dead_centre(self, crank_angle: float) -> tuple[float, bool]:
        """(unwrapped crank angle, is_flexion) of the first dead centre strictly ahead (+ crank)."""
        start, end, rising = self.interval(crank_angle)
        if end - crank_angle < 1e-9:
            return self.next_dead_centre(end + 1e-6)
        return end, rising


class Segment:
    """A timed piece of the profile: ``start_time`` (profile time, s), ``duration`` (s), phase, cycle."""

    __slots__ = ("start_time", "duration", "phase", "cycle")

    def __init__(self, start_time: float, duration: float, phase: int, cycle: int):
        self.start_time = start_time
        self.duration = duration
        self.phase = phase
        self.cycle = cycle

    @property
    def end_time(self) -> float:
        return self.start_time + self.duration

    def reference(self, local_time: float) -> Reference:  # pragma: no cover - abstract
        raise NotImplementedError

    def crank_state(self, local_time: float) -> tuple[float, float, float, float]:
        """(q, qd, qdd, qddd) for the limit check."""
        raise NotImplementedError  # pragma: no cover - abstract

    def end_state(self) -> tuple[float, float, float]:
        """(q, qd, qdd) at the segment's end, for joining the next segment."""
        q, qd, qdd, _ = self.crank_state(self.duration)
        return q, qd, qdd


class BoardMove(Segment):
    """A quintic in board angle on one stroke (oscillating crank); crank via board-space IK.

    Both ends must lie strictly inside the mechanism's reach: at a dead centre the mapping from
    board motion to crank motion is singular.
    """

    __slots__ = ("quintic", "strokes", "stroke_start", "rising", "_stroke")

    def __init__(self, start_time, quintic: Quintic, strokes: StrokeMap, stroke_start: float,
                 rising: bool, phase: int, cycle: int):
        super().__init__(start_time, quintic.duration, phase, cycle)
        self.quintic = quintic
        self.strokes = strokes
        self.stroke_start = stroke_start
        self.rising = rising
        self._stroke = strokes.stroke_name[rising]

    def _crank(self, b, bd, bdd):
        q, qd, qdd = self.strokes.linkage.crank_motion_for_board_motion(b, bd, bdd, self._stroke)
        return self.stroke_start + (float(q) - self.stroke_start) % TWO_PI, float(qd), float(qdd)

    def reference(self, local_time):
        b, bd, bdd, _ = self.quintic.evaluate(local_time)
        q, qd, qdd = self._crank(b, bd, bdd)
        return Reference(q, qd, qdd, b, bd)

    def crank_state(self, local_time):
        b, bd, bdd, bddd = self.quintic.evaluate(local_time)
        q, qd, qdd = self._crank(b, bd, bdd)
        r1, r2, r3 = (float(x) for x in self.strokes.linkage.rocker_derivatives(q))
        # Third-order chain rule of b(q(t)), solved for q''' with the dynamics package's derivatives.
        qddd = (bddd - r3 * qd ** 3 - 3.0 * r2 * qd * qdd) / r1
        return q, qd, qdd, qddd


class CrankMove(Segment):
    """A quintic in crank angle (continuous rotation, or a move touching a dead centre)."""

    __slots__ = ("quintic", "linkage")

    def __init__(self, start_time, quintic: Quintic, linkage, phase: int, cycle: int):
        super().__init__(start_time, quintic.duration, phase, cycle)
        self.quintic = quintic
        self.linkage = linkage

    def reference(self, local_time):
        q, qd, qdd, _ = self.quintic.evaluate(local_time)
        rocker_rate = float(self.linkage.rocker_derivatives(q)[0])
        return Reference(q, qd, qdd, float(self.linkage.board_angle(q)), rocker_rate * qd)

    def crank_state(self, local_time):
        return self.quintic.evaluate(local_time)


class Hold(Segment):
    """Standing still at one crank angle (holds at the ends, idle, paused in place)."""

    __slots__ = ("crank_angle", "board_angle")

    def __init__(self, start_time, duration, crank_angle: float, board_angle: float, phase: int,
                 cycle: int):
        super().__init__(start_time, duration, phase, cycle)
        self.crank_angle = crank_angle
        self.board_angle = board_angle

    def reference(self, local_time):
        return Reference(self.crank_angle, 0.0, 0.0, self.board_angle, 0.0)

    def crank_state(self, local_time):
        return self.crank_angle, 0.0, 0.0, 0.0


@dataclass(frozen=True)
class MotionLimits:
    """Limits on board point E (the paper's margins): speed m/s, acceleration m/s^2, jerk m/s^3."""

    speed: float = 1.0
    acceleration: float = 0.5 * STANDARD_GRAVITY
    jerk: float = 100.0


@dataclass(frozen=True)
class MotionPeaks:
    """Peak magnitudes of board point E over the sampled segments, and where (profile time, s)."""

    speed: float
    acceleration: float
    jerk: float
    speed_time: float
    acceleration_time: float
    jerk_time: float

    def violation(self, limits: MotionLimits, what: str = "profile") -> str | None:
        """The first limit these peaks break, as a reason naming value and limit; None if none."""
        for name, peak, limit, unit, at in (
                ("speed", self.speed, limits.speed, "m/s", self.speed_time),
                ("acceleration", self.acceleration, limits.acceleration, "m/s^2", self.acceleration_time),
                ("jerk", self.jerk, limits.jerk, "m/s^3", self.jerk_time)):
            if not peak < limit:
                return (f"{what}: board point E {name} {peak:.3g} {unit} at t={at:.2f} s "
                        f"exceeds the limit {limit:g} {unit}")
        return None

    def with_time_scaling(self, rate_slope: float, rate_curvature: float) -> "MotionPeaks":
        """Bounds when the profile clock runs at a rate r in [0, 1] with |r'| <= rate_slope (1/s),
        |r''| <= rate_curvature (1/s^2): a = a0 r^2 + v0 r', j = j0 r^3 + 3 a0 r r' + v0 r''."""
        return MotionPeaks(
            self.speed, self.acceleration + self.speed * rate_slope,
            self.jerk + 3.0 * self.acceleration * rate_slope + self.speed * rate_curvature,
            self.speed_time, self.acceleration_time, self.jerk_time)


def _norm(vector) -> float:
    return math.hypot(float(vector[0]), float(vector[1]))


def measure_segments(segments, linkage, samples_per_segment: int = 48) -> MotionPeaks:
    """Sample each moving segment (ends included) and return E's peak speed, acceleration, jerk."""
    peaks = [0.0, 0.0, 0.0]
    times = [0.0, 0.0, 0.0]
    for segment in segments:
        if isinstance(segment, Hold):
            continue
        for i in range(samples_per_segment + 1):
            local = segment.duration * i / samples_per_segment
            q, qd, qdd, qddd = segment.crank_state(local)
            _, velocity, acceleration = linkage.board_point_motion(q, qd, qdd)
            jerk = linkage.board_point_jerk(q, qd, qdd, qddd)
            for k, value in enumerate((_norm(velocity), _norm(acceleration), _norm(jerk))):
                if value > peaks[k] or not math.isfinite(value):
                    peaks[k] = value if math.isfinite(value) else math.inf
                    times[k] = segment.start_time + local
    return MotionPeaks(peaks[0], peaks[1], peaks[2], *times)


def check_motion_limits(segments, linkage, limits: MotionLimits, what: str = "profile",
                        ramp_time: float | None = None) -> str | None:
    """None if the sampled segments keep E within ``limits``, else the reason.

    ``ramp_time`` (s) also bounds the profile played through a pause/stop ramp of that length
    (a smoothstep of the clock rate: |r'| <= 1.5/T, |r''| <= 6/T^2)."""
    peaks = measure_segments(segments, linkage)
    reason = peaks.violation(limits, what)
    if reason is None and ramp_time is not None:
        scaled = peaks.with_time_scaling(1.5 / ramp_time, 6.0 / ramp_time ** 2)
        reason = scaled.violation(limits, f"{what} slowed down over stop_time={ramp_time:g} s")
    return reason


class ProfileClock:
    """Maps wall time t (s, monotonic) to profile time tau with a rate r = dtau/dt.

    The rate is either constant or in a smoothstep ramp ``r0 -> r1`` over T (r continuous and
    C1, so the reference stays C2): r(u) = r0 + (r1 - r0)(3u^2 - 2u^3), u = (t - t0)/T.
    """

    def __init__(self, wall_time: float, profile_time: float = 0.0, rate: float = 1.0):
        self.reset(wall_time, profile_time, rate)

    def reset(self, wall_time: float, profile_time: float, rate: float) -> None:
        self._t0, self._tau0, self._r0, self._r1, self._ramp = wall_time, profile_time, rate, rate, 0.0

    @property
    def ramp_end(self) -> float | None:
        """Wall time the current ramp ends, None if the rate is constant."""
        return self._t0 + self._ramp if self._ramp > 0.0 else None

    @property
    def target_rate(self) -> float:
        return self._r1

    def at(self, wall_time: float) -> tuple[float, float, float]:
        """(tau, rate, rate derivative) at ``wall_time``."""
        dt = wall_time - self._t0
        if self._ramp <= 0.0 or dt >= self._ramp:
            if self._ramp > 0.0:
                tau_end = self._tau0 + self._ramp * 0.5 * (self._r0 + self._r1)
                return tau_end + self._r1 * (dt - self._ramp), self._r1, 0.0
            return self._tau0 + self._r0 * dt, self._r0, 0.0
        u = max(dt, 0.0) / self._ramp
        dr = self._r1 - self._r0
        tau = self._tau0 + self._ramp * (self._r0 * u + dr * (u ** 3 - 0.5 * u ** 4))
        return tau, self._r0 + dr * u * u * (3.0 - 2.0 * u), dr * 6.0 * u * (1.0 - u) / self._ramp

    def ramp_to(self, wall_time: float, rate: float, duration: float) -> None:
        """Start a ramp from the current rate to ``rate`` over ``duration`` s (current ramp must be over)."""
        tau, current, slope = self.at(wall_time)
        if slope != 0.0:
            raise ValueError("a rate ramp is already running")
        self._t0, self._tau0, self._r0, self._r1, self._ramp = wall_time, tau, current, rate, duration


def scale_reference(reference: Reference, rate: float, rate_slope: float) -> Reference:
    """The reference in wall time when the profile clock runs at ``rate`` with slope ``rate_slope``."""
    return Reference(reference.crank_angle, reference.crank_velocity * rate,
                     reference.crank_acceleration * rate * rate + reference.crank_velocity * rate_slope,
                     reference.board_angle, reference.board_velocity * rate)


@dataclass(frozen=True)
class AcceptedRange:
    """A range the mechanism can run: ends (rad, board angle) and the crank mode it needs."""

    extension_end: float
    flexion_end: float
    mode: str
    note: str = ""


def accept_range(flexion_end: float, extension_end: float, reach: tuple[float, float],
                 envelope: tuple[float, float], margin: float, clamp: bool) -> AcceptedRange | str:
    """Intersect a requested range with the mechanism's reach and the configured envelope.

    Parameters
    ----------
    flexion_end, extension_end : float
        rad, requested ends (board angle; flexion_end > extension_end).
    reach : (float, float)
        rad, (min, max) board angle: the linkage's dead centres.
    envelope : (float, float)
        rad, (min, max) board angle the installation allows.
    margin : float
        rad: an end within ``margin`` of a dead centre is that dead centre (full swing); an
        oscillating range otherwise stays at least ``margin`` inside the reach.
    clamp : bool
        False: a request outside reach or envelope is rejected; True: it is clamped into it.

    Returns
    -------
    AcceptedRange or str
        The accepted range, or the reason for the rejection (naming the limit, in degrees).
    """
    lo, hi = reach
    env_lo, env_hi = envelope
    notes = []
    if not flexion_end > extension_end:
        return (f"flexion end {math.degrees(flexion_end):.1f} deg must lie above the extension end "
                f"{math.degrees(extension_end):.1f} deg")
    ends = {"flexion": flexion_end, "extension": extension_end}
    for name, value, limit, beyond in (("flexion", flexion_end, env_hi, flexion_end > env_hi),
                                       ("extension", extension_end, env_lo, extension_end < env_lo)):
        if beyond:
            if not clamp:
                return (f"{name} end {abs(math.degrees(value)):.1f} deg is outside the envelope "
                        f"(envelope_{name}_deg = {abs(math.degrees(limit)):.1f} deg)")
            ends[name] = limit
            notes.append(f"{name} end clamped to the envelope {abs(math.degrees(limit)):.1f} deg")
    for name, value, dead_centre, beyond in (
            ("flexion", ends["flexion"], hi, ends["flexion"] > hi + margin),
            ("extension", ends["extension"], lo, ends["extension"] < lo - margin)):
        if beyond:
            if not clamp:
                return (f"{name} end {abs(math.degrees(value)):.1f} deg is beyond the mechanism's reach "
                        f"({name} dead centre at {math.degrees(dead_centre):+.1f} deg)")
            ends[name] = dead_centre
            notes.append(f"{name} end clamped to the reach {math.degrees(dead_centre):+.1f} deg")
    at_flexion_dc = ends["flexion"] >= hi - margin and env_hi >= hi
    at_extension_dc = ends["extension"] <= lo + margin and env_lo <= lo
    if at_flexion_dc and at_extension_dc:
        return AcceptedRange(lo, hi, CONTINUOUS, "; ".join(notes))
    inner_hi, inner_lo = min(hi - margin, env_hi), max(lo + margin, env_lo)
    for name, value, inside in (("flexion", ends["flexion"], ends["flexion"] <= inner_hi),
                                ("extension", ends["extension"], ends["extension"] >= inner_lo)):
        if not inside:
            inner = inner_hi if name == "flexion" else inner_lo
            if not clamp:
                return (f"{name} end {abs(math.degrees(value)):.1f} deg is within the dead-centre margin "
                        f"of the reach [{math.degrees(lo):+.1f}, {math.degrees(hi):+.1f}] deg: an "
                        f"oscillating range must stay inside {math.degrees(inner):+.1f} deg, or both "
                        f"ends must be the full swing (continuous rotation)")
            ends[name] = inner
            notes.append(f"{name} end pulled inside the dead-centre margin to {math.degrees(inner):+.1f} deg")
    if not ends["flexion"] > ends["extension"]:
        return "the range left after the reach and envelope limits is empty"
    return AcceptedRange(ends["extension"], ends["flexion"], OSCILLATING, "; ".join(notes))
