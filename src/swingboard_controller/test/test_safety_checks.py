"""Each safety check trips and clears exactly at its threshold (pure logic, time injected)."""
import math

import pytest

from swingboard_controller import safety_checks as checks
from swingboard_controller.safety_checks import (FAULTS, FAULTS_BY_CODE, LEVEL_OK, LEVEL_STOP, LEVEL_WARN,
                                                 JumpCheck, RangeCheck, ThresholdCheck, TimestampOrderCheck,
                                                 Watchdog)

ABOVE = 1.0 + 1e-9


def test_fault_codes_are_unique_and_categorised():
    assert len(FAULTS_BY_CODE) == len(FAULTS)
    for fault in FAULTS.values():
        assert fault.category in (checks.CATEGORY_0, checks.CATEGORY_1, checks.CATEGORY_2)
    assert FAULTS["hand_switch"].category == checks.CATEGORY_1
    assert FAULTS["emergency_stop"].category == checks.CATEGORY_1
    assert FAULTS["driver_fault_flags"].category == checks.CATEGORY_0
    assert FAULTS["board_state_watchdog"].category == checks.CATEGORY_0
    assert FAULTS["session_pause"].category == checks.CATEGORY_2


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_threshold_trips_above_and_clears_at_the_limit(sign):
    check = ThresholdCheck("E speed", "m/s", limit=1.0, warn_fraction=0.9)
    assert check.update(sign * 0.9, 0.0).level == LEVEL_OK
    assert check.update(sign * 0.9 * ABOVE, 0.001).level == LEVEL_WARN
    assert check.update(sign * 1.0, 0.002).level == LEVEL_WARN  # at the limit is allowed
    tripped = check.update(sign * 1.0 * ABOVE, 0.003)
    assert tripped.level == LEVEL_STOP
    assert "E speed 1 m/s (limit 1 m/s)" in tripped.text and tripped.value == pytest.approx(1.0)
    assert check.update(sign * 1.0, 0.004).level == LEVEL_WARN
    assert check.update(0.0, 0.005).level == LEVEL_OK


def test_threshold_persistence_trips_only_after_the_hold_time():
    check = ThresholdCheck("interaction torque", "N*m", limit=10.0, persistence=0.1)
    assert check.update(11.0, 1.0).level == LEVEL_WARN
    assert check.update(11.0, 1.0999).level == LEVEL_WARN
    assert check.update(11.0, 1.1).level == LEVEL_STOP
    # Dropping to the limit restarts the hold time.
    assert check.update(10.0, 1.2).level == LEVEL_WARN
    assert check.update(11.0, 1.25).level == LEVEL_WARN
    assert check.update(11.0, 1.35).level == LEVEL_STOP


def test_threshold_idle_resets_the_hold_time():
    check = ThresholdCheck("interaction torque", "N*m", limit=10.0, persistence=0.1)
    check.update(11.0, 0.0)
    assert check.idle("drive disabled").level == LEVEL_OK
    assert check.update(11.0, 0.15).level == LEVEL_WARN


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_threshold_never_passes_a_non_finite_value(value):
    check = ThresholdCheck("E speed", "m/s", limit=1.0)
    assert check.update(value, 0.0).level == LEVEL_STOP


def test_range_envelope_warns_outside_and_trips_beyond_the_margin():
    # Binary-exact values, so "at the threshold" is exact.
    check = RangeCheck(flexion_limit=0.5, extension_limit=0.625, margin=0.0625)
    assert check.update(0.5).level == LEVEL_OK
    assert check.update(-0.625).level == LEVEL_OK
    assert check.update(0.5 + 1e-9).level == LEVEL_WARN
    assert check.update(0.5625).level == LEVEL_WARN
    assert check.update(0.5625 + 1e-9).level == LEVEL_STOP
    assert check.update(-0.6875).level == LEVEL_WARN
    assert check.update(-0.6875 - 1e-9).level == LEVEL_STOP
    assert check.update(0.0).level == LEVEL_OK
    assert check.update(math.nan).level == LEVEL_STOP


def test_finite_check_names_the_bad_fields():
    check = checks.FiniteCheck("board state")
    assert check.update({"crank_angle": 1.0, "crank_velocity": -2.0}).level == LEVEL_OK
    result = check.update({"crank_angle": math.nan, "crank_velocity": math.inf})
    assert result.level == LEVEL_STOP
    assert "crank_angle=nan" in result.text and "crank_velocity=inf" in result.text
    assert check.update({"crank_angle": 1.0}).level == LEVEL_OK


def test_timestamps_going_backwards_trip_and_equal_ones_pass():
    check = TimestampOrderCheck("board state")
    assert check.update(10.0).level == LEVEL_OK
    assert check.update(10.0).level == LEVEL_OK
    assert check.update(10.001).level == LEVEL_OK
    result = check.update(10.0005)
    assert result.level == LEVEL_STOP and "went back by 0.000500 s" in result.text
    assert check.update(10.002).level == LEVEL_OK
    assert check.update(math.nan).level == LEVEL_STOP


def test_jump_check_allows_rate_times_dt_plus_tolerance():
    check = JumpCheck("crank angle", "rad", max_rate=40.0, tolerance=0.02)
    assert check.update(0.0, 0.0).level == LEVEL_OK
    # 1 ms at 40 rad/s + 0.02 rad = 0.06 rad allowed.
    assert check.update(0.001, 0.06 - 1e-9).level == LEVEL_OK
    assert check.update(0.002, 0.12 + 1e-6).level == LEVEL_STOP
    assert check.update(0.003, 0.12).level == LEVEL_OK
    assert check.update(0.004, math.nan).level == LEVEL_STOP
    # After a bad sample the next is compared with the last good one (over the longer dt).
    assert check.update(0.005, 0.12 + 0.1).level == LEVEL_OK


def test_driver_fault_flags_and_drive_state():
    assert checks.driver_fault_flags_result(0).level == LEVEL_OK
    result = checks.driver_fault_flags_result(8 | 1024, last_emcy_code=0x2310)
    assert result.level == LEVEL_STOP
    assert "EMCY" in result.text and "DRIVE_FAULT" in result.text and "0x2310" in result.text
    assert "unknown bits 0x10000" in checks.driver_fault_flags_result(1 << 16).text
    assert checks.drive_state_result(checks.DRIVE_STATE_FAULT).level == LEVEL_STOP
    assert checks.drive_state_result(checks.DRIVE_STATE_FAULT_REACTION_ACTIVE).level == LEVEL_STOP
    assert checks.drive_state_result(checks.DRIVE_STATE_OPERATION_ENABLED).level == LEVEL_OK


def test_watchdog_reports_not_received_then_times_out_at_its_timeout():
    watchdog = Watchdog("board state", timeout=0.0625)
    result = watchdog.update(0.0)
    assert result.level == LEVEL_STOP and "not yet received" in result.text
    watchdog.feed(1.0)
    assert watchdog.update(1.0625).level == LEVEL_OK
    late = watchdog.update(1.0626)
    assert late.level == LEVEL_STOP and "timeout 0.062 s" in late.text
    watchdog.feed(1.06)
    assert watchdog.update(1.06).level == LEVEL_OK
    watchdog.feed(0.5)  # a clock going backwards does not make an old input look fresh
    assert watchdog.last_received == 1.06


def test_threshold_persistence_over_a_span_counts_the_time_outside_not_the_last_run():
    """persistence_fraction 0.5, persistence 0.1 s: STOP once 0.1 s of the last 0.2 s was above
    (zero-order hold between samples), while the value is above. Exact sample sequences."""
    check = ThresholdCheck("board tracking error", "rad", limit=1.0, persistence=0.1, persistence_fraction=0.5)
    # Above without a break: the same hold time as without the span (0.1 s).
    for k in range(100):
        assert check.update(2.0, k * 0.001).level == LEVEL_WARN, k
    assert check.update(2.0, 0.1).level == LEVEL_STOP
    # Alternating above / within at 1 kHz: half the time above, so it trips once the 0.2 s span
    # is full of it (before: never, each sample within restarted the hold time).
    check = ThresholdCheck("board tracking error", "rad", limit=1.0, persistence=0.1, persistence_fraction=0.5)
    levels = [check.update(2.0 if k % 2 == 0 else 0.5, k * 0.001).level for k in range(400)]
    first = levels.index(LEVEL_STOP)
    assert 0.19 <= first * 0.001 <= 0.21, first
    # Within the limit: never STOP (the time above is judged while the value is above).
    assert all(level != LEVEL_STOP for k, level in enumerate(levels) if k % 2 == 1)


def test_threshold_persistence_over_a_span_ignores_sparse_samples_above():
    check = ThresholdCheck("board tracking error", "rad", limit=1.0, persistence=0.1, persistence_fraction=0.5)
    # One sample in five above (20 % of the time): never 0.1 s of the last 0.2 s.
    assert all(check.update(2.0 if k % 5 == 0 else 0.5, k * 0.001).level != LEVEL_STOP for k in range(5000))
    # A clean span of 0.2 s within the limit forgets what was above before it.
    check = ThresholdCheck("board tracking error", "rad", limit=1.0, persistence=0.1, persistence_fraction=0.5)
    for k in range(90):
        check.update(2.0, k * 0.001)
    for k in range(90, 300):
        check.update(0.5, k * 0.001)
    levels = [check.update(2.0, 0.3 + k * 0.001).level for k in range(101)]
    assert set(levels[:100]) == {LEVEL_WARN} and levels[100] == LEVEL_STOP
    # idle() forgets it too.
    check.idle("drive disabled")
    assert check.update(2.0, 1.0).level == LEVEL_WARN
