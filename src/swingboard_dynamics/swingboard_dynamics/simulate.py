"""Long forward simulations: the same RK4 as :class:`~.dynamics.Plant`, as a numba-compiled
loop over the same formulas (:mod:`._kernels`), with a pure-Python engine as fallback and
baseline.

Torque profiles: ``constant`` (amplitude) or ``sine`` (amplitude * sin(2 pi f t)), held over each
step as the drive holds its torque command.
"""

import math
import time

import numpy as np

from ._kernels import B_DRIVE, EPS, SCALAR, T_DRIVE
from .dynamics import Plant

_COMPILED = {}
AUTO_NUMBA_STEPS = 200_000  # below this the compile time (~1 s) is not worth it


def _rebind(function, direction):
    """A copy of a kernel closure whose ``rocker_direction`` cell is the compiled one."""
    import types
    cells = tuple(types.CellType(direction) if name == 'rocker_direction' else cell
                  for name, cell in zip(function.__code__.co_freevars, function.__closure__))
    return types.FunctionType(function.__code__, function.__globals__, function.__name__,
                              function.__defaults__, cells)


def _compiled_kernel():
    """Build (once per process) the numba RK4 loop over the scalar formulas."""
    if 'run' in _COMPILED:
        return _COMPILED['run']
    import numba

    jit = numba.njit(error_model='numpy')  # IEEE division semantics, no Python checks
    # the kernels call rocker_direction through their closure: compile it first, then rebuild
    # the two kernels around the compiled one
    direction = jit(SCALAR[4])
    terms = jit(_rebind(SCALAR[2], direction))
    potential = jit(_rebind(SCALAR[3], direction))

    @jit
    def acceleration(q, w, tau, p):
        inertia, d_inertia, gravity, damping, coulomb, spring, _ = terms(q, p)
        return (tau - 0.5 * d_inertia * w * w - gravity - spring - (damping + p[B_DRIVE]) * w
                - (coulomb + p[T_DRIVE]) * math.tanh(w / p[EPS])) / inertia

    @jit
    def run(q, w, dt, steps, sine, amplitude, frequency, every, p, out):
        q_min = q
        q_max = q
        row = 0
        omega = 2.0 * math.pi * frequency
        for k in range(steps + 1):
            t = k * dt
            tau = amplitude * math.sin(omega * t) if sine else amplitude
            if k % every == 0 or k == steps:
                inertia = terms(q, p)[0]
                out[row, 0] = t
                out[row, 1] = q
                out[row, 2] = w
                out[row, 3] = acceleration(q, w, tau, p)
                out[row, 4] = tau
                out[row, 5] = 0.5 * inertia * w * w + potential(q, p)
                row += 1
            if k == steps:
                break
            k1q = w
            k1w = acceleration(q, w, tau, p)
            k2q = w + 0.5 * dt * k1w
            k2w = acceleration(q + 0.5 * dt * k1q, k2q, tau, p)
            k3q = w + 0.5 * dt * k2w
            k3w = acceleration(q + 0.5 * dt * k2q, k3q, tau, p)
            k4q = w + dt * k3w
            k4w = acceleration(q + dt * k3q, k4q, tau, p)
            q = q + dt / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
            w = w + dt / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
            q_min = min(q_min, q)
            q_max = max(q_max, q)
        return row, q_min, q_max

    _COMPILED['run'] = run
    return run


def _python_run(dynamics, q, w, dt, steps, sine, amplitude, frequency, every, out):
    plant = Plant(dynamics, crank_angle=q, crank_velocity=w)
    omega = 2.0 * math.pi * frequency
    q_min = q_max = q
    row = 0
    for k in range(steps + 1):
        t = k * dt
        tau = amplitude * math.sin(omega * t) if sine else amplitude
        if k % every == 0 or k == steps:
            out[row] = (t, plant.crank_angle, plant.crank_velocity,
                        dynamics.forward_acceleration(plant.crank_angle, plant.crank_velocity, tau),
                        tau, dynamics.energy(plant.crank_angle, plant.crank_velocity))
            row += 1
        if k == steps:
            break
        q, _, _ = plant.step(tau, dt)
        q_min, q_max = min(q_min, q), max(q_max, q)
    return row, q_min, q_max


def simulate(dynamics, crank_angle, crank_velocity, dt, steps, torque='constant', amplitude=0.0,
             frequency=0.0, record_every=1, engine='auto'):
    """Fixed-step RK4 from (crank_angle rad, crank_velocity rad/s) for ``steps`` steps of ``dt``.

    Parameters
    ----------
    torque : {'constant', 'sine'}
        Crank torque amplitude (N m) [* sin(2 pi frequency t)].
    record_every : int
        Keep every n-th state (the last one always).
    engine : {'auto', 'numba', 'python'}

    Returns
    -------
    dict
        Arrays 't', 'q', 'qd', 'qdd', 'torque', 'energy', 'board_angle_deg'; 'q_min', 'q_max',
        'steps', 'engine', 'seconds' (wall time of the integration, compile time excluded).
    """
    if torque not in ('constant', 'sine'):
        raise ValueError(f"torque must be 'constant' or 'sine' (got {torque!r})")
    if not (dt > 0 and steps >= 1 and record_every >= 1):
        raise ValueError('need dt > 0, steps >= 1 and record_every >= 1')
    if engine == 'auto':
        engine = 'numba' if steps >= AUTO_NUMBA_STEPS else 'python'
    rows = steps // record_every + 2
    out = np.empty((rows, 6))
    sine = torque == 'sine'
    arguments = (float(crank_angle), float(crank_velocity), float(dt), int(steps), sine,
                 float(amplitude), float(frequency), int(record_every))
    if engine == 'numba':
        run = _compiled_kernel()
        began = time.perf_counter()
        used, q_min, q_max = run(*arguments, dynamics.parameters, out)
    elif engine == 'python':
        began = time.perf_counter()
        used, q_min, q_max = _python_run(dynamics, *arguments, out)
    else:
        raise ValueError(f"engine must be 'auto', 'numba' or 'python' (got {engine!r})")
    seconds = time.perf_counter() - began
    out = out[:used]
    if not np.all(np.isfinite(out)):
        raise ValueError('simulation diverged (non-finite state); reduce --dt')
    neutral = dynamics.linkage.neutral_rocker_angle
    board = np.degrees(dynamics.linkage.cycle(out[:, 1])['rocker_angle'] - neutral)
    return {'t': out[:, 0], 'q': out[:, 1], 'qd': out[:, 2], 'qdd': out[:, 3],
            'torque': out[:, 4], 'energy': out[:, 5], 'board_angle_deg': board,
            'q_min': float(q_min), 'q_max': float(q_max), 'steps': int(steps), 'engine': engine,
            'seconds': seconds}


def simulate_reference(dynamics, crank_angle, crank_velocity, duration, torque=0.0,
                       rtol=1e-11, atol=1e-12):
    """Adaptive high-order reference (scipy DOP853) for checking the fixed-step RK4: the crank
    under a constant torque (N m). Returns a scipy OdeResult with dense output ``sol(t)``."""
    from scipy.integrate import solve_ivp

    def rhs(_, state):
        return (state[1], dynamics.forward_acceleration(state[0], state[1], torque))

    result = solve_ivp(rhs, (0.0, duration), (crank_angle, crank_velocity), method='DOP853',
                       rtol=rtol, atol=atol, dense_output=True)
    if not result.success:
        raise ValueError(f'reference integration failed: {result.message}')
    return result


def rk4_against_reference(dynamics, crank_angle, crank_velocity, duration=3.0, dt=1e-3,
                          torque=0.0):
    """Max |q_RK4 - q_reference| (rad) and |qd| error (rad/s) over ``duration`` s."""
    reference = simulate_reference(dynamics, crank_angle, crank_velocity, duration, torque)
    run = simulate(dynamics, crank_angle, crank_velocity, dt, round(duration / dt), 'constant',
                   torque, engine='python')
    exact = reference.sol(run['t'])
    return {'angle_error_rad': float(np.max(np.abs(run['q'] - exact[0]))),
            'speed_error_rad_s': float(np.max(np.abs(run['qd'] - exact[1]))),
            'duration_s': duration, 'dt_s': dt}
