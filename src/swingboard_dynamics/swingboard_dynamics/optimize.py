"""Link-length optimisation for target board flexion/extension, and counterweight sizing.

Variables: crank, coupler, rocker, ground lengths (m) and optionally the ground inclination.
Constraints: Grashof crank-rocker with a margin, rocker swing = flexion + extension, the
transmission angle inside [gamma_min, 180 - gamma_min], link lengths and a space envelope, and
limits on the board point E's speed, acceleration and jerk at the design's crank speed.
Objective: peak (default) or RMS crank torque over a revolution at the crank speed. SLSQP from
several seeded starts (multistart); the best feasible result wins, and if none is feasible the
report says which constraints the best attempt violates. The board neutral of the result is set
so that the swing splits into the requested flexion and extension.
"""

import dataclasses
import math
import time

import numpy as np

from ._kernels import M3X, M3Y
from .config import ConfigError, save_config
from .dynamics import LinkageDynamics
from .kinematics import Linkage, grashof_class
from .analysis import constant_speed_motion, point_metrics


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


def transmission_extremes(crank, coupler, rocker, ground):
    """(min, max) transmission angle, rad: at crank angles 0 and pi (closed form)."""
    def angle(diagonal):
        return math.acos(max(-1.0, min(1.0, (coupler ** 2 + rocker ** 2 - diagonal ** 2)
                                       / (2.0 * coupler * rocker))))
    first, second = angle(ground - crank), angle(ground + crank)
    return min(first, second), max(first, second)


class _Evaluator:
    """Constraint values (>= 0 feasible) and objective of a design vector, cached per x."""

    def __init__(self, base, limits, samples):
        self.base, self.limits = base, limits
        self.motion = constant_speed_motion(base.crank_speed, samples)
        self._cache = {}
        self.evaluations = 0

    def names(self):
        return ['grashof crank-rocker margin', 'swing above target - tolerance',
                'swing below target + tolerance', 'min transmission angle',
                'max transmission angle', 'envelope width', 'envelope height', 'board speed',
                'board acceleration', 'board jerk']

    def __call__(self, x):
        key = tuple(np.round(x, 12))
        if key not in self._cache:
            self._cache[key] = self._evaluate(np.asarray(x, dtype=float))
        return self._cache[key]

    def _evaluate(self, x):
        self.evaluations += 1
        lim = self.limits
        a, b, c, d = x[:4]
        lengths = sorted((a, b, c, d))
        s, l, p, q = lengths[0], lengths[3], lengths[1], lengths[2]
        grashof = ((p + q) - (s + l) - lim.grashof_margin * l) / l
        shortest_is_crank = min(b, c, d) - a
        constraints = np.full(10, -1.0)
        constraints[0] = min(grashof, shortest_is_crank / l)
        if constraints[0] < 0.0:
            return constraints, math.inf, None
        try:
            config = _design(self.base, x, lim)
            kind = grashof_class(config.crank, config.coupler, config.rocker, config.ground)
            if kind != 'crank-rocker':
                return constraints, math.inf, None
            dynamics = LinkageDynamics(config)
        except (ValueError, ConfigError):
            return constraints, math.inf, None
        linkage = dynamics.linkage
        swing = math.degrees(linkage.rocker_swing)
        target = lim.flexion_deg + lim.extension_deg
        gamma_min, gamma_max = (math.degrees(v) for v in transmission_extremes(a, b, c, d))
        t, qs, qd, qdd = self.motion
        cycle = linkage.cycle(qs)
        board = point_metrics(linkage, cycle, qd, qdd, 'E')
        points = np.concatenate([[0.0, config.ground * np.exp(1j * config.ground_angle)],
                                 cycle['B'], cycle['C'], cycle['E']])
        width = float(np.ptp(points.real))
        height = float(np.ptp(points.imag))
        constraints[1:] = [
            (swing - (target - lim.swing_tolerance_deg)) / target,
            ((target + lim.swing_tolerance_deg) - swing) / target,
            (gamma_min - lim.min_transmission_deg) / 90.0,
            ((180.0 - lim.min_transmission_deg) - gamma_max) / 90.0,
            (lim.max_width - width) / lim.max_width,
            (lim.max_height - height) / lim.max_height,
            (lim.max_board_speed - board['peak_speed_m_s']) / lim.max_board_speed,
            (lim.max_board_accel - board['peak_accel_m_s2']) / lim.max_board_accel,
            (lim.max_board_jerk - board['peak_jerk_m_s3']) / lim.max_board_jerk,
        ]
        torque = dynamics.inverse_dynamics(qs, qd, qdd).total
        objective = (float(np.max(np.abs(torque))) if lim.objective == 'peak-torque'
                     else float(np.sqrt(np.mean(torque ** 2))))
        metrics = {'swing_deg': swing, 'transmission_min_deg': gamma_min,
                   'transmission_max_deg': gamma_max, 'envelope_m': (width, height),
                   'board': board, 'objective_nm': objective}
        return constraints, objective, metrics


@dataclasses.dataclass
class OptimisationResult:
    """Outcome of :func:`optimise_lengths`."""

    feasible: bool
    config: object            # LinkageConfig of the best design found
    metrics: dict
    violations: list          # [(constraint name, amount)] of the best design if infeasible
    starts: int
    evaluations: int
    seconds: float


def optimise_lengths(base, limits, starts=8, seed=1, samples=180, max_seconds=4.5):
    """Multistart SLSQP over the link lengths (and the ground angle if asked).

    Parameters
    ----------
    base : LinkageConfig
        Supplies the mass model, crank speed, board extension and fixed ground angle.
    limits : DesignLimits
    starts : int
        Number of seeded random starts (the base design is always tried first).
    """
    from scipy.optimize import minimize

    began = time.perf_counter()
    evaluate = _Evaluator(base, limits, samples)
    low, high = limits.min_length, limits.max_length
    bounds = [(low, high)] * 4
    x0 = [base.crank, base.coupler, base.rocker, base.ground]
    if limits.optimize_ground_angle:
        bounds.append((-math.pi / 2, math.pi / 2))
        x0.append(base.ground_angle)
    rng = np.random.default_rng(seed)
    candidates = [np.clip(x0, [b[0] for b in bounds], [b[1] for b in bounds])]
    while len(candidates) < starts:
        x = np.array([rng.uniform(*b) for b in bounds])
        x[0] = rng.uniform(low, min(x[1:4]) * 0.9 if min(x[1:4]) * 0.9 > low else low * 1.01)
        candidates.append(x)
    constraint = {'type': 'ineq', 'fun': lambda x: evaluate(x)[0]}
    scale = max(abs(evaluate(candidates[0])[1]), 1.0) if math.isfinite(evaluate(candidates[0])[1]) else 1.0

    def objective(x):
        value = evaluate(x)[1]
        return value / scale if math.isfinite(value) else 1e6

    best = None
    used = 0
    for x_start in candidates:
        if time.perf_counter() - began > max_seconds:
            break
        used += 1
        try:
            found = minimize(objective, x_start, method='SLSQP', bounds=bounds,
                             constraints=[constraint], options={'maxiter': 60, 'ftol': 1e-6})
            x = found.x
        except (ValueError, ArithmeticError):
            continue
        cons, value, metrics = evaluate(x)
        violation = float(np.sum(np.minimum(cons, 0.0) ** 2))
        rank = (violation > 1e-10, violation, value)
        if best is None or rank < best[0]:
            best = (rank, x, cons, value, metrics)
    if best is None:
        raise ConfigError('optimisation found no closing crank-rocker design within the bounds')
    _, x, cons, value, metrics = best
    config = _design(base, x, limits)
    violations = [(name, float(-v)) for name, v in zip(evaluate.names(), cons) if v < -1e-6]
    if metrics is not None:
        linkage = Linkage(config)
        neutral = linkage.rocker_min + math.radians(limits.extension_deg)
        config = dataclasses.replace(config, board_neutral_rocker_angle=neutral,
                                     source='<optimised>')
    return OptimisationResult(not violations, config, metrics or {}, violations, used,
                              evaluate.evaluations, time.perf_counter() - began)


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
