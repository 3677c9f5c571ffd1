"""Fuzzed inputs (hypothesis): random, NaN, infinite, huge, negative and out-of-order data never
crash the monitor, always give a consistent verdict, and never give OK on bad data."""
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swingboard_controller.safety_checks import (CATEGORY_0, CATEGORY_1, CATEGORY_2, CATEGORY_NONE, LEVEL_OK,
                                                 LEVEL_STOP, LEVEL_WARN)
from swingboard_controller.safety_monitor import (BoardSample, SafetyLimits, SafetyMonitor, SetpointSample,
                                                  TorqueSample)


@pytest.fixture(scope="module")
def model():
    from swingboard_dynamics import Linkage, LinkageDynamics, PatientLoad, default_config

    config = default_config()
    return Linkage(config), LinkageDynamics(config, load=PatientLoad(mass=4.5, distance=0.30))


any_float = st.floats(allow_nan=True, allow_infinity=True)
plain_float = st.floats(min_value=-10.0, max_value=10.0)
value = st.one_of(plain_float, any_float, st.sampled_from([0.0, -0.0, 1e300, -1e300, 5e-324, math.nan, math.inf]))
stamp_step = st.one_of(st.floats(min_value=-1.0, max_value=1.0), st.just(0.001), any_float)
now_step = st.floats(min_value=0.0, max_value=0.2)

board_event = st.tuples(st.just("board"), stamp_step, value, value, value, value,
                        st.integers(min_value=-5, max_value=2**33), st.integers(min_value=0, max_value=300))
setpoint_event = st.tuples(st.just("setpoint"), stamp_step, value, value)
torque_event = st.tuples(st.just("torque"), stamp_step, value)
other_event = st.one_of(st.tuples(st.just("hand_switch"), st.booleans()),
                        st.tuples(st.just("reset"), st.text(max_size=20)),
                        st.tuples(st.just("estop"), st.text(max_size=20)),
                        st.tuples(st.just("session"), st.integers(min_value=-3, max_value=300)),
                        st.tuples(st.just("limits"), st.sampled_from(["max_board_speed", "board_state_timeout",
                                                                      "warn_fraction"]), value),
                        st.tuples(st.just("evaluate")))
event = st.tuples(now_step, st.one_of(board_event, setpoint_event, torque_event, other_event))


def _consistent(verdict):
    assert verdict.level in (LEVEL_OK, LEVEL_WARN, LEVEL_STOP)
    if verdict.level == LEVEL_STOP:
        assert verdict.stop_category in (CATEGORY_0, CATEGORY_1) and verdict.faults
    elif verdict.level == LEVEL_WARN:
        assert verdict.stop_category in (CATEGORY_2, CATEGORY_NONE) and verdict.faults
        assert not verdict.latched
    else:
        assert verdict.stop_category == CATEGORY_NONE and not verdict.faults and not verdict.latched


def _bad_board(sample, linkage, limits):
    """True if the sample is bad data by an independent reading of the rules."""
    numbers = (sample.stamp, sample.crank_angle, sample.crank_velocity, sample.crank_acceleration,
               sample.measured_torque)
    if not all(math.isfinite(x) for x in numbers) or sample.fault_flags != 0 or sample.drive_state in (6, 7):
        return True
    if abs(sample.crank_velocity) > limits.plausible_crank_velocity:
        return True
    try:
        _, velocity, _ = linkage.board_point_motion(sample.crank_angle, sample.crank_velocity,
                                                    sample.crank_acceleration)
    except (ValueError, ArithmeticError):
        return True
    return not math.hypot(*velocity[:2]) <= limits.max_board_speed


@settings(max_examples=300, deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(event, max_size=60))
def test_random_event_sequences_never_crash_and_never_pass_bad_board_data(model, events):
    linkage, dynamics = model
    monitor = _armed_monitor(model)
    now = 0.003
    stamps = {"board": now, "setpoint": now, "torque": now}
    for step, (kind, *args) in events:
        now += step
        if kind in stamps:
            stamps[kind] = stamps[kind] + args[0] if math.isfinite(args[0]) else args[0]
        if kind == "board":
            _, q, qd, qdd, torque, flags, drive_state = args
            sample = BoardSample(stamps["board"], q, qd, qdd, torque, fault_flags=flags, drive_state=drive_state)
            verdict = monitor.board_state(sample, now)
            if _bad_board(sample, linkage, monitor.limits):
                assert verdict.level == LEVEL_STOP, (sample, verdict.describe())
        elif kind == "setpoint":
            verdict = monitor.setpoint(SetpointSample(stamps["setpoint"], args[1], 0.0, 0.0, args[2]), now)
            if not (math.isfinite(args[1]) and math.isfinite(args[2]) and math.isfinite(stamps["setpoint"])):
                assert verdict.level == LEVEL_STOP
        elif kind == "torque":
            verdict = monitor.torque_command(TorqueSample(stamps["torque"], args[1]), now)
            if not (math.isfinite(args[1]) and abs(args[1]) <= monitor.limits.max_commanded_torque):
                assert verdict.level == LEVEL_STOP
        elif kind == "hand_switch":
            verdict = monitor.hand_switch(args[0], now)
            if args[0]:
                assert verdict.level == LEVEL_STOP
        elif kind == "reset":
            ok, message = monitor.reset(args[0], now)
            assert isinstance(message, str) and message
            verdict = monitor.verdict
            if not ok:
                assert verdict.level == LEVEL_STOP
        elif kind == "estop":
            verdict = monitor.emergency_stop(args[0], now)
            assert verdict.level == LEVEL_STOP and verdict.latched
        elif kind == "session":
            verdict = monitor.session(args[0], now)
        elif kind == "limits":
            before = monitor.limits
            ok, message = monitor.update_limits({args[0]: args[1]})
            if not math.isfinite(args[1]):
                assert not ok and monitor.limits == before
            verdict = monitor.evaluate(now)
        else:
            verdict = monitor.evaluate(now)
        _consistent(verdict)


def _armed_monitor(model):
    linkage, dynamics = model
    monitor = SafetyMonitor(SafetyLimits.defaults(), linkage, dynamics)
    rest = float(linkage.crank_angle_for_board_angle(0.0, "forward"))
    for step in range(1, 4):
        t = step * 0.001
        monitor.board_state(BoardSample(t, rest, 0.0, 0.0, dynamics.feedforward_torque(rest, 0, 0)), t)
        monitor.setpoint(SetpointSample(t, rest, 0.0, 0.0, 0.0), t)
        assert monitor.torque_command(TorqueSample(t, 0.0), t).level == LEVEL_OK
    return monitor


@settings(max_examples=200, deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(q=value, qd=value, qdd=value, torque=value, stamp_offset=st.floats(min_value=-10.0, max_value=-1e-6))
def test_an_armed_monitor_stops_on_any_bad_or_out_of_order_sample_and_stays_stopped(model, q, qd, qdd, torque,
                                                                                     stamp_offset):
    linkage, dynamics = model
    monitor = _armed_monitor(model)
    rest = float(linkage.crank_angle_for_board_angle(0.0, "forward"))
    t = 0.003
    bad_values = not all(math.isfinite(x) for x in (q, qd, qdd, torque))
    stamp = t + (stamp_offset if not bad_values else 0.001)
    verdict = monitor.board_state(BoardSample(stamp, q, qd, qdd, torque), t + 0.001)
    assert verdict.level == LEVEL_STOP and verdict.latched, verdict.describe()
    # Good data afterwards do not clear the latch.
    for step in range(2, 5):
        now = t + step * 0.001
        verdict = monitor.board_state(BoardSample(now + 20.0, rest, 0.0, 0.0, dynamics.feedforward_torque(rest, 0, 0)),
                                      now)
        assert verdict.level == LEVEL_STOP


@settings(max_examples=15, deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(amplitude=st.floats(min_value=0.0, max_value=2.0), frequency=st.floats(min_value=0.05, max_value=1.0),
       spin_velocity=st.sampled_from([0.0, 0.0, 1.0, -2.0]), start=st.floats(min_value=-10.0, max_value=10.0),
       delays=st.lists(st.floats(min_value=0.0, max_value=0.0005), min_size=50, max_size=50))
def test_smooth_motion_within_the_limits_never_stops(model, amplitude, frequency, spin_velocity, start, delays):
    """The converse: good data never give a STOP (no false trips from the plausibility checks)."""
    from hypothesis import assume

    linkage, dynamics = model
    omega = 2.0 * math.pi * frequency
    limits = SafetyLimits.defaults()
    samples = []
    for step in range(800):
        t = step * 0.001
        q = start + spin_velocity * t + amplitude * math.sin(omega * t)
        qd = spin_velocity + amplitude * omega * math.cos(omega * t)
        qdd = -amplitude * omega ** 2 * math.sin(omega * t)
        _, velocity, acceleration = linkage.board_point_motion(q, qd, qdd)
        torque = dynamics.feedforward_torque(q, qd, qdd)
        assume(math.hypot(*velocity[:2]) < 0.9 * limits.max_board_speed)
        assume(math.hypot(*acceleration[:2]) < 0.9 * limits.max_board_acceleration)
        assume(abs(torque) < 0.9 * limits.max_commanded_torque)
        samples.append((t, q, qd, qdd, torque, float(linkage.board_angle(q))))
    monitor = SafetyMonitor(limits, linkage, dynamics)
    for index, (t, q, qd, qdd, torque, board_angle) in enumerate(samples):
        now = 100.0 + t + delays[index % len(delays)]
        stamp = 50.0 + t
        monitor.board_state(BoardSample(stamp, q, qd, qdd, torque, commanded_torque=torque), now)
        monitor.setpoint(SetpointSample(stamp, q, qd, qdd, board_angle), now)
        verdict = monitor.torque_command(TorqueSample(stamp, torque, feedforward_torque=torque), now)
        assert verdict.level != LEVEL_STOP, (t, verdict.describe())
    assert monitor.armed
