"""Benchmarks of swingboard_dynamics (prints figures; no assertions on time).

Run: .venv/bin/python bench/bench_dynamics.py [--quick]

1. Forward simulation of one hour at 1 kHz (3.6 M RK4 steps): numba engine vs the pure-Python
   Plant measured in the same run (on a slice, extrapolated; both agree on that slice).
2. Full-cycle analysis over 3600 crank angles (kinematics, inverse dynamics, Newton-Euler
   forces, stresses; numpy): vs a scalar per-angle loop over the same quantities.
3. One feedforward_torque call (the controller's hot path) vs inverse_dynamics (breakdown) and
   vs a one-element numpy evaluation.
4. Link-length optimisation (multistart SLSQP, epigraph form of the peak torque) for flexion
   28 / extension 38 deg: evaluations, time and objective beside the fixed reference run below
   (same seed and budget: evaluations and objective must match exactly on any machine; only the
   time depends on the machine and its load).

Every figure line carries the 1-minute load average (os.getloadavg) it was measured under.
"""

import argparse
import math
import os
import pathlib
import statistics
import sys
import time
import timeit

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'src' / 'swingboard_dynamics'))

from swingboard_dynamics import LinkageDynamics, default_config  # noqa: E402
from swingboard_dynamics.analysis import analyze  # noqa: E402
from swingboard_dynamics.forces import joint_forces  # noqa: E402
from swingboard_dynamics.optimize import DesignLimits, optimise_lengths  # noqa: E402
from swingboard_dynamics.simulate import _compiled_kernel, simulate  # noqa: E402


def best_of(function, repeats):
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        function()
        times.append(time.perf_counter() - began)
    return min(times), statistics.median(times)


def bench_simulation(dynamics, quick):
    steps = 360_000 if quick else 3_600_000
    baseline_steps = 20_000 if quick else 60_000
    began = time.perf_counter()
    _compiled_kernel()
    simulate(dynamics, 0.5, 0.0, 1e-3, 10, 'sine', 3.0, 0.3, engine='numba')
    compile_s = time.perf_counter() - began
    python = simulate(dynamics, 0.5, 0.0, 1e-3, baseline_steps, 'sine', 3.0, 0.3, engine='python')
    fast_slice = simulate(dynamics, 0.5, 0.0, 1e-3, baseline_steps, 'sine', 3.0, 0.3, engine='numba')
    agreement = float(np.max(np.abs(fast_slice['q'] - python['q'])))
    fast = simulate(dynamics, 0.5, 0.0, 1e-3, steps, 'sine', 3.0, 0.3, engine='numba',
                    record_every=1000)
    per_step_python = python['seconds'] / baseline_steps
    per_step_fast = fast['seconds'] / steps
    print(f'[simulation] {steps} RK4 steps (dt 1 ms, {steps / 3.6e6:.2f} h; target < 10 s for '
          f'one hour): numba {fast["seconds"]:.2f} s ({per_step_fast * 1e6:.2f} us/step; compile {compile_s:.1f} s, '
          f'once per process; torque at every RK4 stage) ({load()})')
    print(f'[simulation] pure-Python Plant baseline: {per_step_python * 1e6:.1f} us/step '
          f'(measured on {baseline_steps} steps) -> {per_step_python * 3.6e6:.0f} s per hour; '
          f'speed-up x{per_step_python / per_step_fast:.0f}; max |q_numba - q_python| over the '
          f'slice {agreement:.1e} rad ({load()})')
    if quick:
        print(f'[simulation] one hour extrapolated from this run: {per_step_fast * 3.6e6:.2f} s '
              f'(target < 10 s)')


def bench_cycle(dynamics, quick):
    q = np.linspace(0.0, 2 * math.pi, 3600, endpoint=False)
    repeats = 5 if quick else 20
    best, median = best_of(lambda: analyze(dynamics, samples=3600, with_checks=False), repeats)
    print(f'[cycle] full analysis of 3600 crank angles (kinematics, inverse dynamics, forces, '
          f'stresses, metrics): best {best * 1e3:.1f} ms, median {median * 1e3:.1f} ms '
          f'(target < 50 ms) ({load()})')
    linkage = dynamics.linkage

    def scalar_loop():
        for angle in q[:360]:
            linkage.solve(angle)
            linkage.point_motion('E', angle, 2.0, 0.0)
            dynamics.inverse_dynamics(angle, 2.0, 0.0)
            joint_forces(dynamics, angle, 2.0, 0.0)

    loop_best, _ = best_of(scalar_loop, 3)
    print(f'[cycle] baseline, scalar per-angle loop (pose, E motion, inverse dynamics, forces): '
          f'{loop_best * 10 * 1e3:.0f} ms for 3600 angles (measured on 360) -> x'
          f'{loop_best * 10 / best:.0f} slower')


def bench_feedforward(dynamics):
    number = 200_000
    ff = min(timeit.repeat(lambda: dynamics.feedforward_torque(1.234, 2.0, 0.5), number=number,
                           repeat=5)) / number
    breakdown = min(timeit.repeat(lambda: dynamics.inverse_dynamics(1.234, 2.0, 0.5),
                                  number=number // 4, repeat=5)) / (number // 4)
    one = np.array([1.234])
    array = min(timeit.repeat(lambda: dynamics.inverse_dynamics(one, one * 0 + 2.0, one * 0 + 0.5),
                              number=number // 20, repeat=5)) / (number // 20)
    print(f'[feedforward] feedforward_torque: {ff * 1e6:.2f} us/call (target < 20 us); '
          f'inverse_dynamics breakdown {breakdown * 1e6:.2f} us; one-element numpy path '
          f'{array * 1e6:.1f} us (x{array / ff:.0f} slower) ({load()})')


# The fixed reference run of bench_optimisation (default_config(), flexion 28 / extension 38,
# seed 1, 8 starts, max_evaluations 4000), measured once: the same seed must reproduce its
# evaluations, objective and lengths exactly; its time is shown for scale (load in brackets).
REFERENCE_OPTIMISATION = {'evaluations': 246, 'objective_nm': '2.400156',
                          'lengths': (0.05, 0.401415, 0.093035, 0.396655),
                          'seconds': 0.16, 'load': 3.04}   # 2026-12-17, shared 2-core machine


def load():
    return f'load {os.getloadavg()[0]:.2f}'


def bench_optimisation():
    limits = DesignLimits(flexion_deg=28.0, extension_deg=38.0)
    result = optimise_lengths(default_config(), limits, starts=8, seed=1, max_evaluations=4000)
    c = result.config
    found = (round(c.crank, 6), round(c.coupler, 6), round(c.rocker, 6), round(c.ground, 6))
    ref = REFERENCE_OPTIMISATION
    objective = result.metrics.get('objective_nm', float('nan'))
    print(f'[optimise] flexion 28 / extension 38 deg, seed 1: {result.seconds:.2f} s, '
          f'{result.starts} starts, {result.evaluations} evaluations, feasible {result.feasible}, '
          f'peak torque {objective:.6f} N m, lengths {"/".join(f"{v:.6f}" for v in found)} m '
          f'({load()})')
    if ref['evaluations'] is None:
        print('[optimise] reference run: none recorded')
        return
    same = (result.evaluations == ref['evaluations'] and f'{objective:.6f}' == ref['objective_nm']
            and found == ref['lengths'])
    print(f'[optimise] reference run: {ref["seconds"]:.2f} s (load {ref["load"]:.2f}), '
          f'{ref["evaluations"]} evaluations, peak torque {ref["objective_nm"]} N m, lengths '
          f'{"/".join(f"{v:.6f}" for v in ref["lengths"])} m -> same design: {same}; time x'
          f'{result.seconds / ref["seconds"]:.2f}')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='shorter runs')
    args = parser.parse_args()
    dynamics = LinkageDynamics(default_config())
    bench_feedforward(dynamics)
    bench_cycle(dynamics, args.quick)
    bench_optimisation()
    bench_simulation(dynamics, args.quick)


if __name__ == '__main__':
    main()
