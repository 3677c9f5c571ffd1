"""Reduced one-degree-of-freedom dynamics of the swing-board linkage, and the simulated plant.

The closed linkage has one degree of freedom, the crank angle q. With the kinetic energy
1/2 I_eq(q) qd^2 and the potential V(q), Lagrange's equation is (paper eq. 18, with the losses of
eq. 16 reduced to the crank by virtual power):

    I_eq(q) qdd + 1/2 I_eq'(q) qd^2 + G(q) = tau + tau_ext - losses(q, qd)

G = dV/dq (gravity, including any counterweight) plus the spring at D. I_eq includes the motor
rotor and reducer inertia reflected through the reducer, (J_rotor + J_reducer) * ratio^2: without
it I_eq of the bare linkage collapses near the dead centres. Losses: joint viscous damping
sum_j c_j (omega_j/qd)^2 qd (paper eq. 16, plus joint D), joint Coulomb friction
sum_j T_j |omega_j/qd| sgn(qd), drive-train friction reflected from the motor shaft. sgn is
smoothed as tanh(qd / eps) so the model stays smooth for the integrator and the controller.
Positive torque drives the crank counter-clockwise (increasing q). Units SI.
"""

import math
from typing import NamedTuple

import numpy as np

from ._kernels import ARRAY, B_DRIVE, INDEX, SCALAR, T_DRIVE
from .config import ConfigError, PatientLoad
from .kinematics import Linkage

_USE_CONFIG_LOAD = object()
J_A = INDEX['J_A']


class TorqueBreakdown(NamedTuple):
    """Crank torque (N m) the motor side must supply, split by cause.

    inertial = I_eq qdd + 1/2 I_eq' qd^2; gravity = G (incl. counterweight); damping = joint
    viscous damping (eq. 16); spring = spring at D; friction = drive-train (motor + reducer)
    friction reflected to the crank; coulomb = joint Coulomb friction; total = their sum.
    Works with scalars or numpy arrays.
    """

    inertial: float
    gravity: float
    damping: float
    spring: float
    friction: float
    coulomb: float
    total: float


def rocker_bodies(config, load):
    """Everything carried by the rocker, as (mass kg, (along, perp) m, inertia about own CoM)."""
    rod_length = config.rocker + config.board_extension
    bodies = [config.links['rocker'].mass_properties(rod_length)]
    for body in (config.board, load, config.counterweight):
        if body is not None and body.mass > 0.0:
            bodies.append((body.mass, (body.distance, body.offset), body.inertia))
    return bodies


def parameter_tuple(config, load, linkage):
    """The parameter tuple of :mod:`._kernels` for a design and a patient load."""
    m1, s1, i1 = config.links['crank'].mass_properties(config.crank)
    m2, s2, i2 = config.links['coupler'].mass_properties(config.coupler)
    j_d = m3x = m3y = m3 = 0.0
    for mass, (along, perp), inertia in rocker_bodies(config, load):
        j_d += inertia + mass * (along * along + perp * perp)
        m3x += mass * along
        m3y += mass * perp
        m3 += mass
    ratio = config.reducer.ratio
    reflected = (config.motor.rotor_inertia + config.reducer.inertia) * ratio * ratio
    j_a = reflected + i1 + m1 * (s1[0] ** 2 + s1[1] ** 2)
    damping, coulomb = config.damping, config.coulomb
    free = config.spring.free_rocker_angle
    free = linkage.neutral_rocker_angle if free is None else free
    return tuple(float(x) for x in (
        *linkage.geometry, math.sin(config.ground_angle), math.cos(config.ground_angle),
        config.gravity, j_a, m1 * s1[0], m1 * s1[1], m2, s2[0], s2[1], i2, j_d, m3x, m3y, m3,
        damping['A'], damping['B'], damping['C'], damping['D'],
        coulomb['A'], coulomb['B'], coulomb['C'], coulomb['D'],
        config.friction_velocity_epsilon, config.reducer.viscous_friction * ratio * ratio,
        config.reducer.coulomb_friction * ratio, config.spring.stiffness, free))


def _check_mass_model(parameters):
    """Raise :class:`ConfigError` when the equivalent crank inertia I_eq(q) (kg m^2) is not
    positive at every crank angle: the forward dynamics divides by it.

    Every term of I_eq is >= 0 (masses and inertias are >= 0), so J_A > 0 (crank, rotor and
    reducer about A) settles it; otherwise it is checked over a revolution.
    """
    if parameters[J_A] > 0.0:
        return
    angles = np.linspace(0.0, 2.0 * math.pi, 720, endpoint=False)
    with np.errstate(all='ignore'):
        inertia = ARRAY[2](angles, parameters)[0]
    if not (np.all(np.isfinite(inertia)) and float(np.min(inertia)) > 1e-12):
        raise ConfigError(
            'degenerate mass model: the equivalent inertia at the crank is '
            f'{float(np.nanmin(inertia)):.3g} kg m^2 at some crank angle (it must be > 0): give '
            'the motor rotor, the reducer or the links a mass or an inertia')


class LinkageDynamics:
    """Inverse and forward dynamics of one design with one patient load.

    Parameters
    ----------
    config : LinkageConfig
    load : PatientLoad or None, optional
        The patient load; default the design's ``mass_model.load``; ``None`` for no load.
    """

    def __init__(self, config, load=_USE_CONFIG_LOAD, linkage=None):
        self.config = config
        self.linkage = linkage if linkage is not None else Linkage(config)
        self.load = config.load if load is _USE_CONFIG_LOAD else load
        if self.load is not None and not isinstance(self.load, PatientLoad):
            raise TypeError('load must be a PatientLoad or None')
        self.parameters = parameter_tuple(config, self.load, self.linkage)
        _check_mass_model(self.parameters)
        self._crank_terms = SCALAR[2]
        self._potential = SCALAR[3]
        self._eps = config.friction_velocity_epsilon
        self._b_drive = self.parameters[B_DRIVE]
        self._t_drive = self.parameters[T_DRIVE]
        reducer = config.reducer
        self.reflected_inertia = ((config.motor.rotor_inertia + reducer.inertia)
                                  * reducer.ratio ** 2)
        self.crank_torque_limit = config.motor.peak_torque * reducer.ratio * reducer.efficiency

    def with_load(self, load):
        """A copy of this model with another patient load (``None``: no load)."""
        return LinkageDynamics(self.config, load=load, linkage=self.linkage)

    # -- scalar hot path ------------------------------------------------------------------
    def feedforward_torque(self, crank_angle, crank_velocity, crank_acceleration):
        """Crank torque (N m) for the motion (q rad, qd rad/s, qdd rad/s^2): inverse dynamics
        total, scalar math only (the controller's feed-forward).

        Raises ``ValueError`` if the result is not finite (NaN or infinite input), so a bad
        reference can never become a torque.
        """
        qd = crank_velocity
        inertia, d_inertia, gravity, damping, coulomb, spring, _ = self._crank_terms(
            crank_angle, self.parameters)
        torque = (inertia * crank_acceleration + 0.5 * d_inertia * qd * qd + gravity + spring
                  + (damping + self._b_drive) * qd
                  + (coulomb + self._t_drive) * math.tanh(qd / self._eps))
        if not math.isfinite(torque):
            raise ValueError(f'feed-forward torque is not finite for q={crank_angle!r}, '
                             f'qd={crank_velocity!r}, qdd={crank_acceleration!r}')
        return torque

    def inverse_dynamics(self, crank_angle, crank_velocity, crank_acceleration):
        """:class:`TorqueBreakdown` (N m at the crank) for the motion (q, qd, qdd).

        Accepts floats or equal-shaped numpy arrays (then every field is an array).
        """
        q, qd, qdd = crank_angle, crank_velocity, crank_acceleration
        if isinstance(q, np.ndarray):
            inertia, d_inertia, gravity, damping, coulomb, spring, _ = ARRAY[2](q, self.parameters)
            sign = np.tanh(np.asarray(qd) / self._eps)
        else:
            inertia, d_inertia, gravity, damping, coulomb, spring, _ = self._crank_terms(
                q, self.parameters)
            sign = math.tanh(qd / self._eps)
        inertial = inertia * qdd + 0.5 * d_inertia * qd * qd
        damping_torque = damping * qd
        friction = self._b_drive * qd + self._t_drive * sign
        coulomb_torque = coulomb * sign
        total = inertial + gravity + damping_torque + spring + friction + coulomb_torque
        return TorqueBreakdown(inertial, gravity, damping_torque, spring, friction,
                               coulomb_torque, total)

    def forward_acceleration(self, crank_angle, crank_velocity, torque, external_torque=0.0):
        """Crank acceleration (rad/s^2) under motor-side crank torque and an external crank
        torque (e.g. the patient's), both N m, + counter-clockwise."""
        qd = crank_velocity
        inertia, d_inertia, gravity, damping, coulomb, spring, _ = self._crank_terms(
            crank_angle, self.parameters)
        return (torque + external_torque - 0.5 * d_inertia * qd * qd - gravity - spring
                - (damping + self._b_drive) * qd
                - (coulomb + self._t_drive) * math.tanh(qd / self._eps)) / inertia

    def equivalent_inertia(self, crank_angle):
        """(I_eq kg m^2, dI_eq/dq kg m^2/rad) at the crank, rotor and reducer included."""
        terms = self._crank_terms(crank_angle, self.parameters)
        return terms[0], terms[1]

    def gravity_torque(self, crank_angle):
        """G(q) = dV_gravity/dq, N m (spring excluded)."""
        return self._crank_terms(crank_angle, self.parameters)[2]

    def potential_energy(self, crank_angle):
        """Gravity (zero at A's height) plus spring potential energy, J."""
        return self._potential(crank_angle, self.parameters)

    def energy(self, crank_angle, crank_velocity):
        """Mechanical energy 1/2 I_eq qd^2 + V(q), J."""
        inertia = self._crank_terms(crank_angle, self.parameters)[0]
        return 0.5 * inertia * crank_velocity ** 2 + self._potential(crank_angle, self.parameters)

    # -- patient load identification ------------------------------------------------------
    def load_regressor(self, crank_angle, crank_velocity, crank_acceleration):
        """Regressor phi with load crank torque = phi @ theta, theta = PatientLoad.parameters().

        theta = [J_D, m*distance, m*offset]: the load's inertia about D (kg m^2) and its first
        moments of mass along and perpendicular to the rocker line (kg m). With
        t3' = d rocker/dq, t3'' = d2 rocker/dq2 and beta = t3 + ground angle (the rocker's
        angle from horizontal):
        phi = [t3'^2 qdd + t3' t3'' qd^2, g t3' cos(beta), -g t3' sin(beta)].
        So feedforward_torque of ``with_load(None)`` plus phi @ theta equals the feed-forward
        with that load (a unit test checks it).
        """
        q, qd, qdd = crank_angle, crank_velocity, crank_acceleration
        _, v1, _, v2, _ = self.linkage.angle_derivatives(q)[:5]
        rocker_world = self.linkage.rocker_angle(q) + self.config.ground_angle
        g = self.config.gravity
        return np.array([v1 * v1 * qdd + v1 * v2 * qd * qd,
                         g * v1 * math.cos(rocker_world),
                         -g * v1 * math.sin(rocker_world)])


ZERO_ORDER_HOLD = 'zero_order_hold'
CONTINUOUS = 'continuous'
INPUT_MODES = (ZERO_ORDER_HOLD, CONTINUOUS)


def rk4_step(acceleration, q, w, t, dt, torque_of):
    """One classical RK4 step of q'' = acceleration(q, q', tau) with tau = torque_of(t, q, q').

    Parameters
    ----------
    acceleration : callable
        ``acceleration(q, qd, tau)`` in rad/s^2 (q rad, qd rad/s, tau N m at the crank).
    q, w : float
        Crank angle (rad) and velocity (rad/s) at time ``t`` (s).
    dt : float
        Step, s.
    torque_of : callable
        ``torque_of(t, q, qd)`` -> total crank torque (N m), evaluated at every RK4 stage
        (t, t + dt/2 twice, t + dt) with that stage's state: a smooth input is then integrated
        to RK4's fourth order. A zero-order hold is ``lambda t, q, qd: value``.

    Returns
    -------
    tuple of float
        (q, qd) at ``t + dt``.
    """
    half = 0.5 * dt
    t_mid = t + half
    k1q, k1w = w, acceleration(q, w, torque_of(t, q, w))
    q2, w2 = q + half * k1q, w + half * k1w
    k2q, k2w = w2, acceleration(q2, w2, torque_of(t_mid, q2, w2))
    q3, w3 = q + half * k2q, w + half * k2w
    k3q, k3w = w3, acceleration(q3, w3, torque_of(t_mid, q3, w3))
    q4, w4 = q + dt * k3q, w + dt * k3w
    k4q, k4w = w4, acceleration(q4, w4, torque_of(t + dt, q4, w4))
    return (q + dt / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q),
            w + dt / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w))


class Plant:
    """The simulated bed: the crank under motor torque, integrated with fixed-step RK4.

    Two input modes:

    - **zero-order hold** (:meth:`step_held`, alias :meth:`step`): the torque is one value held
      constant over the step, as a drive applies its torque command once per cycle. This is the
      emulated drive's mode (swingboard_driver) and the controller tests'.
    - **continuous** (:meth:`step_continuous`): the torque is a function of time and state,
      evaluated at every RK4 stage, for inputs that vary inside a step (a sine drive, a spring
      law). A smooth input is then integrated to fourth order; holding it instead is first order.

    Units: q rad, qd rad/s, qdd rad/s^2, torque N m at the crank (+ counter-clockwise), t s.
    """

    def __init__(self, dynamics, crank_angle=0.0, crank_velocity=0.0):
        self.dynamics = dynamics
        self.reset(crank_angle, crank_velocity)

    def reset(self, crank_angle, crank_velocity=0.0):
        """Put the crank at a state (rad, rad/s) with zero acceleration history, time 0 s."""
        if not (math.isfinite(crank_angle) and math.isfinite(crank_velocity)):
            raise ValueError('crank state must be finite')
        self.crank_angle = float(crank_angle)
        self.crank_velocity = float(crank_velocity)
        self.crank_acceleration = self.dynamics.forward_acceleration(
            self.crank_angle, self.crank_velocity, 0.0)
        self.time = 0.0

    def _finish(self, q, w, tau_end, dt):
        if not (math.isfinite(q) and math.isfinite(w)):
            raise ValueError(f'simulation diverged at t = {self.time + dt:.6g} s (non-finite '
                             f'crank state); reduce the time step or check the model')
        self.crank_angle, self.crank_velocity = q, w
        self.crank_acceleration = self.dynamics.forward_acceleration(q, w, tau_end)
        self.time += dt
        return self.crank_angle, self.crank_velocity, self.crank_acceleration

    @staticmethod
    def _check_dt(dt):
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f'time step must be positive (got {dt!r})')

    def step_held(self, torque, dt, external_torque=0.0):
        """Zero-order hold: advance by ``dt`` s with ``torque`` and ``external_torque`` (N m)
        held constant over the step (the drive's input mode).

        Returns
        -------
        tuple
            (q rad, qd rad/s, qdd rad/s^2) after the step; qdd is the acceleration at the new
            state under the same torques.
        """
        self._check_dt(dt)
        if not (math.isfinite(torque) and math.isfinite(external_torque)):
            raise ValueError('torques must be finite')
        tau = torque + external_torque
        q, w = rk4_step(self.dynamics.forward_acceleration, self.crank_angle,
                        self.crank_velocity, self.time, dt, lambda t, q, w: tau)
        return self._finish(q, w, tau, dt)

    step = step_held  # the name the emulated drive and the controller tests call

    def step_continuous(self, torque_of, dt):
        """Continuous input: advance by ``dt`` s with the crank torque ``torque_of(t, q, qd)``
        (N m; t s since the last :meth:`reset`, q rad, qd rad/s) evaluated at every RK4 stage.

        Returns
        -------
        tuple
            (q, qd, qdd) after the step; qdd under ``torque_of`` at the new time and state.
        """
        self._check_dt(dt)

        def checked(t, q, w):
            value = torque_of(t, q, w)
            if not math.isfinite(value):
                raise ValueError(f'input torque is not finite at t = {t:.6g} s')
            return value

        q, w = rk4_step(self.dynamics.forward_acceleration, self.crank_angle,
                        self.crank_velocity, self.time, dt, checked)
        return self._finish(q, w, checked(self.time + dt, q, w), dt)


__all__ = ['CONTINUOUS', 'INPUT_MODES', 'LinkageDynamics', 'Plant', 'TorqueBreakdown',
           'ZERO_ORDER_HOLD', 'parameter_tuple', 'rk4_step', 'rocker_bodies']
