"""RLS core: convergence, forgetting, excitation freeze, and reading theta as a load.

The closed-loop identification on the simulated linkage (swingboard_dynamics.Plant) is in
test_load_identification_plant.py.
"""
import math

import numpy as np
import pytest

from swingboard_controller.load_identification import (IdentificationSettings, LoadIdentifier,
                                                        LoadParameters, RecursiveLeastSquares,
                                                        load_from_parameters)

TRUE_THETA = np.array([0.74, 1.8, 0.05])
SCALE = np.array([0.74, 1.8, 0.18])
PRIOR = np.diag((0.5 * SCALE) ** 2)
SETTINGS = IdentificationSettings(memory_time=20.0, excitation_time=1.0, excitation_threshold=0.05,
                                  min_excited_directions=3, min_interval=0.0, torque_noise=0.05)


def samples(count, seed=1, dt=0.005, noise=0.05):
    rng = np.random.default_rng(seed)
    for k in range(count):
        t = k * dt
        phi = np.array([2.0 * math.sin(3.0 * t), 4.0 * math.cos(t), 4.0 * math.sin(t)])
        yield t, phi, float(phi @ TRUE_THETA) + noise * rng.standard_normal()


def test_converges_to_the_true_parameters_with_honest_uncertainty():
    rls = RecursiveLeastSquares(TRUE_THETA * [1.3, 0.7, 0.0], PRIOR, SCALE, SETTINGS)
    for t, phi, y in samples(12000):                      # 60 s, 3 memory times
        rls.update(t, phi, y)
    error = rls.theta - TRUE_THETA
    stddev = np.sqrt(np.diag(rls.parameter_covariance()))
    assert np.all(np.abs(error) < 0.01 * SCALE)
    assert np.all(np.abs(error) < 5.0 * stddev)          # the error is within the stated spread
    assert rls.residual_rms == pytest.approx(0.05, rel=0.3)
    assert rls.excited


def test_forgetting_tracks_a_change():
    settings = IdentificationSettings(memory_time=2.0, excitation_time=1.0, excitation_threshold=0.05,
                                      min_excited_directions=3, min_interval=0.0, torque_noise=0.05)
    rls = RecursiveLeastSquares(TRUE_THETA, PRIOR, SCALE, settings)
    changed = TRUE_THETA * 1.3
    for t, phi, _ in samples(4000):                       # 20 s, 10 memory times
        rls.update(t, phi, float(phi @ changed))
    assert np.allclose(rls.theta, changed, rtol=1e-3)   # the prior's pull is negligible with data


def test_loss_of_excitation_freezes_the_estimate_and_covariance_stays_bounded():
    rls = RecursiveLeastSquares(TRUE_THETA, PRIOR, SCALE, SETTINGS)
    for t, phi, y in samples(1000):
        rls.update(t, phi, y)
    # Board at rest: always the same regressor (one pose, gravity only).
    phi_rest = np.array([0.0, 4.0, 1.0])
    moved = []
    for k in range(4000):                                 # 20 s = 20 excitation windows
        moved.append(rls.update(5.0 + 0.005 * k, phi_rest, float(phi_rest @ TRUE_THETA)))
        # Forgetting acts on the data, never on the prior: no covariance wind-up at any time.
        assert np.all(np.diag(rls.parameter_covariance()) <= np.diag(PRIOR))
    assert not rls.excited and rls.excitation < SETTINGS.excitation_threshold
    frozen_from = max(k for k, used in enumerate(moved) if used) + 1
    assert frozen_from < 2000                             # frozen within 10 windows, for good
    assert np.all(np.abs(rls.theta - TRUE_THETA) < 0.01 * SCALE)   # consistent data: no drift


def test_without_data_in_a_direction_the_prior_holds():
    settings = IdentificationSettings(excitation_threshold=0.05, min_excited_directions=2,
                                      min_interval=0.0, torque_noise=0.05)
    prior_mean = TRUE_THETA * [1.2, 1.0, 1.0]
    rls = RecursiveLeastSquares(prior_mean, PRIOR, SCALE, settings)
    # Gravity-only motion (no acceleration): J_D is not observable, the moments are.
    for k in range(4000):
        t = 0.005 * k
        phi = np.array([0.0, 4.0 * math.cos(t), 4.0 * math.sin(t)])
        rls.update(t, phi, float(phi @ TRUE_THETA))
    assert rls.theta[0] == pytest.approx(prior_mean[0])   # independent prior: J_D stays
    assert rls.theta[1:] == pytest.approx(TRUE_THETA[1:], rel=1e-3)


def test_never_excited_data_never_move_the_estimate():
    rls = RecursiveLeastSquares(TRUE_THETA, PRIOR, SCALE, SETTINGS)
    phi_rest = np.array([0.0, 4.0, 1.0])
    # A 2 N*m bias (unmodelled friction at rest) must not be read as a load change.
    moved = [rls.update(0.005 * k, phi_rest, float(phi_rest @ TRUE_THETA) + 2.0) for k in range(2000)]
    assert not any(moved) and np.array_equal(rls.theta, TRUE_THETA)


def test_disallowed_and_not_finite_samples_are_ignored():
    rls = RecursiveLeastSquares(TRUE_THETA, PRIOR, SCALE, SETTINGS)
    phi = np.array([1.0, 1.0, 1.0])
    assert not rls.update(0.0, phi, 100.0, allow=False)
    assert not rls.update(0.1, np.array([1.0, math.nan, 0.0]), 1.0)
    assert not rls.update(0.2, phi, math.inf)
    assert np.array_equal(rls.theta, TRUE_THETA) and rls.updates == 0


def test_min_interval_decimates():
    settings = IdentificationSettings(min_interval=0.01, excitation_threshold=0.0, min_excited_directions=1)
    rls = RecursiveLeastSquares(TRUE_THETA, PRIOR, SCALE, settings)
    used = sum(rls.update(k * 0.001, np.array([1.0, 2.0, 3.0]), 1.0) for k in range(100))
    assert used == 10


def test_invalid_settings_scales_and_prior_are_rejected():
    with pytest.raises(ValueError, match="min_excited_directions"):
        RecursiveLeastSquares(TRUE_THETA, PRIOR, SCALE, IdentificationSettings(min_excited_directions=0))
    with pytest.raises(ValueError, match="positive definite"):
        RecursiveLeastSquares(TRUE_THETA, -PRIOR, SCALE, SETTINGS)
    with pytest.raises(ValueError, match="memory_time"):
        RecursiveLeastSquares(TRUE_THETA, PRIOR, SCALE, IdentificationSettings(memory_time=0.0))
    with pytest.raises(ValueError, match="scales"):
        RecursiveLeastSquares(TRUE_THETA, PRIOR, [1.0, 0.0, 1.0], SETTINGS)


@pytest.mark.parametrize("load", [LoadParameters(4.5, 0.40, 0.0, 0.02),
                                  LoadParameters(3.0, 0.35, 0.02, 0.01),
                                  LoadParameters(2.0, 0.30, 0.0, 0.0)])
def test_theta_reads_back_as_the_load(load):
    theta = LoadIdentifier.parameters_of(load)
    back = load_from_parameters(theta, load.inertia / load.mass)
    assert back.mass == pytest.approx(load.mass)
    assert back.distance == pytest.approx(load.distance)
    assert back.offset == pytest.approx(load.offset, abs=1e-12)
    assert back.inertia == pytest.approx(load.inertia, abs=1e-12)


def test_non_physical_theta_is_not_a_load():
    assert load_from_parameters([-0.1, 1.8, 0.0], 0.004) is None
    assert load_from_parameters([0.5, 0.0, 0.0], 0.004) is None
    assert load_from_parameters([0.01, 1.8, 0.0], 0.004) is None     # no real root
