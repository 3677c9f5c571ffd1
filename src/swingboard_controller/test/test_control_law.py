"""Logic tests of the control law: each part, saturation, anti-windup, bumpless transfer, time step, stale input.

The law takes its model by injection; these tests use a one-inertia model with a known closed form
(``J*qdd + b*qd + G``) so every part of the command can be checked exactly. The law with the real
swingboard_dynamics model is covered in test_control_law_dynamics.py and the closed-loop tests.
"""
from dataclasses import dataclass, replace

import math

import pytest

from swingboard_controller.control_law import (ControlLaw, ControlSettings, MeasuredState, PidGains,
                                               Reference)


@dataclass
class Breakdown:
    total: float


class InertiaModel:
    """J*qdd + b*qd + G, N*m: a model whose torque the test can compute by hand."""

    def __init__(self, inertia=0.5, damping=0.2, gravity=3.0):
        self.inertia, self.damping, self.gravity = inertia, damping, gravity

    def inverse_dynamics(self, q, qd, qdd):
        return Breakdown(self.inertia * qdd + self.damping * qd + self.gravity)


GAINS = PidGains(proportional=200.0, integral=400.0, derivative=10.0)
SETTINGS = ControlSettings(torque_limit=100.0, torque_rate_limit=1e6, integral_limit=20.0,
                           derivative_filter_time=0.0, max_time_step=0.002, max_state_age=0.02,
                           transition_time=0.0)
DT = 0.001


def make_law(mode="ff_pid", gains=GAINS, **settings):
    return ControlLaw(InertiaModel(), gains, replace(SETTINGS, **settings), mode)


def state(t, q=0.0, qd=0.0, applied=0.0):
    return MeasuredState(stamp=t, crank_angle=q, crank_velocity=qd, applied_torque=applied)


def test_each_part_of_the_command():
    law = make_law()
    reference = Reference(crank_angle=0.1, crank_velocity=0.5, crank_acceleration=2.0)
    first = law.update(reference, state(0.0, q=0.09, qd=0.4), now=0.0)
    # First cycle: dt = 0, so no integral yet.
    assert first.feedforward_torque == pytest.approx(0.5 * 2.0 + 0.2 * 0.5 + 3.0)
    assert first.proportional_torque == pytest.approx(200.0 * 0.01)
    assert first.derivative_torque == pytest.approx(10.0 * 0.1)
    assert first.integral_torque == 0.0
    second = law.update(reference, state(DT, q=0.09, qd=0.4), now=DT)
    assert second.integral_torque == pytest.approx(400.0 * 0.01 * DT)
    assert second.feedback_torque == pytest.approx(
        second.proportional_torque + second.integral_torque + second.derivative_torque)
    assert second.torque == pytest.approx(second.feedforward_torque + second.feedback_torque)
    assert second.crank_angle_error == pytest.approx(0.01)
    assert second.crank_velocity_error == pytest.approx(0.1)
    assert not second.saturated and second.torque_given


@pytest.mark.parametrize("mode, has_ff, has_fb", [("ff_pid", True, True), ("pid_only", False, True),
                                                  ("ff_only", True, False)])
def test_modes_select_the_parts(mode, has_ff, has_fb):
    law = make_law(mode)
    reference = Reference(0.2, 0.0, 0.0)
    law.update(reference, state(0.0, q=0.1), now=0.0)     # enable: holds the applied torque
    out = law.update(reference, state(DT, q=0.1), now=DT)
    assert (out.feedforward_torque != 0.0) == has_ff
    assert (out.feedback_torque != 0.0) == has_fb
    assert out.torque == pytest.approx(out.feedforward_torque + out.feedback_torque)
    assert out.breakdown.total == pytest.approx(3.0)   # the model's torque is reported in every mode


def test_unknown_mode_and_bad_gains_are_rejected_without_change():
    law = make_law()
    with pytest.raises(ValueError, match="mode"):
        law.set_mode("pd")
    with pytest.raises(ValueError, match="proportional"):
        law.set_gains(PidGains(-1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="integral"):
        law.set_gains(PidGains(1.0, math.nan, 0.0))
    with pytest.raises(ValueError, match="torque_limit"):
        law.set_settings(replace(SETTINGS, torque_limit=0.0))
    assert law.mode == "ff_pid" and law.gains == GAINS and law.settings.torque_limit == 100.0


def test_derivative_filter_low_passes_the_velocity_error():
    law = make_law(gains=PidGains(0.0, 0.0, 1.0), mode="pid_only", derivative_filter_time=0.01)
    reference = Reference(0.0, 0.0, 0.0)
    law.update(reference, state(0.0, qd=0.0), now=0.0)          # filter starts at the error (0)
    out = law.update(reference, state(DT, qd=-1.0), now=DT)      # velocity error steps to +1
    assert out.derivative_torque == pytest.approx(DT / (0.01 + DT))
    t = DT
    for _ in range(100):                                        # 10 time constants later
        t += DT
        out = law.update(reference, state(t, qd=-1.0), now=t)
    assert out.derivative_torque == pytest.approx(1.0, abs=1e-3)


def test_torque_is_clipped_at_the_limit_and_flagged():
    law = make_law(torque_limit=10.0)
    law.update(Reference(1.0, 0.0, 0.0), state(0.0), now=0.0)
    out = law.update(Reference(1.0, 0.0, 0.0), state(DT), now=DT)   # P alone asks 203 N*m
    assert out.torque == 10.0 and out.saturated
    out = law.update(Reference(-1.0, 0.0, 0.0), state(2 * DT), now=2 * DT)
    assert out.torque == -10.0 and out.saturated


def test_torque_rate_is_limited_per_measured_step():
    law = make_law(torque_rate_limit=1000.0)                 # 1 N*m per ms
    law.update(Reference(0.0, 0.0, 0.0), state(0.0, applied=3.0), now=0.0)   # at 3 N*m (gravity)
    out = law.update(Reference(0.5, 0.0, 0.0), state(DT), now=DT)
    assert out.torque == pytest.approx(4.0) and out.saturated
    # A late state (5 ms gap) allows no more than max_time_step's worth of change.
    out = law.update(Reference(0.5, 0.0, 0.0), state(DT + 0.005), now=DT + 0.005)
    assert out.torque == pytest.approx(4.0 + 1000.0 * 0.002)


def test_integral_does_not_wind_up_while_saturated():
    law = make_law(torque_limit=10.0, integral_limit=1e3)
    t = 0.0
    reference = Reference(0.5, 0.0, 0.0)
    for _ in range(2000):                                   # 2 s stuck at the limit
        out = law.update(reference, state(t), now=t)
        t += DT
    assert out.saturated
    assert law.integral_torque == 0.0
    # Once the error is gone the command is the unsaturated law at once: no stored wind-up.
    out = law.update(Reference(0.0, 0.0, 0.0), state(t), now=t)
    assert out.torque == pytest.approx(3.0) and not out.saturated


def test_integral_is_bounded_and_unwinds_when_the_error_reverses():
    law = make_law(integral_limit=2.0)
    t = 0.0
    for _ in range(1000):
        out = law.update(Reference(0.01, 0.0, 0.0), state(t), now=t)
        t += DT
    assert out.integral_torque == pytest.approx(2.0)
    out = law.update(Reference(-0.01, 0.0, 0.0), state(t), now=t)
    assert out.integral_torque == pytest.approx(2.0 - 400.0 * 0.01 * DT)


def test_enable_is_bumpless_from_the_applied_torque():
    law = make_law(transition_time=0.1)
    reference = Reference(0.05, 0.0, 0.0)       # the law wants 3 + 200*0.05 = 13 N*m
    out = law.update(reference, state(0.0, applied=0.0), now=0.0)
    assert out.torque == 0.0                    # starts where the drive is
    torques, t = [out.torque], 0.0
    for _ in range(150):
        t += DT
        out = law.update(reference, state(t), now=t)
        torques.append(out.torque)
    steps = [abs(b - a) for a, b in zip(torques, torques[1:])]
    assert max(steps) < 0.25                    # ~16 N*m over 100 ms: ~0.16 N*m per cycle
    # After the blend: the full law, whose integral has been running (400 * 0.05 * 0.15 s).
    assert out.torque == pytest.approx(out.feedforward_torque + out.feedback_torque)
    assert out.integral_torque == pytest.approx(400.0 * 0.05 * 0.15)


def test_gain_change_is_bumpless():
    law = make_law(transition_time=0.05)
    reference = Reference(0.02, 0.0, 0.0)
    t = 0.0
    for _ in range(10):
        before = law.update(reference, state(t), now=t).torque
        t += DT
    law.set_gains(PidGains(2000.0, 400.0, 10.0))             # Kp x10: +36 N*m in the end
    after = law.update(reference, state(t), now=t).torque
    assert abs(after - before) < 1.0
    for _ in range(60):
        t += DT
        out = law.update(reference, state(t), now=t)
    assert out.proportional_torque == pytest.approx(2000.0 * 0.02)
    assert law.gains.proportional == 2000.0


def test_mode_change_is_bumpless():
    law = make_law(transition_time=0.05)
    reference = Reference(0.0, 0.0, 0.0)
    t = 0.0
    for _ in range(100):                                        # past the enable blend
        before = law.update(reference, state(t), now=t).torque
        t += DT
    assert before == pytest.approx(3.0)                         # feed-forward only, no error
    law.set_mode("pid_only")
    after = law.update(reference, state(t), now=t)
    assert abs(after.torque - before) < 0.1                     # 3 N*m over 50 ms: 0.06 per ms
    for _ in range(60):
        t += DT
        after = law.update(reference, state(t), now=t)
    assert after.feedforward_torque == 0.0 and law.mode == "pid_only"


def test_stale_state_gives_zero_torque_with_reason_and_re_enables_bumplessly():
    law = make_law()
    reference = Reference(0.0, 0.0, 0.0)
    law.update(reference, state(0.0), now=0.0)
    assert law.update(reference, state(DT), now=DT).torque == pytest.approx(3.0)
    stale = law.update(reference, state(DT), now=0.05)
    assert stale.torque == 0.0 and "stale" in stale.zero_torque_reason and not stale.torque_given
    assert not law.enabled
    fresh = law.update(reference, state(0.06, applied=0.0), now=0.06)
    assert fresh.torque == 0.0 and fresh.torque_given       # ramps up again from zero


def test_missed_cycles_and_out_of_order_states_never_kick():
    law = make_law()
    reference = Reference(0.01, 0.0, 0.0)
    law.update(reference, state(0.0), now=0.0)
    normal = law.update(reference, state(DT), now=DT)
    # 15 ms gap (still younger than max_state_age): the integral advances by max_time_step only.
    late = law.update(reference, state(0.016), now=0.016)
    assert late.integral_torque - normal.integral_torque == pytest.approx(400.0 * 0.01 * 0.002)
    # A repeated / older state advances nothing: same command as before.
    repeated = law.update(reference, state(0.010), now=0.017)
    assert repeated.integral_torque == late.integral_torque
    assert repeated.torque == pytest.approx(late.torque)


def test_not_finite_input_gives_zero_torque():
    law = make_law()
    out = law.update(Reference(math.nan, 0.0, 0.0), state(0.0), now=0.0)
    assert out.torque == 0.0 and "not finite" in out.zero_torque_reason


def test_inhibit_gives_zero_and_disables():
    law = make_law()
    law.update(Reference(0.0, 0.0, 0.0), state(0.0), now=0.0)
    out = law.inhibit("safety status STOP")
    assert out.torque == 0.0 and out.zero_torque_reason == "safety status STOP"
    assert not law.enabled
