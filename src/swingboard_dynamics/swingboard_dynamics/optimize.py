"""Link-length optimisation for target board flexion/extension, and counterweight sizing.

Variables: crank, coupler, rocker, ground lengths (m) and optionally the ground inclination
(rad). Constraints: Grashof crank-rocker with a margin, rocker swing = flexion + extension, the
transmission angle inside [gamma_min, 180 - gamma_min], link lengths and a space envelope, and
limits on the board point E's speed, acceleration and jerk at the design's crank speed, imposed
at every sampled crank angle (smooth in the lengths, unlike their maxima).

Objective: peak (default) or RMS crank torque over a revolution at the crank speed. The peak is
written in epigraph form: minimise an extra variable s subject to -s <= tau_i(x) <= s at every
sample i, so SLSQP (with finite-difference gradients) sees only smooth functions instead of the
kinks of max|tau|. The RMS is smooth as it is.

Reproducible: the work is bounded by the number of starts and of model evaluations (never by
wall time), so the same seed gives the same design on any machine. The base design is checked
first (it must close, be a crank-rocker and have a valid mass model). The best feasible result
wins; if none is feasible the report says which constraints the best attempt violates. The
board neutral of the result is set so that the swing splits into the requested flexion and
extension.
"""

import dataclasses
import math
import time

import numpy as np

from ._kernels import M3X, M3Y
from .config import ConfigError, save_config
from .dynamics import LinkageDynamics
from .kinematics import Linkage, grashof_class, transmission_extremes
from .analysis import constant_speed_motion, point_kinematics, point_metrics


@dataclasses.dataclass(frozen=True)
class DesignLimits:
    """Constraints of the optimisation (SI units; angles in degrees where named _deg)."""

    flexion_deg: float
    extension_deg: float
    swing_tolerance_deg: float = 0.05
    min_transmission_deg: float = 40.0
    min_length: float = 0.05
    max_length: float = 0.60
    grashof_margin: float = 0.02      # (p + q) - (s + l) >= margin * l
    max_width: float = 0.80           # envelope of A, B, C, D, E: width and height, m
    max_height: float = 0.80
    max_board_speed: float = 1.0      # m/s (whiplash threshold cited by the paper)
    max_board_accel: float = 0.5 * 9.80665   # m/s^2 (0.5 g vestibular limit)
    max_board_jerk: float = 100.0     # m/s^3 (the paper's Table 1 target)
    objective: str = 'peak-torque'    # or 'rms-torque'
    optimize_ground_angle: bool = False

    def __post_init__(self):
        if not (self.flexion_deg > 0 and self.extension_deg > 0):
            raise ConfigError('flexion and extension targets must be positive angles')
        if self.flexion_deg + self.extension_deg >= 180.0:
            raise ConfigError('flexion + extension must be below 180 deg')
        if self.objective not in ('peak-torque', 'rms-torque'):
            raise ConfigError(f'objective must be peak-torque or rms-torque (got {self.objective!r})')
        if not 0.0 < self.min_transmission_deg < 90.0:
            raise ConfigError('minimum transmission angle must be between 0 and 90 deg')
        if not 0.0 < self.min_length < self.max_length:
            raise ConfigError('length bounds must satisfy 0 < min < max')


def _design(base, x, limits):
    """The base design with new lengths; board and patient load keep their place relative to
    C (their distance from D moves with the rocker length)."""
    x = [float(v) for v in x]
    shift = x[2] - base.rocker
    changes = dict(crank=x[0], coupler=x[1], rocker=x[2], ground=x[3],
                   board=dataclasses.replace(base.board, distance=base.board.distance + shift))
    if base.load is not None:
        changes['load'] = dataclasses.replace(base.load, distance=base.load.distance + shift)
    if limits.optimize_ground_angle:
        changes['ground_angle'] = x[4]
    return dataclasses.replace(base, **changes)


SCALAR_CONSTRAINTS = ('grashof crank-rocker margin', 'swing above target - tolerance',
                      'swing below target + tolerance', 'min transmission angle',
                      'max transmission angle', 'envelope width', 'envelope height')
SAMPLED_CONSTRAINTS = ('board speed', 'board acceleration', 'board jerk')


class _Budget(Exception):
    """The evaluation budget is spent."""


class _Evaluator:
    """Constraint values (>= 0 feasible), crank torque samples and objective of a length
    vector, cached per x; counts model evaluations against ``max_evaluations``."""

    def __init__(self, base, limits, samples, max_evaluations):
        self.base, self.limits, self.samples = base, limits, samples
        self.motion = constant_speed_motion(base.crank_speed, samples)
        self.max_evaluations = max_evaluations
        self._cache = {}
        self.evaluations = 0
        self.size = len(SCALAR_CONSTRAINTS) + len(SAMPLED_CONSTRAINTS) * samples

    def names(self):
        """One name per constraint entry (the sampled ones repeat per crank angle)."""
        return list(SCALAR_CONSTRAINTS) + [name for name in SAMPLED_CONSTRAINTS
                                           for _ in range(self.samples)]

    def __call__(self, x):
        key = tuple(np.round(np.asarray(x, dtype=float), 12))
        if key not in self._cache:
            if self.evaluations >= self.max_evaluations:
                raise _Budget()
            self._cache[key] = self._evaluate(np.asarray(x, dtype=float))
        return self._cache[key]

    def _invalid(self, grashof):
        constraints = np.full(self.size, -1.0)
        constraints[0] = grashof
        return constraints, np.zeros(self.samples), math.inf, None

    def _evaluate(self, x):
        self.evaluations += 1
        lim = self.limits
        a, b, c, d = x[:4]
        lengths = sorted((a, b, c, d))
        s, l, p, q = lengths[0], lengths[3], lengths[1], lengths[2]
        grashof = min(((p + q) - (s + l) - lim.grashof_margin * l) / l, (min(b, c, d) - a) / l)
        if grashof < 0.0:
            return self._invalid(grashof)
        try:
            config = _design(self.base, x, lim)
            kind = grashof_class(config.crank, config.coupler, config.rocker, config.ground)
            if kind != 'crank-rocker':
                return self._invalid(min(grashof, -1e-3))
            dynamics = LinkageDynamics(config)
        except (ValueError, ConfigError):
            return self._invalid(min(grashof, -1e-3))
        linkage = dynamics.linkage
        swing = math.degrees(linkage.rocker_swing)
        target = lim.flexion_deg + lim.extension_deg
        gamma_min, gamma_max = (math.degrees(v) for v in transmission_extremes(a, b, c, d))
        _, qs, qd, qdd = self.motion
        cycle = linkage.cycle(qs)
        board = point_metrics(linkage, cycle, qd, qdd, 'E')
        _, velocity, acceleration, jerk = point_kinematics(linkage, cycle, qd, qdd, 'E')
        points = np.concatenate([[0.0, config.ground * np.exp(1j * config.ground_angle)],
                                 cycle['B'], cycle['C'], cycle['E']])
        width = float(np.ptp(points.real))
        height = float(np.ptp(points.imag))
        constraints = np.concatenate([[
            grashof,
            (swing - (target - lim.swing_tolerance_deg)) / target,
            ((target + lim.swing_tolerance_deg) - swing) / target,
            (gamma_min - lim.min_transmission_deg) / 90.0,
            ((180.0 - lim.min_transmission_deg) - gamma_max) / 90.0,
            (lim.max_width - width) / lim.max_width,
            (lim.max_height - height) / lim.max_height],
            (lim.max_board_speed - np.abs(velocity)) / lim.max_board_speed,
            (lim.max_board_accel - np.abs(acceleration)) / lim.max_board_accel,
            (lim.max_board_jerk - np.abs(jerk)) / lim.max_board_jerk])
        torque = dynamics.inverse_dynamics(qs, qd, qdd).total
        objective = (float(np.max(np.abs(torque))) if lim.objective == 'peak-torque'
                     else float(np.sqrt(np.mean(torque ** 2))))
        if not (np.all(np.isfinite(constraints)) and np.all(np.isfinite(torque))):
            return self._invalid(-1e-3)
        metrics = {'swing_deg': swing, 'transmission_min_deg': gamma_min,
                   'transmission_max_deg': gamma_max, 'envelope_m': (width, height),
                   'board': board, 'objective_nm': objective}
        return constraints, torque, objective, metrics


@dataclasses.dataclass
class OptimisationResult:
    """Outcome of :func:`optimise_lengths`.

    ``starts`` and ``evaluations`` are the work done (bounded by the arguments, not by time);
    ``seconds`` is the wall time, reported only.
    """

    feasible: bool
    config: object            # LinkageConfig of the best design found
    metrics: dict
    violations: list          # [(constraint name, amount)] of the best design if infeasible
    starts: int
    evaluations: int
    seconds: float
    budget_exhausted: bool = False


def validate_base(base):
    """Check the base design before optimising from it.

    Raises
    ------
    ConfigError
        The base design cannot close, is not a crank-rocker, or its mass model is degenerate
        (the message says which; nothing is optimised or written).
    """
    try:
        return LinkageDynamics(base)
    except ConfigError as error:
        raise ConfigError(f'base design rejected before optimising: {error}') from None


def optimise_lengths(base, limits, starts=8, seed=1, samples=180, max_evaluations=4000,
                     max_iterations=60):
    """Multistart SLSQP over the link lengths (and the ground angle if asked).

    Parameters
    ----------
    base : LinkageConfig
        Supplies the mass model, crank speed, board extension and fixed ground angle; it is
        validated first (:func:`validate_base`) and is the first start.
    limits : DesignLimits
    starts : int
        Number of starts: the base design, then seeded uniform random ones.
    seed : int
        Seed of the random starts. The same seed gives the same design on any machine (the
        work is bounded by ``starts``, ``max_evaluations`` and ``max_iterations`` only).
    samples : int
        Crank angles per revolution where torque and board limits are imposed.
    max_evaluations : int
        Budget of model evaluations (one = kinematics + inverse dynamics of a revolution) over
        all starts; a start that hits it ends with the best point it had evaluated.
    max_iterations : int
        SLSQP iterations per start.

    Returns
    -------
    OptimisationResult
    """
    from scipy.optimize import minimize

    validate_base(base)
    began = time.perf_counter()
    evaluate = _Evaluator(base, limits, samples, max_evaluations)
    low, high = limits.min_length, limits.max_length
    bounds = [(low, high)] * 4
    x0 = [base.crank, base.coupler, base.rocker, base.ground]
    if limits.optimize_ground_angle:
        bounds.append((-math.pi / 2, math.pi / 2))
        x0.append(base.ground_angle)
    n = len(bounds)
    rng = np.random.default_rng(seed)
    candidates = [np.clip(x0, [b[0] for b in bounds], [b[1] for b in bounds])]
    while len(candidates) < starts:
        x = np.array([rng.uniform(*b) for b in bounds])
        x[0] = rng.uniform(low, min(x[1:4]) * 0.9 if min(x[1:4]) * 0.9 > low else low * 1.01)
        candidates.append(x)
    base_value = evaluate(candidates[0])[2]
    scale = max(abs(base_value), 1.0) if math.isfinite(base_value) else 1.0
    peak = limits.objective == 'peak-torque'

    if peak:  # epigraph: z = (x, s), minimise s with -s <= tau_i(x) <= s
        def objective(z):
            return z[n]

        def objective_gradient(z):
            gradient = np.zeros(n + 1)
            gradient[n] = 1.0
            return gradient

        def constraints(z):
            cons, torque, _, _ = evaluate(z[:n])
            return np.concatenate([cons, z[n] - torque / scale, z[n] + torque / scale])
    else:
        def objective(z):
            value = evaluate(z)[2]
            return value / scale if math.isfinite(value) else 1e6
        objective_gradient = None

        def constraints(z):
            return evaluate(z)[0]

    def start_point(x):
        if not peak:
            return np.asarray(x, dtype=float)
        torque = evaluate(x)[1]
        return np.append(x, float(np.max(np.abs(torque))) / scale)

    def rank(x):
        cons, _, value, _ = evaluate(x)
        violation = float(np.sum(np.minimum(cons, 0.0) ** 2))
        return (violation > 1e-10, violation, value)

    variable_bounds = bounds + ([(0.0, None)] if peak else [])
    best = None
    used = 0
    exhausted = False
    for x_start in candidates:
        if evaluate.evaluations >= max_evaluations:
            exhausted = True
            break
        used += 1
        tried = [np.asarray(x_start, dtype=float)]
        try:
            found = minimize(objective, start_point(x_start), jac=objective_gradient,
                             method='SLSQP', bounds=variable_bounds,
                             constraints=[{'type': 'ineq', 'fun': constraints}],
                             options={'maxiter': max_iterations, 'ftol': 1e-7})
            tried.append(np.asarray(found.x[:n], dtype=float))
        except _Budget:
            exhausted = True
        except (ValueError, ArithmeticError):
            pass
        for x in tried:
            try:
                candidate = (rank(x), x)
            except _Budget:
                continue
            if best is None or candidate[0] < best[0]:
                best = candidate
        if exhausted:
            break
    if best is None:
        raise ConfigError('optimisation found no closing crank-rocker design within the bounds')
    _, x = best
    cons, _, value, metrics = evaluate._cache[tuple(np.round(x, 12))]
    config = _design(base, x, limits)
    worst = {}
    for name, amount in zip(evaluate.names(), cons):
        if amount < -1e-6:
            worst[name] = max(worst.get(name, 0.0), float(-amount))
    violations = list(worst.items())
    if metrics is not None:
        linkage = Linkage(config)
        neutral = linkage.rocker_min + math.radians(limits.extension_deg)
        config = dataclasses.replace(config, board_neutral_rocker_angle=neutral,
                                     source='<optimised>')
    return OptimisationResult(not violations, config, metrics or {}, violations, used,
                              evaluate.evaluations, time.perf_counter() - began, exhausted)


def size_counterweight(dynamics, distance=0.10, max_mass=None, samples=360):
    """Counterweight on the rocker, opposite the rocker's first moment of mass, at ``distance``
    (m) from D: the mass balancing the rocker statically, and the mass (<= max_mass, default
    twice the static-balance mass) that minimises the peak crank torque at the design's crank
    speed (the counterweight's own inertia m r^2 counts against it).

    Returns
    -------
    dict
        'angle_deg' (rocker frame), 'static_balance_mass_kg', 'best_mass_kg', and peak torques
        (N m) without counterweight, with the static-balance mass and with the best mass.
    """
    from scipy.optimize import minimize_scalar

    if not distance > 0.0:
        raise ConfigError('counterweight distance must be positive')
    config = dynamics.config
    moment_x, moment_y = dynamics.parameters[M3X], dynamics.parameters[M3Y]
    # remove an existing counterweight from the moment to balance
    cw = config.counterweight
    moment_x -= cw.mass * cw.distance
    moment_y -= cw.mass * cw.offset
    first_moment = math.hypot(moment_x, moment_y)
    angle = math.atan2(-moment_y, -moment_x)
    _, q, qd, qdd = constant_speed_motion(config.crank_speed, samples)

    def with_mass(mass):
        weight = dataclasses.replace(cw, mass=mass, distance=distance * math.cos(angle),
                                     offset=distance * math.sin(angle), inertia=0.0)
        return LinkageDynamics(dataclasses.replace(config, counterweight=weight), load=dynamics.load,
                               linkage=dynamics.linkage)

    def peak(mass):
        return float(np.max(np.abs(with_mass(mass).inverse_dynamics(q, qd, qdd).total)))

    balance = first_moment / distance
    max_mass = 2.0 * balance if max_mass is None else max_mass
    best = minimize_scalar(peak, bounds=(0.0, max_mass), method='bounded',
                           options={'xatol': 1e-3})
    return {'distance_m': distance, 'angle_deg': math.degrees(angle),
            'static_balance_mass_kg': balance, 'best_mass_kg': float(best.x),
            'peak_torque_without_nm': peak(0.0),
            'peak_torque_static_balance_nm': peak(balance),
            'peak_torque_best_nm': float(best.fun),
            'config_best': with_mass(float(best.x)).config}


def write_design(result, path, limits):
    """Save the optimised design with a header stating the targets and the outcome."""
    header = (f'swingboard-analyze optimize: flexion {limits.flexion_deg:g} deg, extension '
              f'{limits.extension_deg:g} deg, objective {limits.objective}\n'
              f'feasible: {result.feasible}; objective {result.metrics.get("objective_nm", float("nan")):.4g} N m')
    save_config(result.config, path, header=header)
