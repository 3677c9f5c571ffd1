"""The control law with the real swingboard_dynamics model and plant (in-process closed loop)."""
import math

import pytest
from swingboard_dynamics import Linkage, LinkageDynamics, Plant, default_config

from swingboard_controller.control_law import ControlLaw, ControlSettings, MeasuredState, PidGains, Reference

CONFIG = default_config()
LINKAGE = Linkage(CONFIG)
DYNAMICS = LinkageDynamics(CONFIG, linkage=LINKAGE)
GAINS = PidGains(68.0, 128.0, 7.2)
SETTINGS = ControlSettings(torque_limit=DYNAMICS.crank_torque_limit, torque_rate_limit=2000.0,
                           integral_limit=10.0, transition_time=0.05)
DT = 0.001


def test_feedforward_is_the_models_inverse_dynamics_at_the_reference():
    law = ControlLaw(DYNAMICS, GAINS, SETTINGS, "ff_pid")
    q = LINKAGE.crank_angle_for_board_angle(0.1, "forward")
    reference = Reference(q, 0.4, 1.5)
    law.update(reference, MeasuredState(0.0, q, 0.4), now=0.0)
    out = law.update(reference, MeasuredState(0.1, q, 0.4), now=0.1)
    expected = DYNAMICS.inverse_dynamics(q, 0.4, 1.5)
    assert out.breakdown == expected
    assert out.feedforward_torque == pytest.approx(expected.total)
    assert out.feedforward_torque == pytest.approx(DYNAMICS.feedforward_torque(q, 0.4, 1.5))


def closed_loop_rms(mode, seconds=8.0):
    """RMS board angle error (deg) tracking a +-18 deg, 6 s swing, t >= 2 s."""
    law = ControlLaw(DYNAMICS, GAINS, SETTINGS, mode)
    q0 = LINKAGE.crank_angle_for_board_angle(0.0, "forward")
    plant = Plant(DYNAMICS, q0, 0.0)
    applied = DYNAMICS.gravity_torque(q0)
    squares, count = 0.0, 0
    amplitude, w = math.radians(18.0), 2.0 * math.pi / 6.0
    for k in range(int(seconds / DT)):
        t = k * DT
        b, bd, bdd = amplitude * math.sin(w * t), amplitude * w * math.cos(w * t), -amplitude * w * w * math.sin(w * t)
        q, qd, qdd = LINKAGE.crank_motion_for_board_motion(b, bd, bdd, "forward")
        out = law.update(Reference(q, qd, qdd), MeasuredState(t, plant.crank_angle, plant.crank_velocity, applied), t)
        if t >= 2.0:
            squares += (LINKAGE.board_angle(plant.crank_angle) - b) ** 2
            count += 1
        plant.step(applied, DT)
        applied = out.torque
    return math.degrees(math.sqrt(squares / count))


def test_feedforward_makes_tracking_much_better_than_pid_alone():
    ff_pid, pid_only = closed_loop_rms("ff_pid"), closed_loop_rms("pid_only")
    assert ff_pid < 0.05
    assert pid_only > 5.0 * ff_pid


def test_torque_saturates_at_the_motors_limit_through_the_reducer():
    law = ControlLaw(DYNAMICS, GAINS, SETTINGS, "ff_pid")
    q = LINKAGE.crank_angle_for_board_angle(0.0, "forward")
    reference = Reference(q + 1.0, 0.0, 0.0)                 # a 1 rad error: far beyond the limit
    t, out = 0.0, None
    for _ in range(100):
        out = law.update(reference, MeasuredState(t, q, 0.0), now=t)
        t += DT
    assert out.saturated and out.torque == pytest.approx(DYNAMICS.crank_torque_limit)
    assert DYNAMICS.crank_torque_limit == pytest.approx(CONFIG.motor.peak_torque * CONFIG.reducer.ratio
                                                       * CONFIG.reducer.efficiency)
