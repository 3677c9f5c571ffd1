"""Whole-cycle design analysis: kinematic and torque metrics, energy, motor sizing, joint
forces, stresses, and the model's own numerical checks. Vectorised over crank angles."""

import dataclasses
import math

import numpy as np

from .dynamics import LinkageDynamics, Plant
from .forces import joint_forces, link_stresses
from .simulate import rk4_against_reference
from .config import config_from_dict, config_to_dict, deep_merge

TORQUE_PARTS = ('inertial', 'gravity', 'damping', 'spring', 'friction', 'coulomb', 'total')
JOINTS = ('A', 'B', 'C', 'D')


def constant_speed_motion(crank_speed, samples=3600, start=0.0):
    """One crank revolution at constant speed: (t, q, qd, qdd) arrays, uniform in time."""
    period = 2.0 * math.pi / abs(crank_speed)
    t = np.arange(samples) * (period / samples)
    q = start + crank_speed * t
    return t, q, np.full(samples, float(crank_speed)), np.zeros(samples)


def _periodic_rate(values, t, period):
    """Time derivative of a periodic sampled signal (central differences across the wrap)."""
    if np.ptp(values) == 0.0:
        return np.zeros_like(values)
    times = np.concatenate([[t[-1] - period], t, [t[0] + period]])
    padded = np.concatenate([[values[-1]], values, [values[0]]])
    return np.gradient(padded, times)[1:-1]


def _peak_rms(values, weights):
    return {'peak': float(np.max(np.abs(values))),
            'rms': float(np.sqrt(np.sum(weights * values * values) / np.sum(weights)))}


def _time_weights(t, period):
    """Trapezoid-free weights for samples of a periodic motion: each sample stands for the time
    to the next one (the last one up to ``period``)."""
    return np.diff(np.append(t, t[0] + period))


def point_kinematics(linkage, cycle, qd, qdd, name, qddd=0.0):
    """Position (m), velocity (m/s), acceleration (m/s^2) and jerk (m/s^3) of point B, C or E
    over a sampled motion, as complex arrays x + iy in the frame at A (crank jerk ``qddd``
    rad/s^3, zero for constant speed)."""
    radius = {'B': None, 'C': linkage.config.rocker,
              'E': linkage.config.rocker + linkage.config.board_extension}[name]
    position = cycle[name]
    if radius is None:
        rate, accel, jerk_rate = qd, qdd, qddd + 0.0 * qd
        direction = position / linkage.config.crank
        radius = linkage.config.crank
    else:
        v1, v2, v3 = cycle['v1'], cycle['v2'], cycle['v3']
        rate = v1 * qd
        accel = v2 * qd * qd + v1 * qdd
        jerk_rate = v3 * qd ** 3 + 3.0 * v2 * qd * qdd + v1 * qddd
        direction = (position - linkage.config.ground * np.exp(1j * linkage.config.ground_angle)) / radius
    velocity = radius * 1j * rate * direction
    acceleration = radius * (1j * accel - rate * rate) * direction
    jerk = radius * (1j * (jerk_rate - rate ** 3) - 3.0 * rate * accel) * direction
    return position, velocity, acceleration, jerk


def point_metrics(linkage, cycle, qd, qdd, name, qddd=0.0):
    """Stroke (m), peak speed (m/s), acceleration (m/s^2) and jerk (m/s^3) of point B, C or E
    over a sampled motion (see :func:`point_kinematics`)."""
    position, velocity, acceleration, jerk = point_kinematics(linkage, cycle, qd, qdd, name, qddd)
    return {
        'stroke_vertical_m': float(np.ptp(position.imag)),
        'stroke_horizontal_m': float(np.ptp(position.real)),
        'peak_speed_m_s': float(np.max(np.abs(velocity))),
        'peak_accel_m_s2': float(np.max(np.abs(acceleration))),
        'peak_jerk_m_s3': float(np.max(np.abs(jerk))),
    }


def motor_requirements(config, crank_torque, crank_velocity, weights):
    """Motor-side requirements through the reducer, with margins against the configured motor.

    Motor torque = crank torque / (ratio * efficiency) when the motor drives (power > 0) and
    crank torque * efficiency / ratio when it brakes; motor speed = crank speed * ratio.
    """
    ratio, efficiency = config.reducer.ratio, config.reducer.efficiency
    driving = crank_torque * crank_velocity >= 0.0
    motor_torque = np.where(driving, crank_torque / (ratio * efficiency),
                            crank_torque * efficiency / ratio)
    motor_speed = crank_velocity * ratio
    motor_power = motor_torque * motor_speed
    continuous = float(np.sqrt(np.sum(weights * motor_torque ** 2) / np.sum(weights)))
    peak = float(np.max(np.abs(motor_torque)))
    speed = float(np.max(np.abs(motor_speed)))
    motor = config.motor
    return {
        'continuous_torque_nm': continuous,
        'peak_torque_nm': peak,
        'peak_speed_rpm': speed * 60.0 / (2.0 * math.pi),
        'mean_power_w': float(np.sum(weights * motor_power) / np.sum(weights)),
        'peak_power_w': float(np.max(motor_power)),
        'rated_torque_margin': motor.rated_torque / continuous if continuous > 0 else math.inf,
        'peak_torque_margin': motor.peak_torque / peak if peak > 0 else math.inf,
        'speed_margin': motor.max_speed / speed if speed > 0 else math.inf,
    }


def analyze(dynamics, motion=None, samples=3600, with_checks=True):
    """Full analysis of one design over one cycle.

    Parameters
    ----------
    dynamics : LinkageDynamics
    motion : tuple of arrays (t, q, qd, qdd), optional
        One period of any crank motion (sampled in time; the period is t[-1] + (t[1] - t[0])).
        Default: one revolution at the design's ``crank_speed``.
    samples : int
        Crank angles for the default motion.
    with_checks : bool
        Also run the numerical checks (simulations; slower).

    Returns
    -------
    dict
        JSON-ready: the keys listed in docs/dynamics.md (the CLI's ``--json``), plus 'arrays'
        with the per-sample data for plotting (removed by the CLI before printing).
    """
    config, linkage = dynamics.config, dynamics.linkage
    if motion is None:
        motion = constant_speed_motion(config.crank_speed, samples)
    t, q, qd, qdd = (np.asarray(x, dtype=float) for x in motion)
    period = t[-1] + (t[1] - t[0])
    weights = _time_weights(t, period)
    qddd = _periodic_rate(qdd, t, period)
    cycle = linkage.cycle(q)
    breakdown = dynamics.inverse_dynamics(q, qd, qdd)
    forces = joint_forces(dynamics, q, qd, qdd)
    stresses = link_stresses(dynamics, forces)
    power = {part: getattr(breakdown, part) * qd for part in TORQUE_PARTS}
    energy_net = {part: float(np.sum(weights * power[part])) for part in TORQUE_PARTS}
    energy_positive = {part: float(np.sum(weights * np.maximum(power[part], 0.0)))
                       for part in TORQUE_PARTS}
    transmission = cycle['transmission_angle']
    low, high = linkage.board_angle_limits()
    result = {
        'design': config.source,
        'grashof_class': linkage.grashof_class,
        'rocker_swing_deg': math.degrees(linkage.rocker_swing),
        'board_angle_limits_deg': {'min': math.degrees(low), 'max': math.degrees(high)},
        'neutral_rocker_angle_deg': math.degrees(linkage.neutral_rocker_angle),
        'time_ratio': linkage.time_ratio,
        'stroke_crank_angle_deg': {'forward': math.degrees(linkage.forward_stroke_angle),
                                   'return': math.degrees(linkage.return_stroke_angle)},
        'dead_centre_crank_angles_deg': [math.degrees(x) for x in linkage.dead_centre_crank_angles()],
        'transmission_angle_deg': {'min': math.degrees(float(transmission.min())),
                                   'max': math.degrees(float(transmission.max()))},
        'crank_speed_rad_s': float(np.sum(weights * np.abs(qd)) / period),  # mean
        'cycle_period_s': float(period),
        'points': {name: point_metrics(linkage, cycle, qd, qdd, name, qddd)
                   for name in ('B', 'C', 'E')},
        'torque_nm': {part: _peak_rms(getattr(breakdown, part), weights) for part in TORQUE_PARTS},
        'power_w': {'peak': float(np.max(power['total'])),
                    'mean': float(np.sum(weights * power['total']) / period)},
        'energy_per_cycle_j': energy_net['total'],
        'energy_j': {'net': energy_net, 'positive': energy_positive},
        'motor': motor_requirements(config, breakdown.total, qd, weights),
        'crank_torque_limit_nm': dynamics.crank_torque_limit,
        'joint_force_n': {j: float(np.max(np.abs(getattr(forces, j)))) for j in JOINTS},
        'joint_force_rms_n': {j: float(np.sqrt(np.sum(weights * np.abs(getattr(forces, j)) ** 2)
                                               / period)) for j in JOINTS},
        'stress_mpa': {name: {'axial': s.axial / 1e6, 'bending': s.bending / 1e6,
                              'torsion': s.torsion / 1e6, 'von_mises': s.von_mises / 1e6,
                              'material': s.material, 'yield': s.yield_strength / 1e6,
                              'critical_section_m': s.critical_section}
                       for name, s in stresses.items()},
        'safety_factor': {name: float(s.safety_factor) for name, s in stresses.items()},
        'min_safety_factor': float(min(s.safety_factor for s in stresses.values())),
        'load': None if dynamics.load is None else dataclasses.asdict(dynamics.load),
    }
    result['warnings'] = list(linkage.warnings)
    if with_checks:
        result['checks'] = numerical_checks(dynamics, cycle, forces, breakdown)
    check_finite(result)
    result['arrays'] = {'t': t, 'q': q, 'qd': qd, 'qdd': qdd, 'cycle': cycle,
                        'breakdown': breakdown, 'forces': forces,
                        'd_point': config.ground * np.exp(1j * config.ground_angle)}
    return result


def check_finite(value, path='analysis'):
    """Raise ``ValueError`` naming the first non-finite number of a result mapping (NaN
    anywhere; +-inf anywhere but the ``*_margin`` entries, infinite when a requirement is 0)."""
    if isinstance(value, dict):
        for key, item in value.items():
            check_finite(item, f'{path}.{key}')
    elif isinstance(value, (list, tuple)):
        for index, item in enumerate(value):
            check_finite(item, f'{path}[{index}]')
    elif isinstance(value, (float, np.floating)):
        if math.isnan(value) or (math.isinf(value) and not path.endswith('_margin')):
            raise ValueError(f'non-finite result {path} = {value}: the design or its mass model '
                             'is outside what the model can evaluate')


def lossless(dynamics, rotor_inertia=True):
    """The same design and load with every loss (damping, friction, Coulomb) set to zero;
    ``rotor_inertia=False`` also removes the motor rotor and reducer inertia (a bare linkage,
    as a model without the drive train has it)."""
    zero = {j: 0.0 for j in JOINTS}
    changes = {'damping': zero, 'coulomb': zero,
               'reducer': {'viscous_friction': 0.0, 'coulomb_friction': 0.0}}
    if not rotor_inertia:
        changes['reducer']['inertia'] = 0.0
        changes['motor'] = {'rotor_inertia': 0.0}
    data = deep_merge(config_to_dict(dynamics.config), {'mass_model': changes})
    return LinkageDynamics(config_from_dict(data, dynamics.config.source), load=dynamics.load)


def energy_drift(dynamics, duration=10.0, dt=1e-3, start_angle=None, rotor_inertia=True):
    """Undriven, lossless RK4 swing from rest: how well the integrator keeps the energy.

    The swing starts at rest 1 rad past the minimum-board dead centre (or at ``start_angle``
    rad) and runs ``duration`` s at ``dt`` s. An oscillation is two reversals of the crank
    velocity (a crank that goes over the top counts its revolutions instead).

    Parameters
    ----------
    rotor_inertia : bool
        False: without the reflected rotor and reducer inertia (see :func:`lossless`).

    Returns
    -------
    dict
        'max_energy_error_j' (max |E(t) - E(0)|, J), 'final_energy_error_j' (J),
        'oscillations' (count, float), 'per_oscillation_j' (|E(end) - E(0)| / oscillations,
        J), 'initial_energy_j', 'duration_s', 'dt_s', 'rotor_inertia', 'diverged' (True when
        the state became non-finite; the errors are then inf).
    """
    conservative = lossless(dynamics, rotor_inertia=rotor_inertia)
    q0 = dynamics.linkage.dead_centre_crank_angles()[0] + 1.0 if start_angle is None else start_angle
    plant = Plant(conservative, crank_angle=q0, crank_velocity=0.0)
    start = conservative.energy(q0, 0.0)
    worst = 0.0
    reversals, previous, diverged = 0, 0.0, False
    for _ in range(round(duration / dt)):
        try:
            q, qd, _ = plant.step_held(0.0, dt)
        except ValueError:
            diverged = True
            break
        error = abs(conservative.energy(q, qd) - start)
        if not math.isfinite(error):
            diverged = True
            break
        worst = max(worst, error)
        if qd != 0.0:
            if previous != 0.0 and (qd > 0.0) != (previous > 0.0):
                reversals += 1
            previous = qd
    turns = abs(plant.crank_angle - q0) / (2.0 * math.pi)
    oscillations = reversals / 2.0 if reversals >= 2 else max(turns, 1e-12)
    final = (conservative.energy(plant.crank_angle, plant.crank_velocity) - start
             if not diverged else math.inf)
    return {'max_energy_error_j': worst if not diverged else math.inf,
            'final_energy_error_j': final,
            'oscillations': oscillations,
            'per_oscillation_j': abs(final) / oscillations,
            'duration_s': duration, 'dt_s': dt, 'initial_energy_j': start,
            'rotor_inertia': rotor_inertia, 'diverged': diverged}


def open_loop_periodicity(dynamics, dt=1e-3):
    """Replay the inverse-dynamics torque of one revolution at constant crank speed, open loop.

    The torque tau(t) = feedforward_torque(w t, w, 0) (w = the design's crank speed) is a
    function of time only, evaluated at every RK4 stage (continuous input mode), from the
    exact start state (0 rad, w). No feedback: the state after one period matches the start
    only as far as forward dynamics, inverse dynamics and the integrator agree.

    Returns
    -------
    dict
        'angle_difference_rad' (|q(T) - 2 pi|), 'speed_difference_rad_s' (|qd(T) - w|),
        'cycle_match_percent' (100 (1 - |qd(T) - w| / w)), 'dt_s', 'period_s'.
    """
    speed = dynamics.config.crank_speed
    period = 2.0 * math.pi / speed
    steps = round(period / dt)
    dt = period / steps
    plant = Plant(dynamics, crank_angle=0.0, crank_velocity=speed)

    def torque(t, q, qd):
        return dynamics.feedforward_torque(speed * t, speed, 0.0)

    for _ in range(steps):
        plant.step_continuous(torque, dt)
    return {'angle_difference_rad': abs(plant.crank_angle - 2.0 * math.pi),
            'speed_difference_rad_s': abs(plant.crank_velocity - speed),
            'cycle_match_percent': 100.0 * (1.0 - abs(plant.crank_velocity - speed) / speed),
            'dt_s': dt, 'period_s': period}


def periodicity(dynamics, cycles=4, dt=1e-3, natural_frequency=20.0):
    """Track constant crank speed from a 0.05 rad offset at rest in RK4 at ``dt`` with
    computed-torque control (feed-forward + I_eq(q) * PD, critically damped at
    ``natural_frequency`` rad/s, torque held over each step), and compare the crank state at the
    start of the last two revolutions.

    Returns the state difference (rad, rad/s), the cycle match in percent (100 * (1 - |delta
    qd| / crank speed)) and the peak tracking error over the last revolution.
    """
    speed = dynamics.config.crank_speed
    period = 2.0 * math.pi / speed
    steps = round(period / dt)
    dt = period / steps
    kp, kd = natural_frequency ** 2, 2.0 * natural_frequency
    plant = Plant(dynamics, crank_angle=0.05, crank_velocity=0.0)
    starts = []
    worst = 0.0
    for cycle in range(cycles):
        starts.append((plant.crank_angle - speed * plant.time, plant.crank_velocity))
        for _ in range(steps):
            reference = speed * plant.time
            inertia = dynamics.equivalent_inertia(plant.crank_angle)[0]
            torque = (dynamics.feedforward_torque(reference, speed, 0.0)
                      + inertia * (kp * (reference - plant.crank_angle)
                                   + kd * (speed - plant.crank_velocity)))
            plant.step(torque, dt)
            if cycle == cycles - 1:
                worst = max(worst, abs(plant.crank_angle - speed * plant.time))
    (e1, w1), (e2, w2) = starts[-2], starts[-1]
    return {'angle_difference_rad': abs(e2 - e1), 'speed_difference_rad_s': abs(w2 - w1),
            'cycle_match_percent': 100.0 * (1.0 - abs(w2 - w1) / speed),
            'last_cycle_tracking_error_rad': worst}


def numerical_checks(dynamics, cycle, forces, breakdown):
    """The model's self-checks: loop closure (m), Newton-Euler vs Lagrange (N m), energy drift
    of a lossless undriven swing (J per oscillation, :func:`energy_drift`), open-loop
    periodicity (:func:`open_loop_periodicity`), and RK4 at 1 ms against an adaptive reference
    (undriven swing, 3 s)."""
    config = dynamics.config
    d_point = config.ground * np.exp(1j * config.ground_angle)
    closure = max(float(np.max(np.abs(np.abs(cycle['B']) - config.crank))),
                  float(np.max(np.abs(np.abs(cycle['C'] - cycle['B']) - config.coupler))),
                  float(np.max(np.abs(np.abs(cycle['C'] - d_point) - config.rocker))))
    return {
        'loop_closure_residual_m': closure,
        'newton_euler_vs_lagrange_nm': float(np.max(np.abs(forces.crank_torque - breakdown.total))),
        'energy': energy_drift(dynamics),
        'periodicity': open_loop_periodicity(dynamics),
        'rk4_vs_adaptive_reference': rk4_against_reference(
            dynamics, dynamics.linkage.dead_centre_crank_angles()[0] + 1.0, 0.0),
    }
