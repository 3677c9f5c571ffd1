"""Online identification of the patient load by recursive least squares (RLS).

The reduced linkage model is linear in the load's parameters (swingboard_dynamics'
``LinkageDynamics.load_regressor``)::

    applied_torque - unloaded_model(q, qd, qdd) = load_regressor(q, qd, qdd) @ theta + noise

with ``theta = (J_D, m*distance, m*offset)``: the load's inertia about the rocker pivot D
(kg m^2) and its two first moments of mass in the rocker frame (kg m), from measured crank
state and torque. The estimate is the RLS solution with exponential forgetting (memory time
``memory_time``, applied per measured time step, so it does not depend on the sample rate).

Excitation check: an exponentially weighted information matrix over the last
``excitation_time`` seconds, in parameter units scaled by the nominal load's magnitudes, gives
``excitation`` = sqrt of its smallest eigenvalue per sample, in N*m: the RMS torque the least
visible scale-sized change of the load would have caused recently. Below
``excitation_threshold`` the data cannot tell the parameters apart (board at rest, one pose),
so the estimate and its covariance are frozen: no drift, no covariance wind-up.

Mass and centre-of-mass distance are read from theta by assuming the load's radius of gyration
about its own centre of mass is the nominal load's (``k^2 = I/m``): then
``J_D = m*(d^2 + e^2 + k^2)`` and ``m*d``, ``m*e`` give m, d, e. Their standard deviations come
from the RLS covariance scaled by the residual variance (first-order propagation); successive
samples are correlated, so they are an optimistic bound, read them as relative confidence.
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
    min_interval : float
        s, shortest time between two updates (samples 1 ms apart carry little new information).
    initial_uncertainty : float
        Prior standard deviation of each parameter as a fraction of its nominal scale.
    torque_noise : float
        N*m, prior standard deviation of the torque residual (sets the prior's weight).
    """

    memory_time: float = 20.0
    excitation_time: float = 2.0
    excitation_threshold: float = 0.3
    min_interval: float = 0.005
    initial_uncertainty: float = 0.5
    torque_noise: float = 0.3

    def validate(self) -> None:
        """Raise ValueError naming the first setting out of its range."""
        for name in ("memory_time", "excitation_time", "initial_uncertainty", "torque_noise"):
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


class RecursiveLeastSquares:
    """RLS with per-step exponential forgetting, an excitation check and freezing.

    Parameters
    ----------
    theta0 : sequence of float
        Prior parameters.
    scale : sequence of float
        Typical magnitude of each parameter (> 0): sets the prior covariance and the units of
        the excitation check.
    settings : IdentificationSettings
    """

    def __init__(self, theta0: Sequence[float], scale: Sequence[float], settings: IdentificationSettings):
        settings.validate()
        self.settings = settings
        self.scale = np.asarray(scale, dtype=float)
        if np.any(~np.isfinite(self.scale)) or np.any(self.scale <= 0.0):
            raise ValueError(f"parameter scales must be finite and > 0, got {list(scale)}")
        self.reset(theta0)

    def reset(self, theta0: Sequence[float]) -> None:
        """Back to the prior ``theta0``."""
        settings = self.settings
        self.theta = np.array(theta0, dtype=float)
        # RLS keeps P = covariance / noise variance.
        self._prior_covariance = np.diag((settings.initial_uncertainty * self.scale) ** 2
                                         / settings.torque_noise ** 2)
        self.covariance = self._prior_covariance.copy()
        n = len(self.theta)
        self._information = np.zeros((n, n))   # scaled, excitation window
        self._information_weight = 0.0
        self._residual_variance = settings.torque_noise ** 2
        self._last_stamp: float | None = None
        self.excitation = 0.0
        self.excited = False
        self.updates = 0

    def update(self, stamp: float, regressor: np.ndarray, measurement: float, allow: bool = True) -> bool:
        """Add one sample ``measurement = regressor @ theta + noise`` taken at ``stamp`` (s).

        ``allow=False`` (torque off, saturated command, patient resisting) keeps the sample out of
        both the estimate and the excitation window. Returns True when the estimate was updated.
        """
        settings = self.settings
        if not allow or not (np.all(np.isfinite(regressor)) and math.isfinite(measurement)):
            return False
        if not self.due(stamp):
            return False
        dt = settings.min_interval if self._last_stamp is None else stamp - self._last_stamp
        dt = min(dt, settings.excitation_time)   # after a long gap: forget once, not everything
        self._last_stamp = stamp

        window = math.exp(-dt / settings.excitation_time)
        scaled = regressor * self.scale
        self._information = window * self._information + np.outer(scaled, scaled)
        self._information_weight = window * self._information_weight + 1.0
        smallest = np.linalg.eigvalsh(self._information / self._information_weight)[0]
        self.excitation = math.sqrt(max(smallest, 0.0))
        self.excited = self.excitation >= settings.excitation_threshold
        if not self.excited:
            return False

        forgetting = math.exp(-dt / settings.memory_time)
        residual = measurement - float(regressor @ self.theta)
        p_phi = self.covariance @ regressor
        gain = p_phi / (forgetting + float(regressor @ p_phi))
        self.theta = self.theta + gain * residual
        covariance = (self.covariance - np.outer(gain, p_phi)) / forgetting
        covariance = 0.5 * (covariance + covariance.T)
        # Never less certain than the prior (bounds the covariance if excitation is marginal).
        trace_ratio = np.trace(covariance) / np.trace(self._prior_covariance)
        self.covariance = covariance / trace_ratio if trace_ratio > 1.0 else covariance
        self._residual_variance = forgetting * self._residual_variance + (1.0 - forgetting) * residual ** 2
        self.updates += 1
        return True

    def due(self, stamp: float) -> bool:
        """True when a sample at ``stamp`` (s) is at least ``min_interval`` after the last one used."""
        return self._last_stamp is None or stamp - self._last_stamp >= self.settings.min_interval

    @property
    def residual_rms(self) -> float:
        """N*m, RMS of the a-priori residual over the memory window."""
        return math.sqrt(self._residual_variance)

    def parameter_covariance(self) -> np.ndarray:
        """Covariance of theta (P times the residual variance)."""
        return self.covariance * self._residual_variance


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
        self._gyration_radius_sq = (nominal_load.inertia / nominal_load.mass
                                    if nominal_load.mass > 0.0 else 0.0)
        theta0 = self.parameters_of(nominal_load)
        # Scales: the nominal magnitudes, with a floor so a zero offset still has a scale.
        first_moment_floor = max(abs(theta0[1]), 1e-3) * 0.1
        scale = (max(abs(theta0[0]), 1e-4), max(abs(theta0[1]), 1e-3),
                 max(abs(theta0[2]), first_moment_floor))
        self.rls = RecursiveLeastSquares(theta0, scale, settings)

    @staticmethod
    def parameters_of(load) -> np.ndarray:
        """theta of a load: (J_D, m*distance, m*offset)."""
        mass = load.mass
        return np.array([load.inertia + mass * (load.distance ** 2 + load.offset ** 2),
                         mass * load.distance, mass * load.offset])

    def reset(self, nominal_load=None) -> None:
        """Back to the nominal (or a new nominal) load."""
        if nominal_load is not None:
            self.nominal_load = nominal_load
            self._gyration_radius_sq = (nominal_load.inertia / nominal_load.mass
                                        if nominal_load.mass > 0.0 else 0.0)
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
