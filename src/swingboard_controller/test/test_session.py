"""Session state machine and cycle planner (session.py) on the real swingboard_dynamics linkage.

Time is a simulated monotonic clock: the session is sampled like the node does, at whatever
instant a tick happens, so every behaviour here is what the node publishes.
"""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings as hypothesis_settings, strategies as st

from swingboard_dynamics import Linkage, default_config

from swingboard_controller import motion_profile as mp
from swingboard_controller import session as sm
from swingboard_controller.therapy_profiles import TherapySettings

LINKAGE = Linkage(default_config())
REACH_DEG = math.degrees(LINKAGE.board_angle_limits()[1])
LIMITS = mp.MotionLimits()
# Per 1 us of wall time the reference may change by at most this much (a C2 reference with a
# crank jerk below 2e4 rad/s^3); a discontinuity in angle, velocity or acceleration is larger.
STEP = 1e-6
JUMP = {"crank_angle": 1e-4, "crank_velocity": 1e-3, "crank_acceleration": 2e-2,
        "board_angle": 1e-4, "board_velocity": 1e-3}


def fast(**overrides):
    """Settings for short test sessions (fast, short holds)."""
    values = dict(flexion_deg=15.0, extension_deg=18.0, board_speed_deg_s=15.0, hold_flexion=0.3,
                  hold_extension=0.3, cycles=3, warmup_start_fraction=0.5, range_step_deg=4.0,
                  stop_time=0.5)
    values.update(overrides)
    return TherapySettings(**values)


def new_session(settings=None, crank_angle=1.5, begin=False):
    """A session that has seen a board state and a safety OK; started at t=0 if ``begin``."""
    session = sm.Session(LINKAGE, settings or fast())
    session.observe_board(crank_angle)
    session.observe_safety(False)
    if begin:
        result = session.start(0.0)
        assert result.success, result.message
    return session


def run(session, until, commands=(), dt=1e-3, stop_when_idle=True):
    """Sample every ``dt`` (commands = [(time, method name)]); returns times, setpoints, states."""
    pending = sorted(commands)
    times, points, states = [], [], []
    t = 0.0
    while t <= until:
        while pending and pending[0][0] <= t:
            _, name = pending.pop(0)
            result = getattr(session, name)(t, "test")
            assert result.success, (name, result.message)
        points.append(session.sample(t))
        times.append(t)
        states.append(session.state)
        if stop_when_idle and session.state == sm.IDLE and t > 0.0:
            break
        t = round(t + dt, 9)
    return np.array(times), points, states


def changes(times, points, states):
    """Wall-time windows (t_before, t_after) in which phase, cycle or state changed."""
    windows = []
    for i in range(1, len(points)):
        a, b = points[i - 1], points[i]
        if (a.phase, a.cycle, states[i - 1]) != (b.phase, b.cycle, states[i]):
            windows.append((times[i - 1], times[i]))
    return windows


def assert_continuous(make_session, commands, until):
    """Run once at 1 ms to find every segment joint / state change, then rerun the same session
    sampling each such window every microsecond: angle, velocity and acceleration must not jump."""
    times, points, states = run(make_session(), until, commands)
    windows = changes(times, points, states)
    assert windows, "nothing happened"
    assert_derivatives_consistent(times, points, {w1 for _, w1 in windows})
    session = make_session()
    pending = sorted(commands)
    previous, previous_t, t, checked = None, -1.0, 0.0, 0
    for w0, w1 in [(w0, w1 + 1e-5) for w0, w1 in windows]:   # the joint lies in (w0, w1]
        coarse = np.arange(t, max(w0, t), 1e-3)
        for t in np.concatenate([coarse, np.arange(max(w0, t), w1, STEP)]):
            while pending and pending[0][0] <= t:
                assert getattr(session, pending.pop(0)[1])(t, "test").success
            point = session.sample(t)
            if previous is not None and t - previous_t < 1.5 * STEP:
                for name, limit in JUMP.items():
                    jump = abs(getattr(point, name) - getattr(previous, name))
                    assert jump < limit, f"{name} jumps by {jump:.3g} at t={t:.6f} (phase {point.phase})"
                checked += 1
            previous, previous_t = point, t
        t = w1
    return windows, checked


def assert_derivatives_consistent(times, points, skip):
    """Velocity and acceleration are the derivatives of what they go with (trapezoid rule over
    each 1 ms step; the steps holding a segment joint are checked finely instead)."""
    for i in range(1, len(points)):
        if times[i] in skip:
            continue
        a, b, dt = points[i - 1], points[i], times[i] - times[i - 1]
        # absolute tolerances cover a jerk step of up to 100 rad/s^3 inside the step (a joint passed
        # during a slow-down ramp, labelled PAUSING, is not a window); a wrong derivative is larger
        for value, rate, absolute in (("crank_angle", "crank_velocity", 1e-3),
                                      ("crank_velocity", "crank_acceleration", 2e-2),
                                      ("board_angle", "board_velocity", 1e-3)):
            slope = (getattr(b, value) - getattr(a, value)) / dt
            mean = 0.5 * (getattr(a, rate) + getattr(b, rate))
            tolerance = absolute + 0.1 * abs(getattr(b, rate) - getattr(a, rate))
            assert abs(slope - mean) < tolerance, f"{rate} is not d{value}/dt at t={times[i]:.3f}"


def e_point_peaks(points, dt=1e-3):
    """Peak E speed and acceleration of published setpoints (board_point_motion of each)."""
    speeds, accelerations = [], []
    for point in points:
        _, velocity, acceleration = LINKAGE.board_point_motion(
            point.crank_angle, point.crank_velocity, point.crank_acceleration)
        speeds.append(np.hypot(*velocity))
        accelerations.append(np.hypot(*acceleration))
    return max(speeds), max(accelerations)


# ---------------------------------------------------------------------- continuity, limits
@hypothesis_settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(flexion=st.floats(5.0, 30.0), extension=st.floats(5.0, 30.0), speed=st.floats(8.0, 30.0),
       hold_flexion=st.sampled_from([0.0, 0.2, 0.7]), hold_extension=st.sampled_from([0.0, 0.3]),
       fraction=st.floats(0.3, 1.0), step=st.floats(2.0, 10.0), start=st.floats(0.0, 2 * math.pi),
       period_mode=st.booleans(), event=st.sampled_from([None, "pause", "load_reversal", "stop"]),
       event_time=st.floats(0.5, 8.0))
def test_reference_is_c2_and_within_limits_for_random_sessions(
        flexion, extension, speed, hold_flexion, hold_extension, fraction, step, start, period_mode,
        event, event_time):
    settings = fast(flexion_deg=flexion, extension_deg=extension, board_speed_deg_s=speed,
                    hold_flexion=hold_flexion, hold_extension=hold_extension, warmup_start_fraction=fraction,
                    range_step_deg=step, range_limit_policy="clamp", cycles=0,
                    session_duration=event_time + 6.0,                 # the event lands inside the session
                    speed_mode="cycle_period" if period_mode else "board_speed",
                    cycle_period=hold_flexion + hold_extension + 2 * 60.0 / speed)
    probe = sm.Session(LINKAGE, settings)
    assume(not probe.check_settings(settings))   # combinations the limits refuse are tested elsewhere
    commands = []
    if event:
        commands.append((event_time, event))
        if event == "pause":
            commands.append((event_time + 1.5, "resume"))
    windows, checked = assert_continuous(lambda: new_session(settings, start, True), commands, 400.0)
    assert checked > 1000
    times, points, states = run(new_session(settings, start, True), 400.0, commands)
    assert states[-1] == sm.IDLE
    speed_peak, acceleration_peak = e_point_peaks(points)
    assert speed_peak < LIMITS.speed and acceleration_peak < LIMITS.acceleration


def test_mode_switches_oscillating_to_continuous_and_back_are_c2():
    """Warm-up grows into the full swing (switch to continuous rotation); a load reversal in
    continuous rotation drops back to oscillating within a stroke."""
    settings = fast(flexion_deg=40.0, extension_deg=40.0, range_limit_policy="clamp", hold_flexion=0.0,
                    hold_extension=0.0, warmup_start_fraction=0.7, range_step_deg=5.0, cycles=6,
                    board_speed_deg_s=25.0)
    modes_seen = set()
    session = new_session(settings, begin=True)
    commands = [(14.0, "load_reversal")]
    pending = list(commands)
    for t in np.arange(0.0, 200.0, 1e-2):
        if pending and pending[0][0] <= t:
            assert getattr(session, pending.pop(0)[1])(t, "").success
        session.sample(t)
        modes_seen.add((session.status(t).crank_mode, session.state))
        if session.state == sm.IDLE and t > 1:
            break
    assert (mp.CONTINUOUS, sm.RUNNING) in modes_seen and (mp.OSCILLATING, sm.WARMUP) in modes_seen
    assert (mp.OSCILLATING, sm.RUNNING) in modes_seen   # reduced range after the reversal
    windows, checked = assert_continuous(lambda: new_session(settings, begin=True), commands, 200.0)
    assert len(windows) > 10


def test_continuous_rotation_turns_the_crank_one_way_through_the_dead_centres():
    settings = fast(flexion_deg=40.0, extension_deg=40.0, range_limit_policy="clamp", hold_flexion=0.0,
                    hold_extension=0.0, warmup_start_fraction=1.0, cycles=3, board_speed_deg_s=20.0)
    session = new_session(settings, crank_angle=LINKAGE.dead_centre_crank_angles()[0], begin=True)
    times, points, states = run(session, 100.0)
    cycling = [p for p in points if p.cycle == 2]
    velocities = np.array([p.crank_velocity for p in cycling])
    assert velocities.min() > 0.0                                # never stops in a middle cycle
    crank = np.array([p.crank_angle for p in cycling])
    assert crank[-1] - crank[0] == pytest.approx(2 * math.pi, abs=0.01)   # one turn per cycle, unwrapped
    boards = np.array([p.board_angle for p in points])
    low, high = LINKAGE.board_angle_limits()
    assert boards.max() == pytest.approx(high, abs=1e-6) and boards.min() == pytest.approx(low, abs=1e-6)


# ---------------------------------------------------------------------- state machine
def test_start_is_refused_without_board_state_or_safety_ok():
    session = sm.Session(LINKAGE, fast())
    assert session.sample(0.0) is None                                # no position: publish nothing
    assert "no board state" in session.start(0.0).message
    session.observe_board(1.0)
    assert "safety" in session.start(0.0).message
    session.observe_safety(True)
    assert "safety" in session.start(0.0).message
    session.observe_safety(False)
    assert session.start(0.0).success and session.state == sm.WARMUP


def test_a_non_finite_measurement_is_ignored_with_one_event():
    session = new_session(crank_angle=2.0)
    for bad in (float("nan"), float("inf"), float("nan")):
        session.observe_board(bad)
    assert session.sample(0.0).crank_angle == 2.0
    assert session.drain_events() == ["ignored a non-finite measured crank angle (nan)"]
    assert session.start(0.0).success and session.sample(0.0).crank_angle == pytest.approx(2.0)


def test_idle_holds_the_measured_position_until_start_then_moves_smoothly_from_it():
    session = new_session(crank_angle=2.2)
    first = session.sample(0.0)
    assert (first.crank_angle, first.crank_velocity, first.phase) == (2.2, 0.0, mp.PHASE_IDLE)
    session.observe_board(2.25)                  # the board moved a little while idle
    assert session.start(1.0).success
    point = session.sample(1.0)
    assert point.crank_angle == pytest.approx(2.25) and point.crank_velocity == 0.0
    assert point.phase == mp.PHASE_TO_START


def test_every_state_transition():
    session = new_session(fast(cycles=0))
    seen = [session.state]

    def advance(t0, t1, dt=1e-3):
        for t in np.arange(t0, t1, dt):
            session.sample(t)
            if session.state != seen[-1]:
                seen.append(session.state)

    assert session.start(0.0).success
    advance(0.0, 6.0)
    assert session.pause(6.0).success and session.state == sm.PAUSING
    assert not session.pause(6.1).success
    advance(6.0, 7.0)
    assert session.state == sm.PAUSED
    assert session.resume(7.0).success
    advance(7.0, 40.0)
    assert session.state == sm.RUNNING
    assert session.stop(40.0).success and session.state == sm.RETURNING
    assert not session.stop(40.1).success
    advance(40.0, 60.0)
    assert session.state == sm.IDLE
    assert seen == [sm.IDLE, sm.WARMUP, sm.PAUSING, sm.PAUSED, sm.WARMUP, sm.RUNNING, sm.RETURNING, sm.IDLE]
    final = session.sample(60.0)
    assert final.board_angle == pytest.approx(math.radians(session.settings.rest_deg), abs=1e-9)
    assert not session.resume(61.0).success and not session.pause(61.0).success
    assert not session.load_reversal(61.0).success and not session.stop(61.0).success


def test_session_ends_after_its_cycles_at_rest():
    session = new_session(fast(cycles=2, rest_deg=5.0), begin=True)
    times, points, states = run(session, 200.0)
    assert states[-1] == sm.IDLE
    assert max(p.cycle for p in points) == 2
    assert points[-1].board_angle == pytest.approx(math.radians(5.0), abs=1e-9)
    assert "2 cycles done" in session.status(times[-1]).last_event or "session over" in session.last_event


def test_session_duration_stops_smoothly_and_returns():
    session = new_session(fast(cycles=0, session_duration=5.0), begin=True)
    times, points, states = run(session, 100.0)
    returning = times[np.array(states) == sm.RETURNING]
    assert returning[0] == pytest.approx(5.0, abs=2e-3)     # pauses excluded, none here
    assert states[-1] == sm.IDLE


def test_safety_stop_freezes_at_the_measured_position_and_needs_a_new_start():
    session = new_session()
    run(session, 3.0, [(0.0, "start")], stop_when_idle=False)
    session.observe_board(1.234)
    session.observe_safety(True, "hand switch")
    assert session.state == sm.FAULTED
    frozen = session.sample(3.1)
    assert (frozen.crank_angle, frozen.crank_velocity, frozen.crank_acceleration) == (1.234, 0.0, 0.0)
    assert frozen.phase == mp.PHASE_FROZEN
    session.observe_board(1.3)                                  # Category 1 ramp still moving the board
    assert session.sample(3.2).crank_angle == 1.3
    assert "safety" in session.start(3.3).message                # still STOP
    session.observe_safety(False)                              # monitor reset
    assert session.sample(3.4).crank_angle == 1.3                # nothing moves by itself
    assert session.start(3.5).success and session.state == sm.WARMUP
    assert session.sample(3.5).crank_angle == pytest.approx(1.3)
    session.observe_safety(True)
    assert session.stop(4.0).success and session.state == sm.IDLE


def test_pause_stops_in_place_and_resume_continues_without_a_jump():
    session = new_session(fast(hold_flexion=0.0, hold_extension=0.0))
    run(session, 2.0, [(0.0, "start")], stop_when_idle=False)
    assert session.pause(2.0).success
    run_points = [session.sample(t) for t in np.arange(2.0, 2.6, 1e-3)]
    held = [session.sample(t) for t in np.arange(2.6, 4.0, 0.1)]
    assert session.state == sm.PAUSED
    assert {p.crank_angle for p in held} == {held[0].crank_angle}
    assert all(p.crank_velocity == 0.0 and p.crank_acceleration == 0.0 for p in held)
    assert held[0].phase == mp.PHASE_PAUSED
    stopping = np.array([p.crank_velocity for p in run_points])
    assert abs(stopping[-1]) < 1e-9 and abs(stopping[0]) > 0.0
    assert session.resume(4.0).success
    resumed = session.sample(4.0)
    assert resumed.crank_angle == held[0].crank_angle and resumed.crank_velocity == 0.0
    later = session.sample(4.6)
    assert abs(later.crank_velocity) > 0.0


def test_resume_while_pausing_is_queued_until_at_rest():
    session = new_session()
    run(session, 2.0, [(0.0, "start")], stop_when_idle=False)
    session.pause(2.0)
    result = session.resume(2.1)
    assert result.success and "once" in result.message
    for t in np.arange(2.1, 3.2, 1e-3):
        session.sample(t)
    assert session.state in (sm.WARMUP, sm.RUNNING)


def test_late_ticks_sample_the_same_profile():
    """A tick that comes late samples at its true time: same values as a regular 1 ms tick."""
    regular = new_session()
    late = new_session()
    regular.start(0.0)
    late.start(0.0)
    irregular_times = np.cumsum(np.random.default_rng(3).uniform(1e-4, 0.25, size=120))
    regular_samples = {}
    for t in np.arange(0.0, irregular_times[-1] + 1e-3, 1e-3):
        regular_samples[round(t, 6)] = regular.sample(t)
    for t in irregular_times:
        t = round(float(t), 3)
        a, b = late.sample(t), regular_samples[round(t, 6)]
        assert a.crank_angle == pytest.approx(b.crank_angle, abs=1e-12)
        assert a.crank_velocity == pytest.approx(b.crank_velocity, abs=1e-12)


# ---------------------------------------------------------------------- warm-up, reversal
def cycle_ranges(session, until):
    ranges = {}
    for t in np.arange(0.0, until, 5e-3):
        session.sample(t)
        status = session.status(t)
        if status.cycle and status.cycle not in ranges:
            ranges[status.cycle] = (math.degrees(status.range_extension), math.degrees(status.range_flexion))
        if session.state == sm.IDLE and t > 1:
            break
    return ranges


def test_warm_up_starts_at_the_fraction_and_widens_by_the_step_per_cycle():
    settings = fast(flexion_deg=20.0, extension_deg=24.0, warmup_start_fraction=0.5, range_step_deg=3.0,
                    cycles=6)
    session = new_session(settings)
    session.start(0.0)
    ranges = cycle_ranges(session, 300.0)
    middle = (20.0 - 24.0) / 2                                     # warm-up shrinks about the middle
    assert ranges[1] == pytest.approx((middle - 11.0, middle + 11.0))
    grown = np.array([ranges[k] for k in (2, 3, 4, 5)])
    assert grown == pytest.approx(np.array([(-16.0, 12.0), (-19.0, 15.0), (-22.0, 18.0), (-24.0, 20.0)]))
    assert session.state == sm.IDLE and "warm-up done at cycle 5" in " ".join(session.drain_events())
    assert ranges[6] == pytest.approx((-24.0, 20.0))


def test_load_reversal_goes_back_reduces_the_range_then_widens():
    settings = fast(flexion_deg=20.0, extension_deg=20.0, warmup_start_fraction=1.0, cycles=8,
                    reversal_range_fraction=0.5, reversal_cycles=2, range_step_deg=5.0, hold_flexion=0.0)
    session = new_session(settings)
    session.start(0.0)
    # run into the first move towards flexion, then the controller reports resistance
    t = 0.0
    while not (session.sample(t).phase == mp.PHASE_TO_FLEXION and session.sample(t).board_angle > 0.05):
        t += 1e-3
    board_before = session.sample(t).board_angle
    assert session.load_reversal(t, "resistance 3 N m").success
    assert not session.load_reversal(t + 0.01).success             # one at a time
    times = np.arange(t, t + 4.0, 1e-3)
    boards = np.array([session.sample(s).board_angle for s in times])
    turning = times[np.argmax(boards)]
    assert turning - t == pytest.approx(settings.stop_time, abs=0.02)   # smooth stop, then back
    lowest = times[np.argmin(boards)]
    assert np.all(np.diff(boards[(times > turning + 0.01) & (times < lowest)]) <= 1e-12)
    assert min(boards) == pytest.approx(math.radians(-20.0), abs=1e-6)   # back to where it came from
    assert "load reversal" in session.last_event
    ranges = cycle_ranges(session, 400.0)
    later = [ranges[k] for k in sorted(ranges)]
    assert (-10.0, 10.0) == pytest.approx(later[1])               # reduced for the next cycles
    assert later[-1] == pytest.approx((-20.0, 20.0))              # widened again


# ---------------------------------------------------------------------- settings
def test_range_change_while_running_ramps_and_speed_change_waits_for_the_cycle():
    settings = fast(flexion_deg=10.0, extension_deg=10.0, warmup_start_fraction=1.0, cycles=0,
                    range_step_deg=2.0)
    session = new_session(settings)
    session.start(0.0)
    for t in np.arange(0.0, 3.0, 1e-3):
        session.sample(t)
    cycle_now = session.status(3.0).cycle
    result = session.update_settings(fast(flexion_deg=16.0, extension_deg=10.0, warmup_start_fraction=1.0,
                                          cycles=0, range_step_deg=2.0, board_speed_deg_s=20.0))
    assert result.success
    assert session.status(3.0).range_flexion == pytest.approx(math.radians(10.0))  # this cycle unchanged
    ranges = {}
    for t in np.arange(3.0, 60.0, 5e-3):
        session.sample(t)
        status = session.status(t)
        ranges.setdefault(status.cycle, math.degrees(status.range_flexion))
    assert [ranges[cycle_now + k] for k in (1, 2, 3, 4)] == pytest.approx([12.0, 14.0, 16.0, 16.0])


def test_invalid_settings_are_rejected_and_nothing_changes():
    session = new_session()
    before = session.settings
    result = session.update_settings(fast(flexion_deg=30.0))
    assert not result.success and "beyond the mechanism's reach" in result.message
    assert session.settings is before
    result = session.update_settings(fast(board_speed_deg_s=120.0))
    assert not result.success and "exceeds the limit" in result.message and "speed" in result.message
    result = session.update_settings(fast(speed_mode="cycle_period", cycle_period=1.0, hold_flexion=0.3,
                                          hold_extension=0.3))
    assert not result.success and "cycle_period=1 s" in result.message
    result = session.update_settings(fast(rest_deg=40.0))
    assert not result.success and "rest_deg=40" in result.message
    result = session.update_settings(fast(envelope_flexion_deg=10.0))
    assert not result.success and "read-only" in result.message


def test_session_fixed_settings_are_refused_while_a_session_runs():
    session = new_session()
    session.start(0.0)
    session.sample(0.5)
    result = session.update_settings(fast(cycles=7))
    assert not result.success and "cycles cannot change while a session is WARMUP" in result.message
    assert session.update_settings(fast(hold_flexion=1.0)).success           # live setting
    session.stop(1.0)
    for t in np.arange(1.0, 30.0, 1e-2):
        session.sample(t)
    assert session.state == sm.IDLE and session.update_settings(fast(cycles=7, hold_flexion=1.0)).success


def test_a_profile_beyond_the_limits_is_rejected_naming_the_limit():
    session = new_session()
    reason = session.check_settings(fast(board_speed_deg_s=100.0, flexion_deg=20.0, extension_deg=20.0))
    assert "board point E speed" in reason and "exceeds the limit 1 m/s" in reason
    reason = session.check_settings(fast(max_board_point_jerk=0.5, board_speed_deg_s=30.0))
    assert "jerk" in reason


def boundary_times(session, until, change_at=None, change=None):
    """Wall times at which a new cycle begins (phase TO_FLEXION with a new cycle index)."""
    times, cycle = [], 0
    for t in np.arange(0.0, until, 1e-3):
        if change_at is not None and abs(t - change_at) < 5e-4:
            assert session.update_settings(change).success
        point = session.sample(t)
        if point.cycle != cycle and point.phase == mp.PHASE_TO_FLEXION:
            times.append(round(float(t), 3))
            cycle = point.cycle
    return times


@pytest.mark.parametrize("change", [dict(board_speed_deg_s=25.0), dict(hold_flexion=1.5),
                                    dict(hold_extension=0.0)])
def test_speed_and_hold_changes_apply_at_the_next_cycle_boundary(change):
    base = dict(warmup_start_fraction=1.0, cycles=0)
    unchanged = boundary_times(new_session(fast(**base), begin=True), 20.0)
    changed = boundary_times(new_session(fast(**base), begin=True), 20.0, change_at=unchanged[1] + 0.2,
                             change=fast(**base, **change))
    assert changed[:3] == unchanged[:3]          # the cycle running at the change keeps its timing
    assert changed[3] != unchanged[3]            # the next one has the new timing
