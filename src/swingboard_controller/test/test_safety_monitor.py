"""SafetyMonitor logic: start-up, every check's trip/clear through the monitor, latching, reset,
stop-category arbitration, watchdog timing, limit changes. Real swingboard_dynamics model, time
injected (no sleeps)."""
import dataclasses
import math

import pytest

from swingboard_controller import safety_checks as checks
from swingboard_controller.safety_checks import CATEGORY_0, CATEGORY_1, CATEGORY_2, CATEGORY_NONE
from swingboard_controller.safety_checks import LEVEL_OK, LEVEL_STOP, LEVEL_WARN
from swingboard_controller.safety_monitor import (SESSION_IDLE, SESSION_PAUSING, SESSION_RUNNING, BoardSample,
                                                  SafetyLimits, SafetyMonitor, SetpointSample, TorqueSample,
                                                  validate_hard_limits)

DT = 0.001


@pytest.fixture(scope="module")
def model():
    from swingboard_dynamics import Linkage, LinkageDynamics, PatientLoad, default_config

    config = default_config()
    return Linkage(config), LinkageDynamics(config, load=PatientLoad(mass=4.5, distance=0.30))


class Bed:
    """Feeds a SafetyMonitor consistent inputs at 1 kHz: board at rest at board angle 0 unless told."""

    def __init__(self, model, limits=None, **changes):
        self.linkage, self.dynamics = model
        limits = (limits or SafetyLimits.defaults()).replaced(changes) if changes else (limits or SafetyLimits.defaults())
        self.monitor = SafetyMonitor(limits, self.linkage, self.dynamics)
        self.t = 100.0
        self.rest_crank_angle = float(self.linkage.crank_angle_for_board_angle(0.0, "forward"))

    def board(self, q=None, qd=0.0, qdd=0.0, measured_torque=None, dt=DT, stamp=None, **fields):
        self.t += dt
        q = self.rest_crank_angle if q is None else q
        if measured_torque is None:  # the model's torque: no interaction (0 for bad data)
            finite = all(math.isfinite(x) for x in (q, qd, qdd))
            measured_torque = self.dynamics.feedforward_torque(q, qd, qdd) if finite else 0.0
        sample = BoardSample(self.t if stamp is None else stamp, q, qd, qdd, measured_torque, **fields)
        return self.monitor.board_state(sample, self.t)

    def setpoint(self, board_angle=0.0, stamp=None, **fields):
        values = dict(crank_angle=self.rest_crank_angle, crank_velocity=0.0, crank_acceleration=0.0,
                      board_angle=board_angle, board_velocity=0.0)
        values.update(fields)
        return self.monitor.setpoint(SetpointSample(self.t if stamp is None else stamp, **values), self.t)

    def torque(self, torque=0.0, stamp=None, **fields):
        return self.monitor.torque_command(TorqueSample(self.t if stamp is None else stamp, torque, **fields),
                                           self.t)

    def cycle(self, board=None, setpoint=None, torque=None, dt=DT):
        """One control cycle: board state, setpoint, torque command (in that order); returns the verdict."""
        self.board(**{"dt": dt, **(board or {})})
        self.setpoint(**(setpoint or {}))
        return self.torque(**(torque or {}))

    def armed(self, cycles=3):
        for _ in range(cycles):
            verdict = self.cycle()
        assert verdict.level == LEVEL_OK and self.monitor.armed, verdict.describe()
        return self


def codes(verdict, present=None):
    return {f.fault.code for f in verdict.faults if present is None or f.present == present}


def test_start_up_is_stop_not_latched_until_every_input_arrived(model):
    bed = Bed(model)
    verdict = bed.monitor.evaluate(bed.t)
    assert verdict.level == LEVEL_STOP and verdict.stop_category == CATEGORY_0 and not verdict.latched
    assert codes(verdict) == {400, 401, 402}
    assert all("not yet received" in f.text for f in verdict.faults)
    verdict = bed.board()
    assert codes(verdict) == {401, 402} and not verdict.latched
    verdict = bed.setpoint()
    assert codes(verdict) == {402}
    verdict = bed.torque()
    assert verdict.level == LEVEL_OK and verdict.stop_category == CATEGORY_NONE and bed.monitor.armed
    assert any(event.startswith("armed") for event in bed.monitor.drain_events())


def test_before_arming_a_stop_does_not_latch(model):
    bed = Bed(model)
    verdict = bed.cycle(board={"fault_flags": 8})
    assert verdict.level == LEVEL_STOP and not verdict.latched and 300 in codes(verdict)
    verdict = bed.cycle()
    assert verdict.level == LEVEL_OK and not verdict.latched


def _speed_per_crank_velocity(bed):
    _, velocity, _ = bed.linkage.board_point_motion(bed.rest_crank_angle, 1.0, 0.0)
    return math.hypot(*velocity[:2])


def _acceleration_per_crank_acceleration(bed):
    _, _, acceleration = bed.linkage.board_point_motion(bed.rest_crank_angle, 0.0, 1.0)
    return math.hypot(*acceleration[:2])


# Each case: limit changes, then (violating cycle inputs, clearing cycle inputs), expected fault code.
def _violations(bed):
    speed_unit = _speed_per_crank_velocity(bed)
    acceleration_unit = _acceleration_per_crank_acceleration(bed)
    q_flexed = float(bed.linkage.crank_angle_for_board_angle(0.05, "forward"))
    model_torque = bed.dynamics.feedforward_torque(bed.rest_crank_angle, 0.0, 0.0)
    return {
        "board_range": ({"board_flexion_limit": 0.02, "board_range_margin": 0.01},
                        {"board": {"q": q_flexed}, "setpoint": {"board_angle": 0.05}}, 100),
        "board_speed": ({"max_board_speed": 0.2},
                        {"board": {"qd": 0.3 / speed_unit, "dt": 0.01}}, 101),
        "board_acceleration": ({"max_board_acceleration": 0.5, "board_acceleration_persistence": 0.0},
                               {"board": {"qdd": 1.0 / acceleration_unit}}, 102),
        "commanded_torque": ({}, {"torque": {"torque": -SafetyLimits.defaults().max_commanded_torque * 1.01}}, 103),
        "measured_torque": ({"measured_torque_persistence": 0.0},
                            {"board": {"measured_torque": SafetyLimits.defaults().max_measured_torque * 1.01}}, 104),
        "tracking_error": ({"tracking_error_persistence": 0.0}, {"setpoint": {"board_angle": 0.2}}, 105),
        "interaction_torque": ({"interaction_torque_persistence": 0.0},
                               {"board": {"measured_torque": model_torque + 1.01 * SafetyLimits.defaults().max_interaction_torque}}, 106),
        "board_state_not_finite": ({}, {"board": {"qd": math.nan}}, 200),
        "board_state_other_field_not_finite": ({}, {"board": {"other_fields": {"board_angle": math.inf}}}, 200),
        "setpoint_not_finite": ({}, {"setpoint": {"board_angle": math.nan}}, 201),
        "torque_command_not_finite": ({}, {"torque": {"feedback_torque": -math.inf}}, 202),
        "board_state_time_backwards": ({}, {"board": {"stamp": 1.0}}, 210),
        "setpoint_time_backwards": ({}, {"setpoint": {"stamp": 1.0}}, 211),
        "torque_command_time_backwards": ({}, {"torque": {"stamp": 1.0}}, 212),
        "crank_angle_jump": ({}, {"board": {"q": bed.rest_crank_angle + 0.2}}, 220),
        "crank_velocity_jump": ({"max_board_speed": 1.0}, {"board": {"qd": 10.0}}, 221),
        "crank_velocity_implausible": ({"plausible_crank_velocity": 5.0, "crank_velocity_jump_tolerance": 10.0},
                                       {"board": {"qd": 6.0, "dt": 0.01}}, 222),
        "driver_fault_flags": ({}, {"board": {"fault_flags": 1}}, 300),
        "drive_fault_state": ({}, {"board": {"drive_state": checks.DRIVE_STATE_FAULT}}, 301),
    }


CASES = ["board_range", "board_speed", "board_acceleration", "commanded_torque", "measured_torque",
         "tracking_error", "interaction_torque", "board_state_not_finite", "board_state_other_field_not_finite",
         "setpoint_not_finite", "torque_command_not_finite", "board_state_time_backwards",
         "setpoint_time_backwards", "torque_command_time_backwards", "crank_angle_jump", "crank_velocity_jump",
         "crank_velocity_implausible", "driver_fault_flags", "drive_fault_state"]


@pytest.mark.parametrize("case", CASES)
def test_each_check_trips_latches_and_resets_once_cleared(model, case):
    probe = Bed(model)
    changes, violating, code = _violations(probe)[case]
    bed = Bed(model, **changes).armed()
    verdict = bed.cycle(**violating)
    fault = checks.FAULTS_BY_CODE[code]
    assert verdict.level == LEVEL_STOP and verdict.latched, verdict.describe()
    assert code in codes(verdict, present=True), verdict.describe()
    assert verdict.stop_category == min(f.fault.category for f in verdict.faults)
    assert verdict.stop_category <= fault.category
    ok, message = bed.monitor.reset("try while present", bed.t)
    assert not ok and f"{code} {fault.name}" in message
    # Cause gone: still STOP (latched), now resettable.
    for _ in range(3):
        verdict = bed.cycle()
    assert verdict.level == LEVEL_STOP and code in codes(verdict, present=False), verdict.describe()
    assert not codes(verdict, present=True)
    ok, message = bed.monitor.reset("cleared", bed.t)
    assert ok and f"{code} {fault.name}" in message
    assert bed.cycle().level == LEVEL_OK


def test_measured_values_within_limits_warn_near_them_and_do_not_latch(model):
    bed = Bed(model, max_board_speed=0.2).armed()
    speed_unit = _speed_per_crank_velocity(bed)
    verdict = bed.cycle(board={"qd": 0.19 / speed_unit, "dt": 0.01})
    assert verdict.level == LEVEL_WARN and codes(verdict) == {101} and not verdict.latched
    assert "limit 0.2 m/s" in verdict.faults[0].text
    assert bed.cycle(board={"qd": 0.0, "dt": 0.01}).level == LEVEL_OK


def test_the_speed_check_uses_the_linkage_motion_of_board_point_e(model):
    bed = Bed(model).armed()
    q, qd, qdd = bed.rest_crank_angle + 0.3, 1.5, 2.0
    bed.board(q=q, qd=qd, qdd=qdd, dt=0.05)
    _, velocity, acceleration = bed.linkage.board_point_motion(q, qd, qdd)
    board_angle, speed, acceleration_norm = bed.monitor.board_motion
    assert board_angle == pytest.approx(bed.linkage.board_angle(q))
    assert speed == pytest.approx(math.hypot(*velocity[:2]))
    assert acceleration_norm == pytest.approx(math.hypot(*acceleration[:2]))


def test_interaction_torque_is_not_judged_while_the_drive_is_not_enabled(model):
    bed = Bed(model, interaction_torque_persistence=0.0).armed()
    verdict = bed.cycle(board={"measured_torque": 0.0, "drive_state": checks.DRIVE_STATE_FAULT - 3})
    assert 106 not in codes(verdict)


def test_persistence_delays_the_trip_of_estimated_signals(model):
    bed = Bed(model, interaction_torque_persistence=0.1).armed()
    excess = bed.dynamics.feedforward_torque(bed.rest_crank_angle, 0, 0) + 1.5 * bed.monitor.limits.max_interaction_torque
    for _ in range(99):
        verdict = bed.cycle(board={"measured_torque": excess})
        assert verdict.level == LEVEL_WARN, verdict.describe()
    for _ in range(2):
        verdict = bed.cycle(board={"measured_torque": excess})
    assert verdict.level == LEVEL_STOP and 106 in codes(verdict)


def test_hand_switch_latches_category_1_and_blocks_reset_while_held(model):
    bed = Bed(model).armed()
    verdict = bed.monitor.hand_switch(True, bed.t)
    assert verdict.level == LEVEL_STOP and verdict.stop_category == CATEGORY_1 and verdict.latched
    ok, message = bed.monitor.reset("therapist", bed.t)
    assert not ok and "500 hand_switch" in message
    bed.monitor.hand_switch(False, bed.t)
    assert bed.cycle().level == LEVEL_STOP
    assert bed.monitor.reset("released", bed.t)[0]
    assert bed.cycle().level == LEVEL_OK


def test_hand_switch_latches_even_before_arming(model):
    bed = Bed(model)
    bed.monitor.hand_switch(True, bed.t)
    bed.monitor.hand_switch(False, bed.t)
    verdict = bed.cycle()
    assert verdict.level == LEVEL_STOP and verdict.latched and codes(verdict) == {500}


def test_emergency_stop_service_latches_category_1_with_its_reason(model):
    bed = Bed(model).armed()
    verdict = bed.monitor.emergency_stop("patient distressed", bed.t)
    assert verdict.level == LEVEL_STOP and verdict.stop_category == CATEGORY_1 and verdict.latched
    assert "patient distressed" in verdict.faults[0].text
    assert bed.cycle().level == LEVEL_STOP
    ok, message = bed.monitor.reset("checked", bed.t)
    assert ok and "501 emergency_stop" in message
    assert bed.cycle().level == LEVEL_OK
    assert bed.monitor.reset("again", bed.t) == (True, "nothing latched")


def test_category_0_wins_over_category_1(model):
    bed = Bed(model).armed()
    bed.monitor.emergency_stop("test", bed.t)
    assert bed.cycle().stop_category == CATEGORY_1
    verdict = bed.cycle(board={"fault_flags": 4})
    assert verdict.stop_category == CATEGORY_0 and codes(verdict) == {300, 501}
    # The Category 0 fault stays latched after its cause clears.
    assert bed.cycle().stop_category == CATEGORY_0


def test_session_pause_is_warn_category_2_not_a_stop(model):
    bed = Bed(model).armed()
    verdict = bed.monitor.session(SESSION_PAUSING, bed.t, "PAUSING")
    assert verdict.level == LEVEL_WARN and verdict.stop_category == CATEGORY_2 and not verdict.latched
    assert bed.monitor.session(SESSION_RUNNING, bed.t, "RUNNING").level == LEVEL_OK


@pytest.mark.parametrize("name,timeout", [("board_state", 0.05), ("setpoint", 0.1), ("torque_command", 0.05)])
def test_each_watchdog_trips_after_its_own_timeout_and_latches_category_0(model, name, timeout):
    bed = Bed(model, board_state_timeout=0.05, setpoint_timeout=0.1, torque_command_timeout=0.05).armed()
    feeders = {"board_state": bed.board, "setpoint": bed.setpoint, "torque_command": bed.torque}
    start = bed.t
    code = {"board_state": 400, "setpoint": 401, "torque_command": 402}[name]
    while bed.t - start < timeout - 2 * DT:
        bed.t += DT
        for other, feed in feeders.items():
            if other != name:
                feed(**({"dt": 0.0} if other == "board_state" else {}))
        assert bed.monitor.evaluate(bed.t).level == LEVEL_OK
    verdict = bed.monitor.evaluate(start + timeout + 1e-6)
    assert verdict.level == LEVEL_STOP and verdict.stop_category == CATEGORY_0 and codes(verdict) == {code}
    assert f"timeout {timeout:.3f} s" in verdict.faults[0].text
    assert verdict.latched


def test_widening_is_refused_while_a_session_runs_and_narrowing_applies_at_once(model):
    bed = Bed(model, max_board_speed=0.5).armed()
    bed.monitor.session(SESSION_RUNNING, bed.t, "RUNNING")
    ok, message = bed.monitor.update_limits({"max_board_speed": 0.8})
    assert not ok and "max_board_speed 0.5 -> 0.8" in message and "session runs" in message
    assert bed.monitor.limits.max_board_speed == 0.5
    ok, _ = bed.monitor.update_limits({"max_board_speed": 0.2})
    assert ok and bed.monitor.limits.max_board_speed == 0.2
    speed_unit = _speed_per_crank_velocity(bed)
    assert bed.cycle(board={"qd": 0.3 / speed_unit, "dt": 0.01}).level == LEVEL_STOP
    # A mixed change with one widening is refused as a whole.
    ok, message = bed.monitor.update_limits({"max_board_speed": 0.1, "setpoint_timeout": 0.3})
    assert not ok and "setpoint_timeout" in message and bed.monitor.limits.max_board_speed == 0.2
    bed.monitor.session(SESSION_IDLE, bed.t, "IDLE")
    assert bed.monitor.update_limits({"max_board_speed": 0.8})[0]


def test_limits_outside_their_range_are_rejected_with_the_reason(model):
    bed = Bed(model)
    ok, message = bed.monitor.update_limits({"max_board_speed": 1.5})
    assert not ok and "hard limit 1" in message
    ok, message = bed.monitor.update_limits({"max_board_speed": math.nan})
    assert not ok and "not a finite number" in message
    ok, message = bed.monitor.update_limits({"no_such_limit": 1.0})
    assert not ok and "not a safety limit" in message
    assert bed.monitor.limits == SafetyLimits.defaults()


def test_configured_hard_limits_may_lower_but_not_raise_the_shipped_ceiling(model):
    lowered = validate_hard_limits({"max_board_speed": 0.6})
    assert lowered["max_board_speed"] == 0.6
    with pytest.raises(ValueError, match="hard_max_board_speed=2"):
        validate_hard_limits({"max_board_speed": 2.0})
    with pytest.raises(ValueError, match="outside"):
        SafetyMonitor(SafetyLimits.defaults(), *model, hard_limits={"max_board_speed": 0.6})
    limits = dataclasses.replace(SafetyLimits.defaults(), max_board_speed=0.5)
    monitor = SafetyMonitor(limits, *model, hard_limits={"max_board_speed": 0.6})
    assert not monitor.update_limits({"max_board_speed": 0.7})[0]


def test_kinematics_failure_is_a_category_0_stop(model):
    linkage, dynamics = model

    class BrokenLinkage:
        """The real linkage, except that it cannot close beyond a crank angle (as solve() may)."""

        def board_angle(self, q):
            if q > 50.0:
                raise ValueError("the linkage cannot close")
            return linkage.board_angle(q)

        def board_point_motion(self, q, qd, qdd):
            return linkage.board_point_motion(q, qd, qdd)

        def crank_angle_for_board_angle(self, board_angle, stroke):
            return linkage.crank_angle_for_board_angle(board_angle, stroke)

    bed = Bed((BrokenLinkage(), dynamics), crank_angle_jump_tolerance=0.1, plausible_crank_velocity=60.0).armed()
    verdict = bed.cycle(board={"q": 51.0, "dt": 1.0})
    assert verdict.level == LEVEL_STOP and verdict.stop_category == CATEGORY_0 and 230 in codes(verdict)


def test_events_record_trips_resets_and_limit_changes(model):
    bed = Bed(model).armed()
    bed.monitor.drain_events()
    bed.cycle(board={"fault_flags": 16})
    bed.cycle()
    bed.monitor.reset("bus fixed", bed.t)
    bed.monitor.update_limits({"max_board_speed": 0.9})
    events = bed.monitor.drain_events()
    assert any("STOP latched: 300 driver_fault_flags" in e and "BUS_ERROR" in e for e in events)
    assert any("reset (bus fixed): cleared 300 driver_fault_flags" in e for e in events)
    assert any("limits changed: max_board_speed 1 -> 0.9" in e for e in events)
    assert bed.monitor.drain_events() == []


def test_the_monitors_own_stall_is_not_counted_against_the_inputs(model):
    bed = Bed(model, board_state_timeout=0.05, setpoint_timeout=0.05, torque_command_timeout=0.05).armed()
    assert bed.monitor.limits.max_monitor_gap == 0.1
    bed.monitor.drain_events()
    # The monitor's process did not run for 0.08 s (within its own bound); then the queued
    # board state is taken first.
    verdict = bed.board(dt=0.08)
    assert verdict.level == LEVEL_OK, verdict.describe()
    assert any("monitor did not run for 0.080 s" in e for e in bed.monitor.drain_events())
    # The other queued inputs follow at once: still OK.
    assert bed.cycle().level == LEVEL_OK
    # A dead input still trips one timeout after the monitor runs again.
    start = bed.t
    while bed.t - start < 0.05 - 2 * DT:
        bed.board()
        bed.torque()
        assert bed.monitor.evaluate(bed.t).level == LEVEL_OK
    verdict = bed.monitor.evaluate(start + 0.05 + 2 * DT)
    assert verdict.level == LEVEL_STOP and codes(verdict) == {401}


def test_a_stall_beyond_the_monitors_own_bound_is_a_latched_category_0_fault(model):
    """Starved or stopped for 0.3 s (bound 0.1 s): fault 901 at the first evaluation after it,
    latched; the inputs' watchdogs are still not charged with it; the reset clears it once the
    monitor runs in time again."""
    bed = Bed(model, board_state_timeout=0.05, setpoint_timeout=0.05, torque_command_timeout=0.05).armed()
    bed.monitor.drain_events()
    verdict = bed.board(dt=0.3)
    assert verdict.level == LEVEL_STOP and verdict.stop_category == CATEGORY_0 and verdict.latched
    assert codes(verdict) == {901}
    fault = verdict.faults[0]
    assert fault.fault.name == "monitor_not_run" and "0.300 s (bound 0.1 s)" in fault.text
    assert any("STOP latched: 901 monitor_not_run" in e for e in bed.monitor.drain_events())
    verdict = bed.cycle()                       # running in time again: cause gone, latch held
    assert verdict.level == LEVEL_STOP and codes(verdict, present=True) == set()
    assert bed.monitor.reset("checked", bed.t)[0]
    assert bed.cycle().level == LEVEL_OK


def test_the_monitors_bound_may_be_narrowed_not_widened_in_a_session(model):
    bed = Bed(model).armed()
    bed.monitor.session(SESSION_RUNNING, bed.t)
    assert not bed.monitor.update_limits({"max_monitor_gap": 0.5})[0]
    assert bed.monitor.update_limits({"max_monitor_gap": 0.02})[0]
    assert codes(bed.board(dt=0.025)) >= {901}


def test_gaps_shorter_than_the_stall_threshold_count_fully(model):
    bed = Bed(model, board_state_timeout=0.01, setpoint_timeout=0.01, torque_command_timeout=0.01).armed()
    assert bed.monitor.stall_threshold == 0.03
    verdict = bed.board(dt=0.02)
    assert verdict.level == LEVEL_STOP and codes(verdict) == {401, 402}


def test_tracking_error_is_judged_only_while_the_drive_is_enabled(model):
    bed = Bed(model, tracking_error_persistence=0.0)
    held = {"drive_state": checks.DRIVE_STATE_OPERATION_ENABLED - 1}  # Switched on: brake holding
    for _ in range(3):
        verdict = bed.cycle(board=held, setpoint={"board_angle": 0.3})
    assert verdict.level == LEVEL_OK and bed.monitor.armed, verdict.describe()
    verdict = bed.cycle(setpoint={"board_angle": 0.3})
    assert verdict.level == LEVEL_STOP and 105 in codes(verdict)


def test_a_torque_command_from_the_future_is_rejected_without_blocking_the_reset(model):
    """One command stamped +1 h: STOP while it is the latest, then the next correct command
    clears the cause and the reset succeeds (before: every later stamp looked backwards for an
    hour and the reset was refused)."""
    bed = Bed(model).armed()
    future = bed.monitor.torque_command(TorqueSample(bed.t + 3600.0, 0.0, received=bed.t), bed.t)
    assert future.level == LEVEL_STOP and 212 in codes(future, present=True)
    assert "in the future" in next(f.text for f in future.faults if f.fault.code == 212)
    for _ in range(3):
        bed.board()
        bed.setpoint()
        verdict = bed.monitor.torque_command(TorqueSample(bed.t, 0.0, received=bed.t), bed.t)
    assert 212 not in codes(verdict, present=True), verdict.describe()
    ok, message = bed.monitor.reset("checked", bed.t)
    assert ok, message
    assert bed.monitor.evaluate(bed.t).level == LEVEL_OK


def _tracking_stop(verdict):
    return any(f.fault.code == 105 and f.level == LEVEL_STOP for f in verdict.faults)


def _alternating_tracking(bed, cycles, every=2):
    """Setpoint 0.3 rad off the board for every cycle but one in ``every`` (back on it): returns
    whether 105 tripped."""
    for k in range(cycles):
        verdict = bed.cycle(setpoint={"board_angle": 0.0 if k % every == every - 1 else 0.3})
        if _tracking_stop(verdict):
            return True
    return False


@pytest.mark.parametrize("every", [2, 10])
def test_tracking_error_trips_though_a_sample_in_the_window_comes_between_those_outside(model, every):
    """The board off its setpoint for 1/2 (or 9/10) of the samples over the persistence time,
    the other samples back in the window (a setpoint that alternates). Before: every in-window
    sample restarted the persistence time, so 105 never tripped (here in 1 s, 20 persistence
    times). Now the time outside the window is counted over a span of persistence /
    tracking_error_fraction (default 0.5): it trips once half of that span was outside."""
    bed = Bed(model).armed()
    persistence = bed.monitor.limits.tracking_error_persistence
    assert _alternating_tracking(bed, round(20 * persistence / DT), every)


def test_tracking_error_does_not_trip_on_single_samples_outside_the_window(model):
    """Noise: one sample in ten outside the window (a tenth of the span, well below half of it)."""
    bed = Bed(model).armed()
    for k in range(1000):
        verdict = bed.cycle(setpoint={"board_angle": 0.3 if k % 10 == 0 else 0.0})
        assert not _tracking_stop(verdict), (k, verdict.describe())
