"""Unit conversions (the one place): scaling both ways, saturation, INT32 position unwrapping."""
import math

import pytest
from hypothesis import given, strategies as st

from swingboard_driver.units import INT32_SPAN, DriveScaling, PositionUnwrapper, wrap_int32

SCALING = DriveScaling(131072, 10.0, 1.27)


def test_one_crank_revolution_is_ratio_times_encoder_increments():
    assert SCALING.crank_angle(131072 * 10) == pytest.approx(2 * math.pi)
    assert SCALING.position_increments(math.pi) == pytest.approx(655360)
    assert SCALING.crank_velocity(131072 * 10) == pytest.approx(2 * math.pi)


def test_torque_per_mille_of_rated_torque_through_the_reducer():
    assert SCALING.crank_torque(1000) == pytest.approx(12.7)       # rated 1.27 N*m x 10
    assert SCALING.torque_per_mille(12.7) == 1000
    assert SCALING.torque_per_mille(-3.81) == -300
    assert SCALING.torque_per_mille(1e9) == 32767                 # INT16 saturation, never wraps
    assert SCALING.torque_per_mille(-1e9) == -32768


def test_drive_units_of_limits():
    assert SCALING.crank_rpm_to_motor_rpm(20.0) == 200.0
    assert SCALING.crank_acceleration_to_increments(1.0) == pytest.approx(131072 * 10 / (2 * math.pi))


@pytest.mark.parametrize("kwargs", [dict(encoder_increments_per_rev=0), dict(gear_ratio=0.0),
                                    dict(rated_torque=-1.0), dict(gear_ratio=float("nan"))])
def test_bad_scaling_is_rejected(kwargs):
    values = dict(encoder_increments_per_rev=131072, gear_ratio=10.0, rated_torque=1.27)
    values.update(kwargs)
    with pytest.raises(ValueError):
        DriveScaling(**values)


@given(st.integers(-(1 << 40), 1 << 40), st.lists(st.integers(-(1 << 30), 1 << 30), min_size=1, max_size=50))
def test_unwrapping_recovers_the_continuous_position(start, steps):
    unwrapper = PositionUnwrapper()
    position = start
    assert unwrapper.update(wrap_int32(position)) == wrap_int32(start)
    offset = start - wrap_int32(start)
    for step in steps:
        position += step
        assert unwrapper.update(wrap_int32(position)) + offset == position


def test_unwrapping_across_the_int32_wrap_both_ways():
    unwrapper = PositionUnwrapper()
    top = (1 << 31) - 10
    assert unwrapper.update(top) == top
    assert unwrapper.update(wrap_int32(top + 100)) == top + 100     # raw value is negative here
    assert wrap_int32(top + 100) < 0
    assert unwrapper.update(top - 50) == top - 50
    assert INT32_SPAN == 1 << 32
