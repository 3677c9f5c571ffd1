"""Time-varying inputs: the torque is evaluated at every RK4 stage (fourth order for a smooth
input); the drive's zero-order hold is a separate, named mode (first order for such an input)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from swingboard_dynamics import LinkageDynamics, Plant, default_config
from swingboard_dynamics.analysis import lossless
from swingboard_dynamics.simulate import simulate, simulate_reference

DYNAMICS = LinkageDynamics(default_config())
LOSSLESS = lossless(DYNAMICS)


def tracking_torque(dynamics):
    """Smooth in (t, q, qd): feed-forward of 2 rad/s plus a PD pull and a 1 Hz sine."""
    def torque(t, q, qd):
        return (dynamics.feedforward_torque(2.0 * t, 2.0, 0.0)
                + 0.05 * (25.0 * (2.0 * t - q) + 10.0 * (2.0 - qd))
                + 0.5 * math.sin(2.0 * math.pi * t))
    return torque


def final_errors(dynamics, torque, mode, steps_list, duration=2.0):
    exact = solve_ivp(lambda t, s: (s[1], dynamics.forward_acceleration(
        s[0], s[1], torque(t, s[0], s[1]))), (0.0, duration), (0.0, 2.0), method='DOP853',
        rtol=1e-13, atol=1e-13, t_eval=[duration]).y[0, -1]
    return [abs(simulate(dynamics, 0.0, 2.0, duration / n, n, torque, engine='python',
                         input_mode=mode)['q'][-1] - exact) for n in steps_list]


def test_continuous_input_converges_to_fourth_order():
    torque = tracking_torque(LOSSLESS)
    errors = final_errors(LOSSLESS, torque, 'continuous', (125, 250, 500, 1000))  # 16..2 ms
    ratios = [errors[i] / errors[i + 1] for i in range(3)]
    assert all(13.0 < r < 19.5 for r in ratios), ratios       # 2^4 = 16 per halving of dt
    assert errors[-1] < 1e-8


def test_zero_order_hold_of_the_same_input_is_first_order():
    torque = tracking_torque(LOSSLESS)
    errors = final_errors(LOSSLESS, torque, 'zero_order_hold', (250, 500, 1000))
    ratios = [errors[i] / errors[i + 1] for i in range(2)]
    assert all(1.7 < r < 2.3 for r in ratios), ratios         # 2^1 per halving
    assert errors[-1] > 1e-4                                  # far from RK4's accuracy


def test_sine_at_every_stage_matches_dop853_and_the_held_one_does_not():
    reference = simulate_reference(DYNAMICS, 0.0, 0.0, 1.0, 'sine', rtol=1e-12, atol=1e-12,
                                   amplitude=2.5, frequency=1.0)
    runs = {mode: simulate(DYNAMICS, 0.0, 0.0, 1e-3, 1000, 'sine', 2.5, 1.0, engine='python',
                           input_mode=mode) for mode in ('continuous', 'zero_order_hold')}
    error = {mode: np.max(np.abs(run['q'] - reference.sol(run['t'])[0]))
             for mode, run in runs.items()}
    assert error['continuous'] < 1e-6
    assert error['zero_order_hold'] > 1e-3


def test_numba_engine_integrates_the_stage_torque_like_the_python_one():
    for mode in ('continuous', 'zero_order_hold'):
        fast = simulate(DYNAMICS, 0.5, 0.3, 1e-3, 2000, 'sine', 3.0, 0.7, engine='numba',
                        input_mode=mode)
        slow = simulate(DYNAMICS, 0.5, 0.3, 1e-3, 2000, 'sine', 3.0, 0.7, engine='python',
                        input_mode=mode)
        assert fast['input_mode'] == mode
        for key in ('q', 'qd', 'qdd', 'torque', 'energy'):
            assert np.allclose(fast[key], slow[key], rtol=1e-12, atol=1e-12), (mode, key)


def test_plant_has_both_modes_and_step_is_the_hold():
    held, same, stage = (Plant(DYNAMICS, 0.4, 0.0) for _ in range(3))
    for k in range(200):
        t = k * 1e-3
        held.step_held(2.5 * math.sin(2 * math.pi * t), 1e-3)
        same.step(2.5 * math.sin(2 * math.pi * t), 1e-3)
        stage.step_continuous(lambda t, q, qd: 2.5 * math.sin(2 * math.pi * t), 1e-3)
    assert held.crank_angle == same.crank_angle
    assert stage.time == pytest.approx(0.2)
    reference = simulate_reference(DYNAMICS, 0.4, 0.0, 0.2, 'sine', amplitude=2.5, frequency=1.0)
    assert abs(stage.crank_angle - reference.sol(0.2)[0]) < 1e-9
    assert abs(held.crank_angle - reference.sol(0.2)[0]) > 1e-5
    with pytest.raises(ValueError):
        stage.step_continuous(lambda t, q, qd: math.nan, 1e-3)


def test_bad_input_mode_and_callable_on_numba_are_refused():
    with pytest.raises(ValueError, match='input_mode'):
        simulate(DYNAMICS, 0.0, 0.0, 1e-3, 10, 'sine', 1.0, 1.0, input_mode='linear')
    with pytest.raises(ValueError, match='numba'):
        simulate(DYNAMICS, 0.0, 0.0, 1e-3, 10, lambda t, q, qd: 0.0, engine='numba')


def test_paper_sine_drive_row_agrees_with_dop853():
    """The row's run (RK4 with the torque at every stage) against solve_ivp DOP853 rtol 1e-12:
    within 1e-6 rad over the swing-up, where the rtol-1e-12 reference itself is converged (it
    differs from an rtol-1e-14 one by < 1e-6 rad there); the 20 s range agrees to 1e-5 rad (the
    reference's own error grows to a few 1e-6 rad at the minimum, reached at 3.06 s)."""
    from swingboard_dynamics.paper import WELL_CONDITIONED_S, paper_drive_from_rest
    drive = paper_drive_from_rest(DYNAMICS)
    reference = simulate_reference(DYNAMICS, 0.0, 0.0, drive['duration_s'], 'sine', rtol=1e-12,
                                   atol=1e-12, amplitude=2.5, frequency=1.0)
    exact = reference.sol(drive['t'])[0]
    early = drive['t'] <= WELL_CONDITIONED_S
    assert np.max(np.abs(drive['q'][early] - exact[early])) < 1e-6
    assert drive['error_estimate_early_rad'] < 1e-6
    assert drive['high'] == pytest.approx(exact.max(), abs=1e-6)  # at 1.76 s, in the swing-up
    assert drive['low'] == pytest.approx(exact.min(), abs=1e-5)
    # the converged figures: [-278.9, +63.5] deg, -0.25 turns
    assert math.degrees(drive['low']) == pytest.approx(-278.9, abs=0.05)
    assert math.degrees(drive['high']) == pytest.approx(63.5, abs=0.05)
    assert drive['final'] / (2 * math.pi) == pytest.approx(exact[-1] / (2 * math.pi), abs=0.01)


def test_cli_simulates_the_sine_at_every_stage_unless_told_to_hold(capsys):
    from swingboard_dynamics.cli import main
    finals = {}
    for mode in ('continuous', 'zero-order-hold'):
        assert main(['simulate', '--duration', '1', '--torque', 'sine:2.5,1',
                     '--input-mode', mode]) == 0
        out = capsys.readouterr().out
        assert f'input {mode}' in out
        finals[mode] = float(out.split('final crank angle ')[1].split(' deg')[0])
    reference = simulate_reference(DYNAMICS, 0.0, 0.0, 1.0, 'sine', rtol=1e-12, atol=1e-12,
                                   amplitude=2.5, frequency=1.0)
    exact = math.degrees(reference.sol(1.0)[0])
    assert finals['continuous'] == pytest.approx(exact, abs=1e-3)   # printed to 1e-3 deg
    assert abs(finals['zero-order-hold'] - exact) > 0.1
