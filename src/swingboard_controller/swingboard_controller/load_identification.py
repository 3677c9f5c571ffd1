"""Online identification of the patient load by recursive least squares (RLS).

The reduced linkage model is linear in the load's parameters (swingboard_dynamics'
``LinkageDynamics.load_regressor``)::

    applied_torque - unloaded_model(q, qd, qdd) = load_regressor(q, qd, qdd) @ theta + noise

with ``theta = (J_D, m*distance, m*offset)``: the load's inertia about the rocker pivot D
(kg m^2) and its two first moments of mass in the rocker frame (kg m), from measured crank
state and torque. The estimate (:class:`RecursiveLeastSquares`) is exponentially weighted least
squares (memory ``memory_time``, applied per measured time step, so it does not depend on the
sample rate) regularised by a physical prior: the configured load with uncertain mass, distance
and offset. At therapy speeds the gravity moments are well excited and the inertia J_D hardly
(its torque is a few hundredths of a N*m): the prior's correlation makes J_D follow the
measured first moment the way a heavier or lighter load would, instead of drifting on noise.

Excitation check: the last ``excitation_time`` seconds of data, in parameter units scaled by the
nominal load's magnitudes, must excite ``min_excited_directions`` independent directions with
an RMS torque of at least ``excitation_threshold`` (N*m) each; otherwise the sample is not used
(board at rest: one pose tells one combination of the parameters only).

Mass and centre-of-mass distance are read from theta by assuming the load's radius of gyration
about its own centre of mass is the nominal load's (``k^2 = I/m``): then
``J_D = m*(d^2 + e^2 + k^2)`` and ``m*d``, ``m*e`` give m, d, e. Their standard deviations come
from the estimate's covariance (first-order propagation); successive samples are correlated, so
they are an optimistic bound: read them as relative confidence.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np


@dataclass(frozen=True)
class IdentificationSettings:
    """RLS and excitation settings.

    Attributes
    ----------
    memory_time : float
        s, time constant of the forgetting (lambda = exp(-dt / memory_time)).
    excitation_time : float
        s, time constant of the information window of the excitation check.
    excitation_threshold : float
        N*m, smallest excitation that lets the estimate move.
    min_excited_directions : int
        How many independent parameter directions the recent data must excite (1..3).
    min_interval : float
        s, shortest time between two updates (samples 1 ms apart carry little new information).
    mass_uncertainty : float
        Prior standard deviation of the load mass, as a fraction of the nominal mass.
    distance_uncertainty, offset_uncertainty : float
        m, prior standard deviations of the centre of mass along / across the rocker.
    torque_noise : float
        N*m, standard deviation of the torque residual per sample (weights data against prior).
    """

    memory_time: float = 20.0
    excitation_time: float = 2.0
    excitation_threshold: float = 0.1
    min_excited_directions: int = 2
    min_interval: float = 0.01
    mass_uncertainty: float = 0.5
    distance_uncertainty: float = 0.05
    offset_uncertainty: float = 0.02
    torque_noise: float = 0.3

    def validate(self) -> None:
        """Raise ValueError naming the first setting out of its range."""
        if self.min_excited_directions not in (1, 2, 3):
            raise ValueError(f"min_excited_directions must be 1, 2 or 3, got {self.min_excited_directions}")
        for name in ("memory_time", "excitation_time", "mass_uncertainty", "distance_uncertainty",
                     "offset_uncertainty", "torque_noise"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        for name in ("excitation_threshold", "min_interval"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{name} must be finite and >= 0, got {value}")


@dataclass(frozen=True)
class LoadParameters:
    """A load in the terms of swingboard_dynamics' PatientLoad: kg, m, m, kg m^2 about its own centre."""

    mass: float
    distance: float
    offset: float
    inertia: float


@dataclass(frozen=True)
class LoadEstimate:
    """The current estimate.

    Attributes
    ----------
    theta : np.ndarray
        (J_D kg m^2, m*distance kg m, m*offset kg m).
    theta_stddev : np.ndarray
        Standard deviations of theta.
    load : LoadParameters or None
        theta read as a load (None while theta is not physical, e.g. J_D <= 0).
    mass_stddev, distance_stddev : float
        kg, m (nan while ``load`` is None).
    excited : bool
        Whether the recent data were rich enough to update.
    excitation : float
        N*m, see the module docstring.
    residual_rms : float
        N*m, RMS of the a-priori torque residual (memory_time window).
    updates : int
        Number of updates applied so far.
    """

    theta: np.ndarray
    theta_stddev: np.ndarray
    load: LoadParameters | None
    mass_stddev: float
    distance_stddev: float
    excited: bool
    excitation: float
    residual_rms: float
    updates: int


def load_from_parameters(theta: Sequence[float], gyration_radius_sq: float) -> LoadParameters | None:
    """Read theta = (J_D, m*d, m*e) as a load whose radius of gyration squared is ``gyration_radius_sq``.

    Solves ``k^2 m^2 - J_D m + (h_d^2 + h_e^2) = 0`` for the smaller root (the physical one: it
    tends to ``(h_d^2 + h_e^2) / J_D`` for a point mass). Returns None when theta is not a
    physical load (J_D <= 0, no real root, or a first moment of zero).
    """
    inertia_d, moment_d, moment_e = (float(value) for value in theta)
    first_moment_sq = moment_d ** 2 + moment_e ** 2
    if not (inertia_d > 0.0 and first_moment_sq > 0.0):
        return None
    if gyration_radius_sq > 0.0:
        discriminant = inertia_d ** 2 - 4.0 * gyration_radius_sq * first_moment_sq
        if discriminant < 0.0:
            return None
        # Smaller root, written so it does not cancel for small k^2.
        mass = 2.0 * first_moment_sq / (inertia_d + math.sqrt(discriminant))
    else:
        mass = first_moment_sq / inertia_d
    own_inertia = max(0.0, inertia_d - first_moment_sq / mass)
    return LoadParameters(mass, moment_d / mass, moment_e / mass, own_inertia)


# The excitation verdict and the solve for theta are refreshed every few samples (they cost more
# than the accumulation; a verdict ~50 ms old at 200 Hz updates changes nothing).
_REFRESH_EVERY = 10


class RecursiveLeastSquares:
    """Exponentially weighted least squares with a prior, updated recursively in information form.

    Cost minimised at each update (k = samples so far, w_i = exp(-(t_k - t_i) / memory_time))::

        sum_i w_i (y_i - phi_i @ theta)^2 / sigma^2 + (theta - theta0)' S0^-1 (theta - theta0)

    kept as the sufficient statistics ``R = sum w phi phi' / sigma^2`` and
    ``r = sum w phi y / sigma^2``, so ``theta = (R + S0^-1)^-1 (r + S0^-1 theta0)`` and its
    covariance is ``(R + S0^-1)^-1``. Forgetting acts on the data only, never on the prior: in
    directions the data do not excite, the estimate stays at the prior and the covariance never
    exceeds the prior's (no covariance wind-up), unlike plain RLS with forgetting.

    Excitation check: the data of the last ``excitation_time`` seconds, in parameter units
    scaled by ``scale``, must excite at least ``min_excited_directions`` independent directions
    (eigenvalues of their mean information above ``excitation_threshold`` squared); otherwise the
    sample is not used at all (board at rest: one pose tells one combination only, and static
    friction would be read as load).

    Parameters
    ----------
    theta0 : sequence of float
        Prior mean.
    prior_covariance : array (n, n)
        Prior covariance S0 (symmetric positive definite).
    scale : sequence of float
        Typical magnitude of each parameter (> 0), units of the excitation check.
    settings : IdentificationSettings
    """

    def __init__(self, theta0: Sequence[float], prior_covariance, scale: Sequence[float],
                 settings: IdentificationSettings):
        settings.validate()
        self.settings = settings
        self.scale = np.asarray(scale, dtype=float)
        if np.any(~np.isfinite(self.scale)) or np.any(self.scale <= 0.0):
            raise ValueError(f"parameter scales must be finite and > 0, got {list(scale)}")
        covariance = np.asarray(prior_covariance, dtype=float)
        n = len(self.scale)
        if covariance.shape != (n, n) or not np.all(np.isfinite(covariance)):
            raise ValueError(f"prior covariance must be a finite {n}x{n} matrix")
        try:
            np.linalg.cholesky(covariance)
        except np.linalg.LinAlgError:
            raise ValueError("prior covariance must be symmetric positive definite") from None
        self._prior_information = np.linalg.inv(covariance)
        self.reset(theta0)

    def reset(self, theta0: Sequence[float]) -> None:
        """Back to the prior mean ``theta0`` with no data."""
        n = len(self.scale)
        self.theta0 = np.array(theta0, dtype=float)
        self._theta = self.theta0.copy()
        self._solved = True
        self._samples = 0
        # Hot path in plain floats (numpy's per-call cost dominates at n = 3): symmetric
        # matrices as their upper triangles, expanded for the linear algebra on refresh samples.
        self._pairs = [(i, j) for i in range(n) for j in range(i, n)]
        self._expand = np.array([[self._pairs.index((min(i, j), max(i, j))) for j in range(n)]
                                 for i in range(n)])
        self._scale_pairs = [float(self.scale[i] * self.scale[j]) for i, j in self._pairs]
        self._inverse_noise_variance = 1.0 / self.settings.torque_noise ** 2
        self._data_information = [0.0] * len(self._pairs)
        self._data_vector = [0.0] * n
        self._window = [0.0] * len(self._pairs)      # scaled information of the excitation window
        self._window_weight = 0.0
        self._theta_list = self._theta.tolist()
        self._residual_variance = self.settings.torque_noise ** 2
        self._last_stamp: float | None = None
        self.excitation = 0.0
        self.excited = False
        self.updates = 0

    def due(self, stamp: float) -> bool:
        """True when a sample at ``stamp`` (s) is at least ``min_interval`` after the last one used."""
        return self._last_stamp is None or stamp - self._last_stamp >= self.settings.min_interval

    def update(self, stamp: float, regressor: np.ndarray, measurement: float, allow: bool = True) -> bool:
        """Add one sample ``measurement = regressor @ theta + noise`` taken at ``stamp`` (s).

        ``allow=False`` (torque off, saturated command, patient resisting) keeps the sample out of
        both the estimate and the excitation window. Returns True when the estimate was updated.
        """
        settings = self.settings
        if not allow or not self.due(stamp):
            return False
        phi = [float(value) for value in regressor]
        if not (all(map(math.isfinite, phi)) and math.isfinite(measurement)):
            return False
        dt = settings.min_interval if self._last_stamp is None else stamp - self._last_stamp
        dt = min(dt, settings.excitation_time)   # after a long gap: forget once, not everything
        self._last_stamp = stamp

        decay = math.exp(-dt / settings.excitation_time)
        product = [phi[i] * phi[j] for i, j in self._pairs]
        self._window = [decay * w + x * s for w, x, s in zip(self._window, product, self._scale_pairs)]
        self._window_weight = decay * self._window_weight + 1.0
        self._samples += 1
        # The eigen check and the solve run on different samples, each every few samples.
        if self._samples % _REFRESH_EVERY == 0 or not self.excited:
            self._check_excitation()
        if not self.excited:
            return False

        forgetting = math.exp(-dt / settings.memory_time)
        residual = measurement - sum(p * t for p, t in zip(phi, self._theta_list))
        weight = self._inverse_noise_variance
        self._data_information = [forgetting * a + x * weight
                                  for a, x in zip(self._data_information, product)]
        weighted = measurement * weight
        self._data_vector = [forgetting * v + p * weighted for v, p in zip(self._data_vector, phi)]
        self._solved = False
        if self._samples % _REFRESH_EVERY == _REFRESH_EVERY // 2:
            self._solve()
        self._residual_variance = forgetting * self._residual_variance + (1.0 - forgetting) * residual ** 2
        self.updates += 1
        return True

    def _check_excitation(self) -> None:
        window = np.asarray(self._window)[self._expand] / self._window_weight
        eigenvalues = np.linalg.eigvalsh(window)   # ascending
        needed = eigenvalues[len(eigenvalues) - self.settings.min_excited_directions]
        self.excitation = math.sqrt(max(needed, 0.0))
        self.excited = self.excitation >= self.settings.excitation_threshold

    def _solve(self) -> None:
        self._theta = np.linalg.solve(self._information(),
                                      np.asarray(self._data_vector) + self._prior_information @ self.theta0)
        self._theta_list = self._theta.tolist()
        self._solved = True

    def _information(self) -> np.ndarray:
        """Data plus prior information matrix, (R + S0^-1)."""
        return np.asarray(self._data_information)[self._expand] + self._prior_information

    @property
    def theta(self) -> np.ndarray:
        """The current estimate (a copy)."""
        if not self._solved:
            self._solve()
        return self._theta.copy()

    @property
    def residual_rms(self) -> float:
        """N*m, RMS of the a-priori residual over the memory window."""
        return math.sqrt(self._residual_variance)

    def parameter_covariance(self) -> np.ndarray:
        """Covariance of theta, (R + S0^-1)^-1 (assumes independent samples: optimistic)."""
        return np.linalg.inv(self._information())


class LoadIdentifier:
    """Patient-load RLS on measured crank state and torque (see the module docstring).

    Parameters
    ----------
    unloaded_model : object
        ``inverse_dynamics(q, qd, qdd).total``: the linkage without patient load, N*m.
    regressor : callable
        ``regressor(q, qd, qdd) -> np.ndarray``, swingboard_dynamics' ``load_regressor``.
    nominal_load : LoadParameters or swingboard_dynamics.PatientLoad
        Prior (mass, distance, offset, inertia); sets the scales and the radius of gyration.
    settings : IdentificationSettings
    """

    def __init__(self, unloaded_model, regressor: Callable[[float, float, float], np.ndarray],
                 nominal_load, settings: IdentificationSettings):
        self.unloaded_model = unloaded_model
        self.regressor = regressor
        self.nominal_load = nominal_load
        self.settings = settings
        self._gyration_radius_sq = self._gyration_of(nominal_load)
        theta0 = self.parameters_of(nominal_load)
        self.rls = RecursiveLeastSquares(theta0, self.prior_covariance(nominal_load, settings),
                                         self._scale(theta0), settings)

    @staticmethod
    def _gyration_of(load) -> float:
        return load.inertia / load.mass if load.mass > 0.0 else 0.0

    @staticmethod
    def _scale(theta0) -> tuple[float, float, float]:
        """Magnitudes of theta for the excitation check; a zero offset moment gets 10 % of m*d."""
        first_moment = max(abs(theta0[1]), 1e-3)
        return (max(abs(theta0[0]), 1e-4), first_moment, max(abs(theta0[2]), 0.1 * first_moment))

    @classmethod
    def prior_covariance(cls, load, settings: IdentificationSettings) -> np.ndarray:
        """Covariance of theta from the physical prior: mass, distance and offset uncertain, the
        radius of gyration fixed, so theta's components move together as a heavier load would."""
        mass, distance, offset = load.mass, load.distance, load.offset
        gyration = cls._gyration_of(load)
        jacobian = np.array([[distance ** 2 + offset ** 2 + gyration, 2 * mass * distance, 2 * mass * offset],
                             [distance, mass, 0.0],
                             [offset, 0.0, mass]])
        spread = np.diag([(settings.mass_uncertainty * mass) ** 2, settings.distance_uncertainty ** 2,
                          settings.offset_uncertainty ** 2])
        floor = np.diag((1e-3 * np.asarray(cls._scale(cls.parameters_of(load)))) ** 2)
        return jacobian @ spread @ jacobian.T + floor

    @staticmethod
    def parameters_of(load) -> np.ndarray:
        """theta of a load: (J_D, m*distance, m*offset)."""
        mass = load.mass
        return np.array([load.inertia + mass * (load.distance ** 2 + load.offset ** 2),
                         mass * load.distance, mass * load.offset])

    def set_settings(self, settings: IdentificationSettings) -> None:
        """New settings (ValueError and no change if invalid); the estimate restarts from the nominal load."""
        settings.validate()
        self.settings = settings
        self.reset(self.nominal_load)

    def reset(self, nominal_load=None) -> None:
        """Back to the nominal (or a new nominal) load."""
        if nominal_load is not None:
            self.nominal_load = nominal_load
            self._gyration_radius_sq = self._gyration_of(nominal_load)
            theta0 = self.parameters_of(nominal_load)
            self.rls = RecursiveLeastSquares(theta0, self.prior_covariance(nominal_load, self.settings),
                                             self._scale(theta0), self.settings)
        else:
            self.rls.reset(self.parameters_of(self.nominal_load))

    def load_torque_residual(self, crank_angle: float, crank_velocity: float, crank_acceleration: float,
                             applied_torque: float) -> tuple[np.ndarray, float]:
        """(regressor, applied minus unloaded model torque) for one measured sample, N*m."""
        phi = np.asarray(self.regressor(crank_angle, crank_velocity, crank_acceleration), dtype=float)
        unloaded = self.unloaded_model.inverse_dynamics(crank_angle, crank_velocity,
                                                        crank_acceleration).total
        return phi, applied_torque - unloaded

    def update(self, stamp: float, crank_angle: float, crank_velocity: float, crank_acceleration: float,
               applied_torque: float, allow: bool = True) -> bool:
        """Add one measured sample (s, rad, rad/s, rad/s^2, N*m at the crank); True if the estimate moved."""
        if not allow or not self.rls.due(stamp):
            return False
        phi, residual = self.load_torque_residual(crank_angle, crank_velocity, crank_acceleration,
                                                  applied_torque)
        return self.rls.update(stamp, phi, residual)

    def current_load(self) -> LoadParameters | None:
        """The current theta read as a load (None while not physical); cheap, no uncertainty."""
        return load_from_parameters(self.rls.theta, self._gyration_radius_sq)

    def estimate(self) -> LoadEstimate:
        """The current estimate with its uncertainty."""
        rls = self.rls
        covariance = rls.parameter_covariance()
        theta_stddev = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
        load = load_from_parameters(rls.theta, self._gyration_radius_sq)
        mass_stddev = distance_stddev = math.nan
        if load is not None:
            jacobian = self._mass_distance_jacobian(rls.theta)
            if jacobian is not None:
                spread = jacobian @ covariance @ jacobian.T
                mass_stddev, distance_stddev = (math.sqrt(max(value, 0.0)) for value in np.diag(spread))
        return LoadEstimate(rls.theta.copy(), theta_stddev, load, mass_stddev, distance_stddev,
                            rls.excited, rls.excitation, rls.residual_rms, rls.updates)

    def _mass_distance_jacobian(self, theta: np.ndarray) -> np.ndarray | None:
        """d(mass, distance)/d(theta) by central differences (None near a non-physical theta)."""
        jacobian = np.zeros((2, 3))
        for column in range(3):
            step = 1e-6 * max(abs(theta[column]), 1e-3)
            delta = np.zeros(3)
            delta[column] = step
            plus = load_from_parameters(theta + delta, self._gyration_radius_sq)
            minus = load_from_parameters(theta - delta, self._gyration_radius_sq)
            if plus is None or minus is None:
                return None
            jacobian[:, column] = ((plus.mass - minus.mass) / (2 * step),
                                   (plus.distance - minus.distance) / (2 * step))
        return jacobian
