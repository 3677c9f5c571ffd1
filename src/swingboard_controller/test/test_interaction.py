"""Timing and hysteresis of the sustained-resistance detector."""
import math

import pytest

from swingboard_controller.interaction import InteractionDetector, InteractionSettings

DT = 0.001
SETTINGS = InteractionSettings(threshold=5.0, hold_time=0.3, filter_time=0.0, release_fraction=0.5,
                               cooldown=2.0, max_gap=0.05)


def run(detector, interaction_of_time, start, stop, model_torque=2.0):
    """Feed samples from start to stop (s); returns the stamps at which a reversal was requested."""
    requests = []
    for k in range(int(round((stop - start) / DT))):
        t = start + k * DT
        status = detector.update(t, model_torque + interaction_of_time(t), model_torque)
        if status.reversal_requested:
            requests.append((t, status))
    return requests


def test_interaction_torque_is_applied_minus_model():
    detector = InteractionDetector(SETTINGS)
    status = detector.update(0.0, applied_torque=7.5, model_torque=3.0)
    assert status.interaction_torque == pytest.approx(4.5)
    assert status.filtered_torque == pytest.approx(4.5)


def test_request_comes_after_the_hold_time_and_only_once():
    detector = InteractionDetector(SETTINGS)
    requests = run(detector, lambda t: 6.0 if t >= 1.0 else 0.5, 0.0, 3.0)
    assert len(requests) == 1
    stamp, status = requests[0]
    assert stamp == pytest.approx(1.3, abs=1.5 * DT)
    assert "+6.0 N*m" in status.reason and "0.30 s" in status.reason


def test_resistance_in_either_direction_counts():
    detector = InteractionDetector(SETTINGS)
    assert len(run(detector, lambda t: -6.0, 0.0, 0.5)) == 1


def test_short_bursts_do_not_trigger():
    detector = InteractionDetector(SETTINGS)
    # 0.2 s bursts above the threshold separated by 0.1 s below: never 0.3 s in a row.
    requests = run(detector, lambda t: 6.0 if (t % 0.3) < 0.2 else 0.0, 0.0, 5.0)
    assert requests == []


def test_filter_delays_a_step():
    settings = InteractionSettings(threshold=5.0, hold_time=0.0, filter_time=0.05)
    detector = InteractionDetector(settings)
    requests = run(detector, lambda t: 10.0 if t >= 0.1 else 0.0, 0.0, 0.5)
    # First-order filter reaches half of the 10 N*m step after tau*ln 2.
    assert requests[0][0] == pytest.approx(0.1 + 0.05 * math.log(2.0), abs=0.003)


def test_rearms_only_after_release_and_cooldown():
    detector = InteractionDetector(SETTINGS)
    # Above 0.0-1.0 s, slightly below the threshold but above the release level 1.0-1.5 s,
    # above again 1.5-2.5 s: no second request (not released). Then released, then above again.
    def profile(t):
        if t < 1.0 or 1.5 <= t < 2.5:
            return 6.0
        if t < 1.5:
            return 4.0
        if t < 3.0:
            return 1.0
        return 6.0
    requests = run(detector, profile, 0.0, 4.0)
    assert [round(stamp, 2) for stamp, _ in requests] == [0.3, 3.3]


def test_cooldown_blocks_a_quick_second_request():
    detector = InteractionDetector(SETTINGS)
    requests = run(detector, lambda t: 6.0 if t < 0.5 or t >= 0.7 else 0.0, 0.0, 3.0)
    # Second episode is due at 1.0 s but the cooldown runs until 2.3 s.
    assert [round(stamp, 2) for stamp, _ in requests] == [0.3, 2.3]


def test_a_gap_in_the_samples_restarts_the_hold_timer():
    detector = InteractionDetector(SETTINGS)
    assert run(detector, lambda t: 6.0, 0.0, 0.2) == []
    # 0.1 s without samples, then 0.25 s above: 0.45 s of wall time, but never 0.3 s observed.
    assert run(detector, lambda t: 6.0, 0.3, 0.55) == []
    assert len(run(detector, lambda t: 6.0, 0.55, 0.7)) == 1


def test_invalid_settings_are_rejected():
    with pytest.raises(ValueError, match="threshold"):
        InteractionDetector(InteractionSettings(threshold=0.0))
    detector = InteractionDetector(SETTINGS)
    with pytest.raises(ValueError, match="release_fraction"):
        detector.set_settings(InteractionSettings(release_fraction=1.5))
    assert detector.settings == SETTINGS
