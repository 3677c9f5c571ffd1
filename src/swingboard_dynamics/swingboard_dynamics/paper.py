"""The seed paper's claims beside what this model computes for a stated configuration.

Every computed value comes from the model at run time; the paper's numbers are only quoted.
A claim is 'consistent' when the computed value agrees within the stated tolerance,
'inconsistent' when it does not (or the paper contradicts itself), and 'depends on masses'
when the paper gives no mass data to reproduce it (the computed value is then the one for the
configured, documented mass model).
"""

import dataclasses
import math

import numpy as np

from .analysis import analyze, constant_speed_motion, energy_drift, periodicity, point_metrics
from .dynamics import LinkageDynamics
from .kinematics import Linkage

PAPER_INITIAL_LENGTHS = {'crank': 0.150, 'coupler': 0.400, 'rocker': 0.350, 'ground': 0.500}
CONSISTENT, INCONSISTENT, MASS_DEPENDENT = 'consistent', 'inconsistent', 'depends on masses'


@dataclasses.dataclass
class Claim:
    """One claim of the paper and the computed counterpart."""

    topic: str
    paper: str
    computed: str
    status: str
    reason: str


def _max_vertical_stroke(linkage, point):
    """Largest vertical stroke of C or E over all ground inclinations (the arc's chord when the
    swing is below 180 deg: rotating the whole mechanism cannot do better)."""
    radius = linkage.config.rocker + (linkage.config.board_extension if point == 'E' else 0.0)
    return 2.0 * radius * math.sin(min(linkage.rocker_swing, math.pi) / 2.0)


def _agrees(computed, claimed, tolerance):
    return abs(computed - claimed) <= tolerance * abs(claimed)


def _scaled(config, factor):
    """Every length (links, board and load positions) scaled by ``factor``."""
    changes = {k: getattr(config, k) * factor for k in ('crank', 'coupler', 'rocker', 'ground',
                                                        'board_extension')}
    changes['board'] = dataclasses.replace(config.board, distance=config.board.distance * factor)
    if config.load is not None:
        changes['load'] = dataclasses.replace(config.load, distance=config.load.distance * factor)
    return dataclasses.replace(config, **changes)


PAPER_DRIVE_AMPLITUDE, PAPER_DRIVE_FREQUENCY = 2.5, 1.0   # N m, Hz: tau = 2.5 sin(2 pi t)
PAPER_DRIVE_DT = 2.5e-4    # s: RK4 step of the sine-drive row (step-halving estimate below)
WELL_CONDITIONED_S = 2.5   # s: the swing-up over which the row's trajectory is verified


def paper_drive_from_rest(dynamics, duration=20.0, dt=PAPER_DRIVE_DT):
    """The paper's drive tau = 2.5 sin(2 pi t) N m from q = 0 rad at rest, integrated with
    fixed-step RK4 with the torque evaluated at every stage (``input_mode='continuous'``).

    The run is repeated at ``2 dt``: |q_dt - q_2dt| / 15 estimates the error of q_dt (RK4 is
    fourth order). The driven swing is sensitive to initial conditions: the estimate grows
    by orders of magnitude after the first few seconds, so the row says up to which time the
    trajectory is known to 1e-6 rad.

    Parameters
    ----------
    duration : float
        s.
    dt : float
        RK4 step, s.

    Returns
    -------
    dict
        't' (s), 'q' (rad) arrays on the ``dt`` grid; 'low', 'high', 'final' (rad),
        't_low', 't_high' (s, where the extremes are reached), 'error_estimate_rad' (max over
        the run), 'error_estimate_early_rad' (max over the first :data:`WELL_CONDITIONED_S` s),
        'dt_s', 'duration_s'.
    """
    from .simulate import simulate
    steps = round(duration / dt)
    fine = simulate(dynamics, 0.0, 0.0, dt, steps, 'sine', PAPER_DRIVE_AMPLITUDE,
                    PAPER_DRIVE_FREQUENCY, engine='python', input_mode='continuous')
    coarse = simulate(dynamics, 0.0, 0.0, 2.0 * dt, steps // 2, 'sine', PAPER_DRIVE_AMPLITUDE,
                      PAPER_DRIVE_FREQUENCY, engine='python', input_mode='continuous')
    t, q = fine['t'], fine['q']
    estimate = np.abs(q[::2][:coarse['q'].size] - coarse['q']) / 15.0
    early = coarse['t'] <= WELL_CONDITIONED_S + 1e-12
    low, high = int(np.argmin(q)), int(np.argmax(q))
    return {'t': t, 'q': q, 'low': float(q[low]), 'high': float(q[high]), 'final': float(q[-1]),
            't_low': float(t[low]), 't_high': float(t[high]),
            'error_estimate_rad': float(np.max(estimate)),
            'error_estimate_early_rad': float(np.max(estimate[early])),
            'dt_s': dt, 'duration_s': duration}


def compare(config, tolerance=0.05):
    """List of :class:`Claim` for ``config`` (the paper's optimized lengths are expected)."""
    dynamics = LinkageDynamics(config)
    linkage = dynamics.linkage
    report = analyze(dynamics, with_checks=False)
    swing = report['rocker_swing_deg']
    low, high = report['board_angle_limits_deg']['min'], report['board_angle_limits_deg']['max']
    point_c, point_e = report['points']['C'], report['points']['E']
    speed = config.crank_speed
    torque = report['torque_nm']
    claims = []

    def add(topic, paper, computed, ok, reason, status=None):
        claims.append(Claim(topic, paper, computed,
                            status or (CONSISTENT if ok else INCONSISTENT), reason))

    lengths = (f'AB {config.crank * 1e3:g}, BC {config.coupler * 1e3:g}, CD {config.rocker * 1e3:g}, '
               f'AD {config.ground * 1e3:g} mm, CE {config.board_extension * 1e3:g} mm, ground '
               f'{math.degrees(config.ground_angle):g} deg, {config.crank_speed:g} rad/s')
    add('configuration', 'optimized AB 122, BC 326, CD 285, AD 375 mm; 0.318 Hz', lengths,
        True, 'the configuration every computed value below belongs to', status='-')
    add('Grashof', 'crank-rocker, full crank rotation', report['grashof_class'],
        report['grashof_class'] == 'crank-rocker', 's + l < p + q with the crank shortest')
    add('board swing', 'flexion 28 + extension 38 = 66 deg', f'{swing:.2f} deg',
        _agrees(swing, 66.0, tolerance),
        'rocker angle between the two dead centres (crank and coupler collinear); no ground '
        'inclination or board neutral changes it')
    add('flexion / extension', '28 / 38 deg', f'{high:.2f} / {-low:.2f} deg (neutral '
        f'{report["neutral_rocker_angle_deg"]:.2f} deg rocker)',
        _agrees(high, 28.0, tolerance) and _agrees(-low, 38.0, tolerance),
        'the split depends on the configured board neutral; the total cannot exceed the swing')
    for name, point in (('C', point_c), ('E', point_e)):
        best = _max_vertical_stroke(linkage, name)
        add(f'vertical stroke of {name}', '0.463 m', f'{point["stroke_vertical_m"]:.3f} m '
            f'(at most {best:.3f} m at any ground inclination)', _agrees(best, 0.463, tolerance)
            and _agrees(point['stroke_vertical_m'], 0.463, tolerance),
            'the point moves on an arc about D of the swing above; its chord bounds the stroke')
    add('peak speed of C', '0.85 m/s at 0.318 Hz', f'{point_c["peak_speed_m_s"]:.3f} m/s',
        _agrees(point_c['peak_speed_m_s'], 0.85, tolerance),
        'speed magnitude is independent of the ground inclination')
    add('peak acceleration of C', '3.2 m/s^2', f'{point_c["peak_accel_m_s2"]:.3f} m/s^2',
        _agrees(point_c['peak_accel_m_s2'], 3.2, tolerance),
        'at constant crank speed; independent of the ground inclination')
    try:
        initial = Linkage(dataclasses.replace(config, **PAPER_INITIAL_LENGTHS))
        _, q, qd, qdd = constant_speed_motion(speed, 3600)
        initial_e = point_metrics(initial, initial.cycle(q), qd, qdd, 'E')['stroke_vertical_m']
        best = _max_vertical_stroke(initial, 'E')
        add('initial design stroke', '0.502 m (AB 150, BC 400, CD 350, AD 500 mm)',
            f'E {initial_e:.3f} m (at most {best:.3f} m), swing '
            f'{math.degrees(initial.rocker_swing):.2f} deg', _agrees(best, 0.502, tolerance),
            'same arc argument with the initial lengths and this CE')
    except ValueError as error:
        add('initial design stroke', '0.502 m', f'not computable: {error}', False, 'linkage')
    half = analyze(LinkageDynamics(_scaled(config, 0.5)), with_checks=False)['points']['E']
    add('half-scale linkage', 'stroke 0.291 m, 0.416 m/s, 1.361 m/s^2 (from 0.463 m, 0.85, 3.2)',
        f'E: {half["stroke_vertical_m"]:.3f} m, {half["peak_speed_m_s"]:.3f} m/s, '
        f'{half["peak_accel_m_s2"]:.3f} m/s^2', False,
        'kinematics scale linearly: halving every length halves stroke, speed and acceleration '
        '(0.2315 m, 0.425 m/s, 1.6 m/s^2 from the paper\'s own figures)')
    rms_above_peak = [name for name, peak, rms in (('gravity', 25.75, 26.51),
                                                   ('friction', 2.64, 2.91)) if rms > peak]
    add('torque table 3.2', 'gravity RMS 26.51 > max 25.75; friction RMS 2.91 > max 2.64',
        'computed RMS <= peak for every part: ' + ', '.join(
            f'{p} {torque[p]["peak"]:.2f}/{torque[p]["rms"]:.2f}' for p in
            ('inertial', 'gravity', 'damping', 'friction', 'coulomb', 'total')) + ' N m (peak/rms)',
        not rms_above_peak, 'an RMS value can never exceed the peak of the same signal')
    add('peak crank torque', '28.79 N m at 180 deg', f'{torque["total"]["peak"]:.2f} N m',
        _agrees(torque['total']['peak'], 28.79, tolerance),
        'with the documented default mass model (the paper states no masses)',
        status=MASS_DEPENDENT)
    net = report['energy_j']['net']
    add('gravity work per cycle', '18.42 J of 26.57 J per cycle against gravity',
        f'net {net["gravity"]:.2e} J (positive part {report["energy_j"]["positive"]["gravity"]:.2f} J)',
        False, 'gravity is conservative: its net work over a closed cycle is zero')
    period = 2.0 * math.pi / speed
    add('power vs energy', 'mean 55.76 W, 26.57 J per cycle at 0.318 Hz (= 8.45 W), mean torque '
        '24.23 N m at 2 rad/s (= 48.5 W)', f'mean {report["power_w"]["mean"]:.3f} W = '
        f'{report["energy_per_cycle_j"]:.3f} J / {period:.3f} s', False,
        'the three figures of the paper disagree with each other; ours are one computation')
    add('motor size', '40 N m servo with 10:1, continuous 35 N m, "8100 % margin" over 28.79 N m',
        f'crank peak {torque["total"]["peak"]:.2f} N m, motor peak '
        f'{report["motor"]["peak_torque_nm"]:.2f} N m / continuous '
        f'{report["motor"]["continuous_torque_nm"]:.2f} N m after the reducer',
        False, '40 / 28.79 is a 39 % margin, not 8100 %; requirement depends on masses')
    for joint, stress, factor in (('A', 24.88, 12.32), ('B', 21.06, 15.11), ('C', 27.45, 10.05),
                                  ('D', 28.45, 9.7)):
        add(f'safety factor {joint}', f'{factor} from {stress} MPa (yield 276)',
            f'276 / {stress} = {276.0 / stress:.2f}', _agrees(276.0 / stress, factor, 0.01),
            'the paper\'s own arithmetic')
    rod_stress = 32.0 * 28.79 / (math.pi * 0.010 ** 3) / 1e6
    add('10 mm rod under the stated torque', 'max von Mises 28.45 MPa',
        f'crank root bending 32 T / (pi d^3) = {rod_stress:.0f} MPa for 28.79 N m; for this '
        f'model: {report["stress_mpa"]["crank"]["von_mises"]:.1f} MPa crank, '
        f'{report["stress_mpa"]["rocker"]["von_mises"]:.1f} MPa rocker, min safety factor '
        f'{report["min_safety_factor"]:.2f}', False,
        'the crank must carry the drive torque in bending at its root')
    drive = paper_drive_from_rest(dynamics)
    span = drive['high'] - drive['low']
    add('drive 2.5 sin(2 pi t) N m from rest', 'drives the mechanism through its cycle',
        f'crank range [{math.degrees(drive["low"]):+.1f}, {math.degrees(drive["high"]):+.1f}] deg '
        f'in {drive["duration_s"]:g} s (reached at {drive["t_low"]:.2f} / {drive["t_high"]:.2f} s), '
        f'span {math.degrees(span):.1f} deg, net {drive["final"] / (2 * math.pi):+.2f} turns',
        span >= 2.0 * math.pi,
        f'RK4 {drive["dt_s"] * 1e3:g} ms with the torque at every stage; step-halving error '
        f'estimate {drive["error_estimate_early_rad"]:.1e} rad over the first '
        f'{WELL_CONDITIONED_S:g} s, {drive["error_estimate_rad"]:.1e} rad over the run (the '
        'driven swing is sensitive to initial conditions, so the final angle is known less '
        f'well than the range); 2.5 N m is below the {report["torque_nm"]["gravity"]["peak"]:.2f} '
        'N m gravity peak: the crank can only go over by swinging up',
        status=MASS_DEPENDENT)
    drift = energy_drift(dynamics)
    add('energy conservation', '0.023 J per cycle', f'{drift["per_cycle_j"]:.2e} J per cycle '
        '(lossless RK4, 1 ms, with rotor inertia)', drift['per_cycle_j'] <= 0.023,
        'a property of each code; ours is checked on every analysis')
    match = periodicity(dynamics)
    add('periodicity', '99.97 % cycle match', f'{match["cycle_match_percent"]:.6f} %',
        match['cycle_match_percent'] >= 99.97, 'computed-torque tracking, RK4 1 ms')
    add('Newton-Euler vs Lagrange', 'torque equilibrium 0.008 N m',
        f'{float(np.max(np.abs(report["arrays"]["forces"].crank_torque - report["arrays"]["breakdown"].total))):.1e} N m',
        True, 'independent Newton-Euler solve of the three links')
    return claims


def format_claims(claims):
    """The claims as a Markdown table."""
    lines = ['| topic | paper | computed | status | reason |', '|---|---|---|---|---|']
    for claim in claims:
        lines.append(f'| {claim.topic} | {claim.paper} | {claim.computed} | {claim.status} | '
                     f'{claim.reason} |')
    return '\n'.join(lines)
