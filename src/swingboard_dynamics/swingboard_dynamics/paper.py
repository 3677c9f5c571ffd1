"""The seed paper's claims beside what this model computes for a stated configuration.

Every row says what was computed (``computed``), how (``method``) and which test earned its
status (``test``, with the numbers it compared). The paper's numbers are only quoted. Statuses:

- 'consistent' / 'inconsistent': the row's test passed / failed. Tests are two-sided
  (|computed - paper| <= 5 % of the paper's value unless stated) or labelled **one-sided**
  (e.g. "ours <= the paper's error": passing shows only that our code is at least as good).
- 'depends on masses': the paper gives no masses, so the computed value is the one of the
  documented default mass model; the test is still computed and shown, but it cannot confirm
  or refute the paper.
- '-': not a claim (the configuration itself).

No status is a literal: each comes from the comparison named in the ``test`` field.
"""

import dataclasses
import math

import numpy as np

from .analysis import analyze, constant_speed_motion, energy_drift, open_loop_periodicity, point_metrics
from .dynamics import LinkageDynamics
from .kinematics import Linkage

PAPER_INITIAL_LENGTHS = {'crank': 0.150, 'coupler': 0.400, 'rocker': 0.350, 'ground': 0.500}
CONSISTENT, INCONSISTENT, MASS_DEPENDENT = 'consistent', 'inconsistent', 'depends on masses'
NOT_A_CLAIM = '-'


@dataclasses.dataclass
class Claim:
    """One claim of the paper and the computed counterpart.

    Attributes
    ----------
    topic, paper : str
        What the paper claims (quoted figures).
    computed : str
        The computed result (with units).
    method : str
        How it was computed.
    test : str
        The comparison that set ``status``, with its numbers; "one-sided" when it is.
    status : str
        'consistent', 'inconsistent', 'depends on masses' or '-'.
    reason : str
        Why the result is what it is.
    passed : bool or None
        The test's outcome (None for the configuration row).
    """

    topic: str
    paper: str
    computed: str
    method: str
    test: str
    status: str
    reason: str
    passed: object = None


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


def _within(computed, claimed, tolerance):
    """(passed, test text) of |computed - claimed| <= tolerance * |claimed|."""
    passed = _agrees(computed, claimed, tolerance)
    relation = '<=' if passed else '>'
    return passed, (f'|{computed:.4g} - {claimed:.4g}| = {abs(computed - claimed):.3g} {relation} '
                    f'{tolerance * 100:g} % of {claimed:.4g}')


def compare(config, tolerance=0.05):
    """List of :class:`Claim` for ``config`` (the paper's optimized lengths are expected).

    Parameters
    ----------
    config : LinkageConfig
    tolerance : float
        Relative tolerance of the two-sided tests (0.05 = 5 %).
    """
    dynamics = LinkageDynamics(config)
    linkage = dynamics.linkage
    report = analyze(dynamics, with_checks=False)
    swing = report['rocker_swing_deg']
    low, high = report['board_angle_limits_deg']['min'], report['board_angle_limits_deg']['max']
    point_c, point_e = report['points']['C'], report['points']['E']
    speed = config.crank_speed
    torque = report['torque_nm']
    arrays = report['arrays']
    samples = len(arrays['q'])
    at_speed = f'{samples} crank angles of one revolution at {speed:g} rad/s'
    claims = []

    def add(topic, paper, computed, method, passed, test, reason, mass_dependent=False):
        if passed is None:
            status = NOT_A_CLAIM
        elif mass_dependent:
            status = MASS_DEPENDENT
        else:
            status = CONSISTENT if passed else INCONSISTENT
        claims.append(Claim(topic, paper, computed, method, test, status, reason,
                            None if passed is None else bool(passed)))

    lengths = (f'AB {config.crank * 1e3:g}, BC {config.coupler * 1e3:g}, CD {config.rocker * 1e3:g}, '
               f'AD {config.ground * 1e3:g} mm, CE {config.board_extension * 1e3:g} mm, ground '
               f'{math.degrees(config.ground_angle):g} deg, {config.crank_speed:g} rad/s')
    add('configuration', 'optimized AB 122, BC 326, CD 285, AD 375 mm; 0.318 Hz', lengths,
        f'read from {config.source}', None, 'none: not a claim',
        'the configuration every computed value below belongs to')
    add('Grashof', 'crank-rocker, full crank rotation', report['grashof_class'],
        'Grashof classification of the four lengths', report['grashof_class'] == 'crank-rocker',
        f'class == crank-rocker: {report["grashof_class"] == "crank-rocker"}',
        's + l < p + q with the crank shortest')
    passed, test = _within(swing, 66.0, tolerance)
    add('board swing', 'flexion 28 + extension 38 = 66 deg', f'{swing:.2f} deg',
        'rocker angle between the two dead centres (crank and coupler collinear, closed form)',
        passed, test, 'no ground inclination or board neutral changes it')
    flexion_ok, flexion_test = _within(high, 28.0, tolerance)
    extension_ok, extension_test = _within(-low, 38.0, tolerance)
    add('flexion / extension', '28 / 38 deg', f'{high:.2f} / {-low:.2f} deg (neutral '
        f'{report["neutral_rocker_angle_deg"]:.2f} deg rocker)',
        'board angle limits about the configured neutral', flexion_ok and extension_ok,
        f'flexion {flexion_test}; extension {extension_test}',
        'the split depends on the configured board neutral; the total cannot exceed the swing')
    for name, point in (('C', point_c), ('E', point_e)):
        best = _max_vertical_stroke(linkage, name)
        passed, test = _within(point['stroke_vertical_m'], 0.463, tolerance)
        reachable = best >= 0.463 * (1.0 - tolerance)
        add(f'vertical stroke of {name}', '0.463 m', f'{point["stroke_vertical_m"]:.3f} m '
            f'(at most {best:.3f} m at any ground inclination)',
            f'range of the height of {name} over {at_speed}; bound: chord 2 r sin(swing / 2) of '
            'its arc about D', passed and reachable,
            f'{test}; one-sided bound: chord {best:.3f} m >= 0.463 m (-{tolerance * 100:g} %): '
            f'{reachable}', 'the point moves on an arc about D of the swing above')
    passed, test = _within(point_c['peak_speed_m_s'], 0.85, tolerance)
    add('peak speed of C', '0.85 m/s at 0.318 Hz', f'{point_c["peak_speed_m_s"]:.3f} m/s',
        f'max |v_C| over {at_speed} (analytic velocity)', passed, test,
        'speed magnitude is independent of the ground inclination')
    passed, test = _within(point_c['peak_accel_m_s2'], 3.2, tolerance)
    add('peak acceleration of C', '3.2 m/s^2', f'{point_c["peak_accel_m_s2"]:.3f} m/s^2',
        f'max |a_C| over {at_speed} (analytic acceleration)', passed, test,
        'at constant crank speed; independent of the ground inclination')
    try:
        initial = Linkage(dataclasses.replace(config, **PAPER_INITIAL_LENGTHS))
        _, q, qd, qdd = constant_speed_motion(speed, 3600)
        initial_e = point_metrics(initial, initial.cycle(q), qd, qdd, 'E')['stroke_vertical_m']
        best = _max_vertical_stroke(initial, 'E')
        passed, test = _within(best, 0.502, tolerance)
        add('initial design stroke', '0.502 m (AB 150, BC 400, CD 350, AD 500 mm)',
            f'E {initial_e:.3f} m (at most {best:.3f} m), swing '
            f'{math.degrees(initial.rocker_swing):.2f} deg',
            'the initial lengths with this CE: stroke of E and its chord bound',
            passed, f'chord bound {test}', 'same arc argument with the initial lengths')
    except ValueError as error:
        add('initial design stroke', '0.502 m', f'not computable: {error}', 'the initial lengths',
            False, 'the linkage does not close', 'linkage')
    half = analyze(LinkageDynamics(_scaled(config, 0.5)), with_checks=False)['points']['E']
    paper_half = (0.291, 0.416, 1.361)
    paper_full_halved = (0.463 / 2, 0.85 / 2, 3.2 / 2)
    ours_ratio = half['stroke_vertical_m'] / point_e['stroke_vertical_m']
    checks = [_agrees(h, f, tolerance) for h, f in zip(paper_half, paper_full_halved)]
    add('half-scale linkage', 'stroke 0.291 m, 0.416 m/s, 1.361 m/s^2 (from 0.463 m, 0.85, 3.2)',
        f'E: {half["stroke_vertical_m"]:.3f} m, {half["peak_speed_m_s"]:.3f} m/s, '
        f'{half["peak_accel_m_s2"]:.3f} m/s^2 (stroke ratio to full scale {ours_ratio:.4f})',
        'every length, board and load position halved, same crank speed, analysed again',
        all(checks), 'the paper\'s half-scale figures vs half its full-scale ones (0.2315 m, '
        f'0.425 m/s, 1.6 m/s^2) within {tolerance * 100:g} %: stroke {checks[0]}, speed '
        f'{checks[1]}, acceleration {checks[2]}',
        'kinematics scale linearly: halving every length halves stroke, speed and acceleration')
    paper_table = (('inertial', 28.79, 28.45), ('gravity', 25.75, 26.51), ('damping', 8.98, 8.73),
                   ('spring', 1.85, 1.78), ('friction', 2.64, 2.91), ('coulomb', 1.98, 1.62))
    rms_above_peak = [name for name, peak, rms in paper_table if rms > peak]
    ours_ok = all(torque[p]['rms'] <= torque[p]['peak'] for p in torque)
    add('torque table 3.2', 'gravity RMS 26.51 > max 25.75; friction RMS 2.91 > max 2.64',
        'RMS <= peak for every part: ' + ', '.join(
            f'{p} {torque[p]["peak"]:.2f}/{torque[p]["rms"]:.2f}' for p in
            ('inertial', 'gravity', 'damping', 'friction', 'coulomb', 'total')) + ' N m (peak/rms)',
        f'inverse dynamics breakdown over {at_speed}, time-weighted RMS',
        not rms_above_peak, f'RMS <= peak for every row of the paper\'s table: fails for '
        f'{", ".join(rms_above_peak) or "none"}; ours: {ours_ok}',
        'an RMS value can never exceed the peak of the same signal')
    passed, test = _within(torque['total']['peak'], 28.79, tolerance)
    add('peak crank torque', '28.79 N m at 180 deg', f'{torque["total"]["peak"]:.2f} N m',
        f'max |tau| of the inverse dynamics over {at_speed}', passed, test,
        'with the documented default mass model (the paper states no masses)',
        mass_dependent=True)
    crank_length = config.crank
    needed = 28.79 / crank_length
    forces = arrays['forces']
    ours_force = float(np.max(np.abs(forces.B)))
    ours_needed = torque['total']['peak'] / crank_length
    add('joint force at B vs crank torque', 'B dynamic load 23.41 N (Table 3.6) with 28.79 N m '
        'crank torque', f'28.79 N m / AB {crank_length:.3f} m = {needed:.0f} N at least; this model: '
        f'peak |F_B| {ours_force:.1f} N for peak {torque["total"]["peak"]:.2f} N m (>= '
        f'{ours_needed:.1f} N)', 'moment balance of the crank about A: the drive torque reaches '
        'the coupler only through the pin force at B, |tau| <= AB |F_B| (crank weight and joint '
        'friction neglected in the bound); ours from the Newton-Euler solve',
        23.41 >= needed, f'one-sided: 23.41 N >= {needed:.0f} N: {23.41 >= needed}; ours '
        f'{ours_force:.1f} N >= {ours_needed:.1f} N: {ours_force >= ours_needed}',
        'the paper\'s joint forces are an order of magnitude too small for its own torque')
    net = report['energy_j']['net']
    passed, test = _within(net['gravity'], 18.42, tolerance)
    add('gravity work per cycle', '18.42 J of 26.57 J per cycle against gravity',
        f'net {net["gravity"]:.2e} J (positive part {report["energy_j"]["positive"]["gravity"]:.2f} J)',
        f'integral of G(q) qd dt over {at_speed}', passed, test,
        'gravity is conservative: its net work over a closed cycle is zero')
    paper_mean = 26.57 * 0.318
    passed, test = _within(paper_mean, 55.76, tolerance)
    period = 2.0 * math.pi / speed
    add('power vs energy', 'mean 55.76 W, 26.57 J per cycle at 0.318 Hz, mean torque 24.23 N m '
        'at 2 rad/s', f'paper: 26.57 J x 0.318 Hz = {paper_mean:.2f} W, 24.23 N m x 2 rad/s = '
        f'{24.23 * 2:.1f} W; ours: mean {report["power_w"]["mean"]:.3f} W = '
        f'{report["energy_per_cycle_j"]:.3f} J / {period:.3f} s',
        'the paper\'s own figures multiplied out; ours: mean of tau qd over the revolution',
        passed, f'paper\'s energy x frequency vs its mean power: {test}',
        'the three figures of the paper disagree with each other; ours are one computation')
    margin = 40.0 / 28.79 - 1.0
    passed, test = _within(margin * 100.0, 8100.0, tolerance)
    add('motor size', '40 N m servo with 10:1, continuous 35 N m, "8100 % margin" over 28.79 N m',
        f'40 / 28.79 = {margin * 100:.0f} % margin; this model: crank peak '
        f'{torque["total"]["peak"]:.2f} N m, motor peak {report["motor"]["peak_torque_nm"]:.2f} '
        f'N m / continuous {report["motor"]["continuous_torque_nm"]:.2f} N m after the reducer',
        'the paper\'s arithmetic; ours: crank torque / (ratio x efficiency) when driving',
        passed, f'margin in %: {test}', 'the requirement itself depends on masses')
    for joint, stress, factor in (('A', 24.88, 12.32), ('B', 21.06, 15.11), ('C', 27.45, 10.05),
                                  ('D', 28.45, 9.7)):
        passed, test = _within(276.0 / stress, factor, 0.01)
        add(f'safety factor {joint}', f'{factor} from {stress} MPa (yield 276)',
            f'276 / {stress} = {276.0 / stress:.2f}', 'yield / stress with the paper\'s numbers',
            passed, test, 'the paper\'s own arithmetic')
    rod_stress = 32.0 * 28.79 / (math.pi * 0.010 ** 3) / 1e6
    passed, test = _within(rod_stress, 28.45, tolerance)
    add('10 mm rod under the stated torque', 'max von Mises 28.45 MPa',
        f'crank root bending 32 T / (pi d^3) = {rod_stress:.0f} MPa for 28.79 N m; this model: '
        f'{report["stress_mpa"]["crank"]["von_mises"]:.1f} MPa crank, '
        f'{report["stress_mpa"]["rocker"]["von_mises"]:.1f} MPa rocker, min safety factor '
        f'{report["min_safety_factor"]:.2f}',
        'bending of a 10 mm solid rod carrying the paper\'s torque at its root; ours: beam '
        'stresses of every rod over the revolution', passed, test,
        'the crank must carry the drive torque in bending at its root')
    drive = paper_drive_from_rest(dynamics)
    span = drive['high'] - drive['low']
    full_turn = span >= 2.0 * math.pi
    add('drive 2.5 sin(2 pi t) N m from rest', 'drives the mechanism through its cycle',
        f'crank range [{math.degrees(drive["low"]):+.1f}, {math.degrees(drive["high"]):+.1f}] deg '
        f'in {drive["duration_s"]:g} s (reached at {drive["t_low"]:.2f} / {drive["t_high"]:.2f} s), '
        f'span {math.degrees(span):.1f} deg, net {drive["final"] / (2 * math.pi):+.2f} turns',
        f'RK4 {drive["dt_s"] * 1e3:g} ms from q = 0 at rest, the torque evaluated at every stage; '
        f'step-halving error estimate {drive["error_estimate_early_rad"]:.1e} rad over the first '
        f'{WELL_CONDITIONED_S:g} s, {drive["error_estimate_rad"]:.1e} rad over the run',
        full_turn, f'a full turn (span >= 360 deg): {full_turn}',
        f'2.5 N m is below the {torque["gravity"]["peak"]:.2f} N m gravity peak: the crank can '
        'only go over by swinging up; the driven swing is sensitive to initial conditions, so '
        'the final angle is known less well than the range', mass_dependent=True)
    drift = energy_drift(dynamics)
    bare = energy_drift(dynamics, rotor_inertia=False)
    ok = drift['per_oscillation_j'] <= 0.023
    bare_text = ('diverges (non-finite state)' if bare['diverged'] else
                 f'{bare["per_oscillation_j"]:.3g} J per oscillation (max error '
                 f'{bare["max_energy_error_j"]:.3g} J)')
    add('energy conservation', '0.023 J per cycle',
        f'{drift["per_oscillation_j"]:.2e} J per oscillation, max error '
        f'{drift["max_energy_error_j"]:.2e} J ({drift["oscillations"]:g} oscillations in '
        f'{drift["duration_s"]:g} s); without the rotor/reducer inertia: {bare_text}',
        f'undriven, lossless RK4 {drift["dt_s"] * 1e3:g} ms swing from rest, |E(end) - E(0)| / '
        'oscillations and max |E(t) - E(0)|', ok,
        f'one-sided: ours {drift["per_oscillation_j"]:.2e} <= 0.023 J: {ok} (without rotor '
        f'inertia: {bare["per_oscillation_j"] <= 0.023})',
        'a property of each code and model: ours passes because the model carries the reflected '
        'rotor inertia; the bare linkage whips through near the gravity minimum')
    match = open_loop_periodicity(dynamics)
    ok = match['cycle_match_percent'] >= 99.97
    add('periodicity', '99.97 % cycle match', f'{match["cycle_match_percent"]:.6f} % (speed '
        f'{match["speed_difference_rad_s"]:.1e} rad/s, angle {match["angle_difference_rad"]:.1e} rad '
        'off after one revolution)', 'open loop: the inverse-dynamics torque of constant '
        f'{speed:g} rad/s replayed as a function of time (RK4 {match["dt_s"] * 1e3:.3g} ms, '
        'torque at every stage, no feedback) from the exact start state',
        ok, f'one-sided: {match["cycle_match_percent"]:.6f} % >= 99.97 %: {ok}',
        'forward dynamics, inverse dynamics and the integrator agree; with feedback it would '
        'hold by construction')
    residual = float(np.max(np.abs(arrays['forces'].crank_torque - arrays['breakdown'].total)))
    ok = residual <= 0.008
    add('Newton-Euler vs Lagrange', 'torque equilibrium 0.008 N m', f'{residual:.1e} N m',
        f'max |tau_Newton-Euler - tau_Lagrange| over {at_speed}: independent rigid-body solve of '
        'the three links', ok, f'one-sided: {residual:.1e} <= 0.008 N m: {ok}',
        'two derivations of the same model agree to rounding')
    return claims


def format_claims(claims):
    """The claims as a Markdown table (topic, paper, computed, how, test, status, reason)."""
    lines = ['| topic | paper | computed | how | test | status | reason |',
             '|---|---|---|---|---|---|---|']
    def cell(text):
        # |x| inside a cell is not a column break; <defaults> is not an HTML tag
        return str(text).replace('|', '\\|').replace('<', '&lt;')

    for claim in claims:
        lines.append('| ' + ' | '.join(cell(getattr(claim, field)) for field in (
            'topic', 'paper', 'computed', 'method', 'test', 'status', 'reason')) + ' |')
    return '\n'.join(lines)
