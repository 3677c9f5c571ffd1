"""Unit tests of the board-angle motion primitives (motion_profile) with the real swingboard_dynamics linkage."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from swingboard_dynamics import Linkage, default_config

from swingboard_controller import motion_profile as mp

LINKAGE = Linkage(default_config())
STROKES = mp.StrokeMap(LINKAGE)
finite = st.floats(-5.0, 5.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(start=st.tuples(finite, finite, finite), end=st.tuples(finite, finite, finite),
       duration=st.floats(0.05, 20.0))
def test_quintic_meets_both_boundary_states(start, end, duration):
    quintic = mp.Quintic(start, end, duration)
    assert quintic.evaluate(0.0)[:3] == pytest.approx(start, abs=1e-9)
    assert quintic.evaluate(duration)[:3] == pytest.approx(end, rel=1e-7, abs=1e-7)


@settings(max_examples=100, deadline=None)
@given(start=st.tuples(finite, finite, finite), end=st.tuples(finite, finite, finite),
       duration=st.floats(0.1, 10.0))
def test_quintic_derivatives_match_finite_differences(start, end, duration):
    quintic = mp.Quintic(start, end, duration)
    h = 1e-6 * duration
    for t in np.linspace(0.1, 0.9, 5) * duration:
        p0, v0, a0, j0 = quintic.evaluate(t - h)
        p1, v1, a1, j1 = quintic.evaluate(t + h)
        p, v, a, j = quintic.evaluate(t)
        scale = 1.0 + abs(v) + abs(a) + abs(j)
        assert (p1 - p0) / (2 * h) == pytest.approx(v, abs=1e-4 * scale)
        assert (v1 - v0) / (2 * h) == pytest.approx(a, abs=1e-4 * scale)
        assert (a1 - a0) / (2 * h) == pytest.approx(j, abs=1e-3 * scale)


def test_rest_to_rest_peaks_are_the_minimum_jerk_values():
    quintic = mp.rest_to_rest(0.0, 1.0, 2.0)
    samples = np.array([quintic.evaluate(t) for t in np.linspace(0.0, 2.0, 20001)])
    assert samples[:, 1].max() == pytest.approx(1.875 * 0.5, rel=1e-6)     # 1.875 x mean speed
    assert np.abs(samples[:, 2]).max() == pytest.approx(5.7735 / 4.0, rel=1e-3)
    assert np.all(np.diff(samples[:, 0]) >= 0.0)                         # no overshoot


def test_quintic_rejects_a_non_positive_duration():
    with pytest.raises(ValueError, match="duration"):
        mp.Quintic((0, 0, 0), (1, 0, 0), 0.0)


@settings(max_examples=100, deadline=None)
@given(rate_from=st.floats(0.0, 1.0), rate_to=st.floats(0.0, 1.0), duration=st.floats(0.2, 10.0),
       wall=st.floats(0.0, 1e5))
def test_profile_clock_ramp_is_c1_in_rate_and_integrates_it(rate_from, rate_to, duration, wall):
    clock = mp.ProfileClock(wall, 3.0, rate_from)
    clock.ramp_to(wall + 1.0, rate_to, duration)
    before = clock.at(wall + 1.0 - 1e-9)
    after = clock.at(wall + 1.0 + 1e-9)
    assert after[1] == pytest.approx(before[1], abs=1e-7) and after[2] == pytest.approx(0.0, abs=1e-6)
    end = wall + 1.0 + duration
    left, right = clock.at(end - 1e-9), clock.at(end + 1e-9)
    assert left[1] == pytest.approx(rate_to, abs=1e-6) and right[1] == rate_to
    assert abs(left[2]) < 1e-6 and right[2] == 0.0
    times = np.linspace(wall + 1.0, end, 4001)
    rates = np.array([clock.at(t)[1] for t in times])
    integral = np.trapezoid(rates, times)
    assert clock.at(end)[0] - clock.at(wall + 1.0)[0] == pytest.approx(integral, abs=1e-6 * duration)
    assert clock.at(end)[0] - clock.at(wall + 1.0)[0] == pytest.approx(0.5 * (rate_from + rate_to) * duration)


def test_profile_clock_refuses_a_second_ramp_while_one_runs():
    clock = mp.ProfileClock(0.0)
    clock.ramp_to(0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="already"):
        clock.ramp_to(0.5, 1.0, 1.0)
    clock.at(2.0)
    assert clock.ramp_end == 1.0


REACH = LINKAGE.board_angle_limits()
WIDE = (math.radians(-45.0), math.radians(45.0))
MARGIN = math.radians(1.0)


def test_accept_range_inside_reach_is_oscillating():
    accepted = mp.accept_range(math.radians(20), math.radians(-15), REACH, WIDE, MARGIN, False)
    assert accepted == mp.AcceptedRange(math.radians(-15), math.radians(20), mp.OSCILLATING, "")


def test_accept_range_beyond_reach_is_rejected_naming_the_dead_centre():
    reason = mp.accept_range(math.radians(28), math.radians(-20), REACH, WIDE, MARGIN, False)
    assert isinstance(reason, str)
    assert "flexion end 28.0 deg is beyond the mechanism's reach" in reason
    assert f"{math.degrees(REACH[1]):+.1f} deg" in reason


def test_accept_range_clamps_to_the_full_swing_only_when_asked():
    accepted = mp.accept_range(math.radians(28), math.radians(-38), REACH, WIDE, MARGIN, True)
    assert accepted.mode == mp.CONTINUOUS
    assert (accepted.extension_end, accepted.flexion_end) == REACH
    assert "clamped to the reach" in accepted.note


def test_accept_range_outside_the_envelope_is_rejected_naming_the_parameter():
    envelope = (math.radians(-10.0), math.radians(12.0))
    reason = mp.accept_range(math.radians(15), math.radians(-5), REACH, envelope, MARGIN, False)
    assert reason == "flexion end 15.0 deg is outside the envelope (envelope_flexion_deg = 12.0 deg)"
    clamped = mp.accept_range(math.radians(15), math.radians(-5), REACH, envelope, MARGIN, True)
    assert clamped.flexion_end == pytest.approx(math.radians(12.0))


def test_accept_range_with_one_end_on_a_dead_centre_is_rejected_or_pulled_inside():
    near = REACH[1] - 0.5 * MARGIN
    reason = mp.accept_range(near, math.radians(-10), REACH, WIDE, MARGIN, False)
    assert isinstance(reason, str) and "dead-centre margin" in reason
    pulled = mp.accept_range(near, math.radians(-10), REACH, WIDE, MARGIN, True)
    assert pulled.mode == mp.OSCILLATING and pulled.flexion_end == pytest.approx(REACH[1] - MARGIN)


def test_accept_range_needs_flexion_above_extension():
    assert "must lie above" in mp.accept_range(0.0, 0.0, REACH, WIDE, MARGIN, False)


def test_full_swing_needs_an_envelope_containing_the_dead_centres():
    envelope = (REACH[0] - 0.1, REACH[1] - 0.2 * MARGIN)
    reason = mp.accept_range(REACH[1], REACH[0], REACH, envelope, MARGIN, False)
    assert isinstance(reason, str) and "envelope" in reason


@settings(max_examples=200, deadline=None)
@given(board=st.floats(-0.99, 0.99), rising=st.booleans(), turns=st.integers(-20, 20))
def test_stroke_map_inverts_the_board_angle_on_each_stroke_and_turn(board, rising, turns):
    board_angle = board * REACH[1]
    reference = STROKES.q_min + turns * mp.TWO_PI + (0.5 if rising else 4.5)
    start, end, is_rising = STROKES.interval(reference)
    assert is_rising == rising and start <= reference <= end
    q = STROKES.crank_angle_on_stroke(board_angle, start, rising)
    assert start <= q <= end
    assert LINKAGE.board_angle(q) == pytest.approx(board_angle, abs=1e-9)
    slope = LINKAGE.rocker_derivatives(q)[0]
    assert (slope > 0) == rising                      # board rises with the crank on the rising stroke


def test_stroke_map_dead_centres_and_names():
    q_low, q_high = LINKAGE.dead_centre_crank_angles()
    assert STROKES.stroke_name[True] == LINKAGE.stroke_of(q_low + 0.1)
    dead_centre, is_flexion = STROKES.next_dead_centre(q_low)
    assert is_flexion and dead_centre == pytest.approx(q_low + (q_high - q_low) % mp.TWO_PI)
    following, is_flexion = STROKES.next_dead_centre(dead_centre)
    assert not is_flexion and following == pytest.approx(q_low + mp.TWO_PI)
    assert STROKES.interval(q_low, rising=False)[1] == pytest.approx(q_low)   # falling stroke ends there


def test_board_move_follows_the_board_profile_through_inverse_kinematics():
    start, _, _ = STROKES.interval(STROKES.q_min + 1.0)
    move = mp.BoardMove(0.0, mp.rest_to_rest(-0.2, 0.3, 2.0), STROKES, start, True, mp.PHASE_TO_FLEXION, 1)
    for t in np.linspace(0.0, 2.0, 11):
        reference = move.reference(t)
        board, board_rate, _, _ = move.quintic.evaluate(t)
        assert LINKAGE.board_angle(reference.crank_angle) == pytest.approx(board, abs=1e-9)
        slope = LINKAGE.rocker_derivatives(reference.crank_angle)[0]
        assert slope * reference.crank_velocity == pytest.approx(board_rate, abs=1e-9)
    # the jerk chain rule: q''' against a finite difference of q''
    h = 1e-5
    q, qd, qdd, qddd = move.crank_state(1.0)
    assert (move.crank_state(1.0 + h)[2] - move.crank_state(1.0 - h)[2]) / (2 * h) == pytest.approx(qddd, rel=1e-4)


def test_measured_peaks_match_the_board_point_radius_times_the_board_rate():
    """Independent check: E rides on the rocker at |DE| = rocker + board_extension from D."""
    config = LINKAGE.config
    radius = config.rocker + config.board_extension
    start, _, _ = STROKES.interval(STROKES.q_min + 1.0)
    move = mp.BoardMove(0.0, mp.rest_to_rest(-0.3, 0.3, 1.5), STROKES, start, True, mp.PHASE_TO_FLEXION, 1)
    peaks = mp.measure_segments([move], LINKAGE, samples_per_segment=400)
    assert peaks.speed == pytest.approx(radius * 1.875 * 0.6 / 1.5, rel=1e-4)
    assert peaks.speed_time == pytest.approx(0.75, abs=0.01)


def test_check_motion_limits_rejects_a_fast_move_with_the_reason():
    start, _, _ = STROKES.interval(STROKES.q_min + 1.0)
    fast = mp.BoardMove(0.0, mp.rest_to_rest(-0.4, 0.4, 0.5), STROKES, start, True, mp.PHASE_TO_FLEXION, 1)
    reason = mp.check_motion_limits([fast], LINKAGE, mp.MotionLimits(), "test move")
    assert reason.startswith("test move: board point E speed") and "exceeds the limit 1 m/s" in reason
    slow = mp.BoardMove(0.0, mp.rest_to_rest(-0.4, 0.4, 8.0), STROKES, start, True, mp.PHASE_TO_FLEXION, 1)
    assert mp.check_motion_limits([slow], LINKAGE, mp.MotionLimits()) is None
    reason = mp.check_motion_limits([slow], LINKAGE, mp.MotionLimits(jerk=0.01), "slow")
    assert "jerk" in reason and "0.01 m/s^3" in reason


def test_time_scaling_bounds_include_the_rate_ramp():
    peaks = mp.MotionPeaks(0.5, 1.0, 2.0, 0, 0, 0)
    scaled = peaks.with_time_scaling(1.5, 6.0)
    assert (scaled.speed, scaled.acceleration, scaled.jerk) == (0.5, 1.75, 2.0 + 4.5 + 3.0)


def test_crank_move_reports_board_motion_from_the_linkage():
    move = mp.CrankMove(0.0, mp.rest_to_rest(1.0, 3.0, 2.0), LINKAGE, mp.PHASE_TO_FLEXION, 1)
    reference = move.reference(0.7)
    q, qd, _, _ = move.quintic.evaluate(0.7)
    assert reference.board_angle == pytest.approx(LINKAGE.board_angle(q))
    assert reference.board_velocity == pytest.approx(LINKAGE.rocker_derivatives(q)[0] * qd)
