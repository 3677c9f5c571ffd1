"""``swingboard-analyze``: design analysis, simulation, optimisation and the paper check.

Every sub-command reads a design YAML (``--config``, default: the shipped design). Bad input
prints one error line to stderr and exits non-zero (2 for usage, 1 for bad data).
"""

import argparse
import csv
import json
import math
import sys

import numpy as np
import yaml

from .config import ConfigError, default_config, load_config
from .dynamics import LinkageDynamics

PROGRAM = 'swingboard-analyze'
MAX_TORQUE = 1e4          # N m at the crank, --torque
MAX_FREQUENCY = 1e3       # Hz, --torque sine
MAX_INITIAL_SPEED = 1e3   # rad/s, --initial-speed-rad-s
MAX_INITIAL_ANGLE_DEG = 1e6


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message."""

    def error(self, message):
        sys.stderr.write(f'{PROGRAM}: error: {message}\n')
        sys.exit(2)


def _load(path):
    return default_config() if path is None else load_config(path)


def _warn(linkage):
    """The design's warnings (near a change point, transmission angle near 0/180 deg), one
    ``swingboard-analyze: warning: ...`` line each on stderr."""
    for text in linkage.warnings:
        sys.stderr.write(f'{PROGRAM}: warning: {text}\n')


def _bounded(name, value, low, high, unit):
    """``value`` if finite and inside [low, high] (unit in the message), else ConfigError."""
    if not (math.isfinite(value) and low <= value <= high):
        raise ConfigError(f'{name} must be between {low:g} and {high:g} {unit} (got {value!r})')
    return value


def _torque_profile(text):
    """'zero' | 'constant:V' | 'sine:A,HZ' -> (kind, amplitude N m, frequency Hz)."""
    try:
        if text == 'zero':
            return 'constant', 0.0, 0.0
        kind, _, values = text.partition(':')
        if kind == 'constant':
            value = float(values)
            if math.isfinite(value) and abs(value) <= MAX_TORQUE:
                return 'constant', value, 0.0
        elif kind == 'sine':
            amplitude, frequency = (float(v) for v in values.split(','))
            if (math.isfinite(amplitude) and abs(amplitude) <= MAX_TORQUE
                    and math.isfinite(frequency) and 0 <= frequency <= MAX_FREQUENCY):
                return 'sine', amplitude, frequency
    except ValueError:
        pass
    raise ConfigError(f'--torque must be zero, constant:V or sine:A,HZ with |V|, |A| <= '
                      f'{MAX_TORQUE:g} N m and 0 <= HZ <= {MAX_FREQUENCY:g} Hz (got {text!r})')


def _json_ready(value):
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, (np.floating, np.integer)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _human_report(report):
    lines = [f'design: {report["design"]}',
             f'Grashof class: {report["grashof_class"]}',
             f'rocker swing: {report["rocker_swing_deg"]:.2f} deg (board '
             f'{report["board_angle_limits_deg"]["min"]:+.2f} .. '
             f'{report["board_angle_limits_deg"]["max"]:+.2f} deg about neutral rocker angle '
             f'{report["neutral_rocker_angle_deg"]:.2f} deg)',
             f'time ratio: {report["time_ratio"]:.4f} (forward '
             f'{report["stroke_crank_angle_deg"]["forward"]:.1f} / return '
             f'{report["stroke_crank_angle_deg"]["return"]:.1f} deg of crank)',
             f'transmission angle: {report["transmission_angle_deg"]["min"]:.1f} .. '
             f'{report["transmission_angle_deg"]["max"]:.1f} deg',
             f'at crank speed {report["crank_speed_rad_s"]:.3f} rad/s:']
    for name in ('C', 'E'):
        p = report['points'][name]
        lines.append(f'  {name}: stroke vertical {p["stroke_vertical_m"]:.4f} m, horizontal '
                     f'{p["stroke_horizontal_m"]:.4f} m; peak speed {p["peak_speed_m_s"]:.3f} m/s,'
                     f' accel {p["peak_accel_m_s2"]:.3f} m/s^2, jerk {p["peak_jerk_m_s3"]:.2f} m/s^3')
    lines.append('  crank torque (peak / rms, N m):')
    for part, values in report['torque_nm'].items():
        lines.append(f'    {part:9s} {values["peak"]:8.3f} / {values["rms"]:8.3f}')
    net, positive = report['energy_j']['net'], report['energy_j']['positive']
    lines.append(f'  power: peak {report["power_w"]["peak"]:.2f} W, mean {report["power_w"]["mean"]:.3f} W;'
                 f' energy per cycle (net) {report["energy_per_cycle_j"]:.3f} J')
    lines.append('  energy per cycle by part (net / positive, J): ' + ', '.join(
        f'{part} {net[part]:.3f}/{positive[part]:.3f}' for part in net if part != 'total'))
    motor = report['motor']
    lines.append(f'  motor after reducer: continuous {motor["continuous_torque_nm"]:.3f} N m '
                 f'(margin x{motor["rated_torque_margin"]:.2f}), peak {motor["peak_torque_nm"]:.3f} '
                 f'N m (x{motor["peak_torque_margin"]:.2f}), {motor["peak_speed_rpm"]:.0f} rpm '
                 f'(x{motor["speed_margin"]:.2f}), power mean {motor["mean_power_w"]:.2f} W / peak '
                 f'{motor["peak_power_w"]:.2f} W')
    lines.append('  joint force peak (N): ' + ', '.join(
        f'{j} {v:.1f}' for j, v in report['joint_force_n'].items()))
    for name, stress in report['stress_mpa'].items():
        lines.append(f'  {name:11s} {stress["material"]}: von Mises {stress["von_mises"]:.2f} MPa '
                     f'(axial {stress["axial"]:.2f}, bending {stress["bending"]:.2f}, torsion '
                     f'{stress["torsion"]:.2f}), safety factor {report["safety_factor"][name]:.2f}')
    lines.append(f'  minimum safety factor: {report["min_safety_factor"]:.2f}')
    checks = report.get('checks')
    if checks:
        lines.append(f'checks: loop closure {checks["loop_closure_residual_m"]:.1e} m, '
                     f'Newton-Euler vs Lagrange {checks["newton_euler_vs_lagrange_nm"]:.1e} N m, '
                     f'energy drift {checks["energy"]["per_oscillation_j"]:.2e} J per oscillation '
                     f'(max error {checks["energy"]["max_energy_error_j"]:.2e} J, '
                     f'{checks["energy"]["oscillations"]:g} oscillations, lossless RK4 '
                     f'{checks["energy"]["dt_s"] * 1e3:g} ms), open-loop periodicity '
                     f'{checks["periodicity"]["cycle_match_percent"]:.6f} %, RK4 vs adaptive '
                     f'reference {checks["rk4_vs_adaptive_reference"]["angle_error_rad"]:.1e} rad '
                     f'over {checks["rk4_vs_adaptive_reference"]["duration_s"]:g} s')
    return '\n'.join(lines)


def _analyze(args):
    from .analysis import analyze
    if not 36 <= args.samples <= 1_000_000:
        raise ConfigError(f'--samples must be between 36 and 1000000 (got {args.samples})')
    dynamics = LinkageDynamics(_load(args.config))
    _warn(dynamics.linkage)
    report = analyze(dynamics, samples=args.samples, with_checks=not args.no_checks)
    if args.plot:
        from .plots import write_plots
        written = write_plots(report, args.plot)
        if not args.json:
            print('plots: ' + ', '.join(written))
    report.pop('arrays')
    if args.json:
        print(json.dumps(_json_ready(report), sort_keys=False))
    else:
        print(_human_report(report))


def _simulate(args):
    from .simulate import simulate
    if not (args.dt > 0 and args.duration > 0 and math.isfinite(args.dt + args.duration)):
        raise ConfigError('--duration and --dt must be positive')
    if args.duration / args.dt > 5e7:
        raise ConfigError('--duration / --dt is above 5e7 steps')
    _bounded('--initial-angle-deg', args.initial_angle_deg, -MAX_INITIAL_ANGLE_DEG,
             MAX_INITIAL_ANGLE_DEG, 'deg')
    _bounded('--initial-speed-rad-s', args.initial_speed_rad_s, -MAX_INITIAL_SPEED,
             MAX_INITIAL_SPEED, 'rad/s')
    if args.every < 1:
        raise ConfigError(f'--every must be at least 1 (got {args.every})')
    dynamics = LinkageDynamics(_load(args.config))
    _warn(dynamics.linkage)
    kind, amplitude, frequency = _torque_profile(args.torque)
    result = simulate(dynamics, math.radians(args.initial_angle_deg), args.initial_speed_rad_s,
                      args.dt, round(args.duration / args.dt), kind, amplitude, frequency,
                      record_every=args.every, input_mode=args.input_mode.replace('-', '_'))
    if args.csv:
        with open(args.csv, 'w', newline='', encoding='utf-8') as stream:
            writer = csv.writer(stream)
            writer.writerow(['t', 'crank_angle_rad', 'crank_speed_rad_s', 'crank_accel_rad_s2',
                             'torque_nm', 'board_angle_deg', 'energy_j'])
            for row in zip(*(result[k] for k in ('t', 'q', 'qd', 'qdd', 'torque',
                                                 'board_angle_deg', 'energy'))):
                writer.writerow([f'{v:.9g}' for v in row])
    energy = result['energy']
    print(f'simulated {result["steps"]} RK4 steps of {args.dt:g} s ({result["engine"]}, '
          f'input {args.input_mode}, '
          f'{result["seconds"]:.3f} s wall): final crank angle {math.degrees(result["q"][-1]):.3f} '
          f'deg, speed {result["qd"][-1]:.4f} rad/s, energy {energy[0]:.4f} -> {energy[-1]:.4f} J, '
          f'crank range {math.degrees(result["q_min"]):.1f} .. {math.degrees(result["q_max"]):.1f} deg'
          + (f'; csv: {args.csv}' if args.csv else ''))


def _optimize(args):
    from .optimize import DesignLimits, optimise_lengths, size_counterweight, write_design
    base = _load(args.config)
    for name in ('max_width', 'max_height', 'max_length', 'counterweight_distance'):
        _bounded('--' + name.replace('_', '-'), getattr(args, name), 1e-3, 10.0, 'm')
    limits = DesignLimits(flexion_deg=args.flexion_deg, extension_deg=args.extension_deg,
                          min_transmission_deg=args.min_transmission_deg,
                          max_width=args.max_width, max_height=args.max_height,
                          max_length=args.max_length, objective=args.objective,
                          optimize_ground_angle=args.optimize_ground_angle)
    if not 1 <= args.starts <= 1000:
        raise ConfigError(f'--starts must be between 1 and 1000 (got {args.starts})')
    result = optimise_lengths(base, limits, starts=args.starts, seed=args.seed)
    config, metrics = result.config, result.metrics
    print(f'{"FEASIBLE" if result.feasible else "INFEASIBLE"}: {result.starts} starts, '
          f'{result.evaluations} evaluations'
          + (' (evaluation budget spent)' if result.budget_exhausted else '')
          + f', seed {args.seed}, {result.seconds:.2f} s')
    print(f'lengths: crank {config.crank:.4f}, coupler {config.coupler:.4f}, rocker '
          f'{config.rocker:.4f}, ground {config.ground:.4f} m, ground angle '
          f'{math.degrees(config.ground_angle):.2f} deg')
    if metrics:
        board = metrics['board']
        print(f'swing {metrics["swing_deg"]:.2f} deg (target '
              f'{args.flexion_deg + args.extension_deg:g}), transmission '
              f'{metrics["transmission_min_deg"]:.1f}..{metrics["transmission_max_deg"]:.1f} deg, '
              f'envelope {metrics["envelope_m"][0]:.3f} x {metrics["envelope_m"][1]:.3f} m, E peak '
              f'speed {board["peak_speed_m_s"]:.3f} m/s, accel {board["peak_accel_m_s2"]:.3f} '
              f'm/s^2, jerk {board["peak_jerk_m_s3"]:.2f} m/s^3; {args.objective} '
              f'{metrics["objective_nm"]:.3f} N m')
    for name, amount in result.violations:
        print(f'  violated: {name} by {amount:.4g} (normalised)')
    if result.feasible:
        counterweight = size_counterweight(LinkageDynamics(config), distance=args.counterweight_distance)
        print(f'counterweight at {counterweight["distance_m"]:.3f} m, {counterweight["angle_deg"]:.1f} '
              f'deg on the rocker: static balance {counterweight["static_balance_mass_kg"]:.2f} kg '
              f'(peak torque {counterweight["peak_torque_static_balance_nm"]:.3f} N m), best '
              f'{counterweight["best_mass_kg"]:.2f} kg ({counterweight["peak_torque_best_nm"]:.3f} '
              f'N m), none {counterweight["peak_torque_without_nm"]:.3f} N m (not written into the design)')
        write_design(result, args.out, limits)
        print(f'design written: {args.out}')
    else:
        print('no design written (infeasible); relax the limits or the targets')
        sys.exit(3)


def _paper(args):
    from .paper import compare, format_claims
    config = _load(args.config)
    _warn(LinkageDynamics(config).linkage)
    claims = compare(config)
    if args.json:
        print(json.dumps([vars(claim) for claim in claims]))
    else:
        print(format_claims(claims))


def build_parser():
    parser = _Parser(prog=PROGRAM, description='Swing-board linkage analysis (see docs/dynamics.md).')
    sub = parser.add_subparsers(dest='command', required=True, parser_class=_Parser)

    def common(p):
        p.add_argument('--config', help='design YAML (default: the shipped design)')
        return p

    p = common(sub.add_parser('analyze', help='kinematics, torques, forces, stresses, checks'))
    p.add_argument('--json', action='store_true', help='one JSON object on stdout')
    p.add_argument('--plot', metavar='DIR', help='write PNG plots into DIR')
    p.add_argument('--samples', type=int, default=3600, help='crank angles per revolution')
    p.add_argument('--no-checks', action='store_true', help='skip the simulation checks')
    p.set_defaults(run=_analyze)

    p = common(sub.add_parser('simulate', help='forward dynamics (RK4)'))
    p.add_argument('--duration', type=float, required=True, help='s')
    p.add_argument('--dt', type=float, default=1e-3, help='s')
    p.add_argument('--initial-angle-deg', type=float, default=0.0)
    p.add_argument('--initial-speed-rad-s', type=float, default=0.0)
    p.add_argument('--torque', default='zero', help='zero | constant:V | sine:A,HZ (N m at the crank)')
    p.add_argument('--csv', metavar='OUT', help='write t, crank_angle_rad, crank_speed_rad_s, ... ')
    p.add_argument('--every', type=int, default=1, help='record every N-th step')
    p.add_argument('--input-mode', choices=('continuous', 'zero-order-hold'), default='continuous',
                   help='torque at every RK4 stage (default) or held over each step as a drive does')
    p.set_defaults(run=_simulate)

    p = common(sub.add_parser('optimize', help='link lengths for target flexion/extension'))
    p.add_argument('--flexion-deg', type=float, required=True)
    p.add_argument('--extension-deg', type=float, required=True)
    p.add_argument('--min-transmission-deg', type=float, default=40.0)
    p.add_argument('--max-width', type=float, default=0.8, help='envelope width, m')
    p.add_argument('--max-height', type=float, default=0.8, help='envelope height, m')
    p.add_argument('--max-length', type=float, default=0.6, help='longest link, m')
    p.add_argument('--objective', choices=('peak-torque', 'rms-torque'), default='peak-torque')
    p.add_argument('--optimize-ground-angle', action='store_true')
    p.add_argument('--starts', type=int, default=8)
    p.add_argument('--seed', type=int, default=1)
    p.add_argument('--counterweight-distance', type=float, default=0.10, help='m from D')
    p.add_argument('--out', default='linkage_optimized.yaml', help='design YAML to write')
    p.set_defaults(run=_optimize)

    p = common(sub.add_parser('paper', help="the paper's claims beside computed values"))
    p.add_argument('--json', action='store_true')
    p.set_defaults(run=_paper)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        args.run(args)
    except BrokenPipeError:  # e.g. piped into head
        sys.stderr.close()
        return 0
    except (ConfigError, ValueError, ArithmeticError, OSError, ImportError, yaml.YAMLError) as error:
        message = str(error).splitlines()[0] if str(error) else type(error).__name__
        sys.stderr.write(f'{PROGRAM}: error: {message}\n')
        return 1
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == '__main__':
    sys.exit(main())
