"""The compiled (numba) RK4 engine integrates the same model as the Python Plant (the drive's
zero-order hold: Plant.step holds the torque over the step)."""

import math

import numpy as np
import pytest

from swingboard_dynamics import LinkageDynamics, Plant, default_config
from swingboard_dynamics.simulate import rk4_against_reference, simulate, simulate_reference


@pytest.fixture(scope='module')
def dynamics():
    return LinkageDynamics(default_config().with_lengths(ground_angle=math.radians(10.0)))


def test_numba_engine_matches_python_engine_and_plant(dynamics):
    steps = 3000
    fast = simulate(dynamics, 0.5, 0.3, 1e-3, steps, 'sine', 3.0, 0.4, engine='numba',
                    input_mode='zero_order_hold')
    slow = simulate(dynamics, 0.5, 0.3, 1e-3, steps, 'sine', 3.0, 0.4, engine='python',
                    input_mode='zero_order_hold')
    assert fast['engine'] == 'numba' and slow['engine'] == 'python'
    for key in ('t', 'q', 'qd', 'qdd', 'torque', 'energy'):
        assert np.allclose(fast[key], slow[key], rtol=1e-12, atol=1e-12), key
    plant = Plant(dynamics, 0.5, 0.3)
    for k in range(steps):
        plant.step(3.0 * math.sin(2 * math.pi * 0.4 * k * 1e-3), 1e-3)
    assert fast['q'][-1] == pytest.approx(plant.crank_angle, abs=1e-12)
    assert fast['energy'][0] == pytest.approx(dynamics.energy(0.5, 0.3))
    assert fast['q_min'] <= fast['q'].min() + 1e-15 and fast['q_max'] >= fast['q'].max() - 1e-15


def test_recording_every_nth_step_keeps_the_last(dynamics):
    result = simulate(dynamics, 0.0, 0.0, 1e-3, 1005, 'constant', 1.0, engine='numba',
                      record_every=100)
    assert result['t'][-1] == pytest.approx(1.005)
    assert np.allclose(np.diff(result['t'][:-1]), 0.1)
    assert result['board_angle_deg'].shape == result['q'].shape


def test_bad_arguments_are_refused(dynamics):
    with pytest.raises(ValueError):
        simulate(dynamics, 0.0, 0.0, 1e-3, 10, 'square')
    with pytest.raises(ValueError):
        simulate(dynamics, 0.0, 0.0, 0.0, 10)
    with pytest.raises(ValueError):
        simulate(dynamics, 0.0, 0.0, 1e-3, 10, engine='gpu')


def test_rk4_agrees_with_the_adaptive_reference(dynamics):
    errors = [rk4_against_reference(dynamics, 1.2, 0.0, duration=2.0, dt=dt)['angle_error_rad']
              for dt in (2e-3, 1e-3)]
    assert errors[1] < 1e-5
    assert errors[0] / errors[1] > 8.0
    reference = simulate_reference(dynamics, 1.2, 0.0, 1.0)
    start = reference.sol(0.0)
    assert dynamics.energy(*reference.sol(1.0)) < dynamics.energy(*start)  # losses only
