"""Long forward simulations: the same RK4 as :class:`~.dynamics.Plant`, as a numba-compiled
loop over the same formulas (:mod:`._kernels`), with a pure-Python engine as fallback and
baseline.

Torque profiles: ``constant`` (amplitude), ``sine`` (amplitude * sin(2 pi f t)) or any callable
``torque(t, q, qd)`` (Python engine). Input modes: ``continuous`` (default) evaluates the torque
at every RK4 stage, so a smooth input is integrated to fourth order; ``zero_order_hold`` holds
the value at the start of each step, as the drive holds its torque command (first order in dt
for a time-varying input).
"""

import math
import time

import numpy as np

from ._kernels import B_DRIVE, EPS, SCALAR, T_DRIVE
from .dynamics import CONTINUOUS, INPUT_MODES, ZERO_ORDER_HOLD, Plant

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
    def run(q, w, dt, steps, sine, held, amplitude, frequency, every, p, out):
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
            if held or not sine:
                tau_mid = tau
                tau_end = tau
            else:  # the input at every RK4 stage
                tau_mid = amplitude * math.sin(omega * (t + 0.5 * dt))
                tau_end = amplitude * math.sin(omega * (t + dt))
            k1q = w
            k1w = acceleration(q, w, tau, p)
            k2q = w + 0.5 * dt * k1w
            k2w = acceleration(q + 0.5 * dt * k1q, k2q, tau_mid, p)
            k3q = w + 0.5 * dt * k2w
            k3w = acceleration(q + 0.5 * dt * k2q, k3q, tau_mid, p)
            k4q = w + dt * k3w
            k4w = acceleration(q + dt * k3q, k4q, tau_end, p)
            q = q + dt / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
            w = w + dt / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
            if not (math.isfinite(q) and math.isfinite(w)):
                # stop at the first non-finite state: the caller reports where it diverged
                out[row, 0] = t + dt
                out[row, 1] = q
                out[row, 2] = w
                out[row, 3] = w
                out[row, 4] = tau_end
                out[row, 5] = q
                row += 1
                break
            q_min = min(q_min, q)
            q_max = max(q_max, q)
        return row, q_min, q_max

    _COMPILED['run'] = run
    return run


def _python_run(dynamics, q, w, dt, steps, torque_of, held, every, out):
    """The same loop as the compiled ``run`` on :class:`Plant` (any ``torque_of(t, q, qd)``)."""
    plant = Plant(dynamics, crank_angle=q, crank_velocity=w)
    q_min = q_max = q
    row = 0
    for k in range(steps + 1):
        t = k * dt
        tau = torque_of(t, plant.crank_angle, plant.crank_velocity)
        if k % every == 0 or k == steps:
            out[row] = (t, plant.crank_angle, plant.crank_velocity,
                        dynamics.forward_acceleration(plant.crank_angle, plant.crank_velocity, tau),
                        tau, dynamics.energy(plant.crank_angle, plant.crank_velocity))
            row += 1
        if k == steps:
            break
        plant.time = t  # the stage times are k dt + (0, dt/2, dt), as in the compiled loop
        try:
            if held:
                q, _, _ = plant.step_held(tau, dt)
            else:
                q, _, _ = plant.step_continuous(torque_of, dt)
        except ValueError:
            out[row] = (t + dt, math.nan, math.nan, math.nan, tau, math.nan)
            row += 1
            break
        q_min, q_max = min(q_min, q), max(q_max, q)
    return row, q_min, q_max


def profile(torque='constant', amplitude=0.0, frequency=0.0):
    """The input torque as a function ``torque_of(t, q, qd)`` (N m; t s).

    Parameters
    ----------
    torque : {'constant', 'sine'} or callable
        ``constant``: ``amplitude``; ``sine``: ``amplitude * sin(2 pi frequency t)``; a callable
        is returned as it is.
    amplitude : float
        N m.
    frequency : float
        Hz.
    """
    if callable(torque):
        return torque
    if torque == 'constant':
        value = float(amplitude)
        return lambda t, q, qd: value
    if torque == 'sine':
        amplitude, omega = float(amplitude), 2.0 * math.pi * float(frequency)
        return lambda t, q, qd: amplitude * math.sin(omega * t)
    raise ValueError(f"torque must be 'constant', 'sine' or a callable (got {torque!r})")


def simulate(dynamics, crank_angle, crank_velocity, dt, steps, torque='constant', amplitude=0.0,
             frequency=0.0, record_every=1, engine='auto', input_mode=CONTINUOUS):
    """Fixed-step RK4 from (crank_angle rad, crank_velocity rad/s) for ``steps`` steps of ``dt``
    seconds.

    Parameters
    ----------
    torque : {'constant', 'sine'} or callable
        Crank torque (N m): ``amplitude`` [* sin(2 pi ``frequency`` t)], or a callable
        ``torque(t, q, qd)`` (Python engine only).
    amplitude : float
        N m.
    frequency : float
        Hz.
    record_every : int
        Keep every n-th state (the last one always).
    engine : {'auto', 'numba', 'python'}
        ``auto``: numba from :data:`AUTO_NUMBA_STEPS` steps on (not for a callable torque).
    input_mode : {'continuous', 'zero_order_hold'}
        ``continuous``: the torque is evaluated at every RK4 stage (fourth order for a smooth
        input); ``zero_order_hold``: held at its value at the start of each step, as a drive
        holds its command (first order for a time-varying input).

    Returns
    -------
    dict
        Arrays 't' (s), 'q' (rad), 'qd' (rad/s), 'qdd' (rad/s^2), 'torque' (N m, at each
        recorded time), 'energy' (J), 'board_angle_deg'; 'q_min', 'q_max' (rad, over every
        step), 'steps', 'engine', 'input_mode', 'seconds' (wall time of the integration,
        compile time excluded).

    Raises
    ------
    ValueError
        Bad arguments, or a non-finite state (the message gives the time it happened).
    """
    if not (callable(torque) or torque in ('constant', 'sine')):
        raise ValueError(f"torque must be 'constant', 'sine' or a callable (got {torque!r})")
    if input_mode not in INPUT_MODES:
        raise ValueError(f'input_mode must be one of {", ".join(INPUT_MODES)} (got {input_mode!r})')
    if not (dt > 0 and math.isfinite(dt) and steps >= 1 and record_every >= 1):
        raise ValueError('need a finite dt > 0, steps >= 1 and record_every >= 1')
    for name, value in (('crank_angle', crank_angle), ('crank_velocity', crank_velocity),
                        ('amplitude', amplitude), ('frequency', frequency)):
        if not math.isfinite(value):
            raise ValueError(f'{name} must be finite (got {value!r})')
    if engine == 'auto':
        engine = 'numba' if steps >= AUTO_NUMBA_STEPS and not callable(torque) else 'python'
    if engine == 'numba' and callable(torque):
        raise ValueError('the numba engine takes the constant and sine profiles only; use '
                         "engine='python' for a callable torque")
    rows = steps // record_every + 2
    out = np.empty((rows, 6))
    held = input_mode == ZERO_ORDER_HOLD
    start = (float(crank_angle), float(crank_velocity), float(dt), int(steps))
    if engine == 'numba':
        run = _compiled_kernel()
        began = time.perf_counter()
        used, q_min, q_max = run(*start, torque == 'sine', held, float(amplitude),
                                 float(frequency), int(record_every), dynamics.parameters, out)
    elif engine == 'python':
        torque_of = profile(torque, amplitude, frequency)
        began = time.perf_counter()
        used, q_min, q_max = _python_run(dynamics, *start, torque_of, held, int(record_every),
                                         out)
    else:
        raise ValueError(f"engine must be 'auto', 'numba' or 'python' (got {engine!r})")
    seconds = time.perf_counter() - began
    out = out[:used]
    if not np.all(np.isfinite(out)):
        bad = int(np.argmax(~np.all(np.isfinite(out), axis=1)))
        raise ValueError(f'simulation diverged (non-finite crank state at t = {out[bad, 0]:.6g} s)'
                         f'; the input or the model is outside the integrator\'s reach at dt = '
                         f'{dt:g} s')
    neutral = dynamics.linkage.neutral_rocker_angle
    board = np.degrees(dynamics.linkage.cycle(out[:, 1])['rocker_angle'] - neutral)
    return {'t': out[:, 0], 'q': out[:, 1], 'qd': out[:, 2], 'qdd': out[:, 3],
            'torque': out[:, 4], 'energy': out[:, 5], 'board_angle_deg': board,
            'q_min': float(q_min), 'q_max': float(q_max), 'steps': int(steps), 'engine': engine,
            'input_mode': input_mode, 'seconds': seconds}


def simulate_reference(dynamics, crank_angle, crank_velocity, duration, torque=0.0,
                       rtol=1e-11, atol=1e-12, amplitude=0.0, frequency=0.0):
    """Adaptive high-order reference (scipy ``solve_ivp`` DOP853) for checking the fixed-step
    RK4.

    Parameters
    ----------
    torque : float, {'constant', 'sine'} or callable
        A number is a constant crank torque (N m); otherwise as :func:`profile` (with
        ``amplitude`` N m and ``frequency`` Hz), evaluated wherever the integrator needs it.
    duration : float
        s.
    rtol, atol : float
        Tolerances of DOP853.

    Returns
    -------
    scipy OdeResult
        With dense output ``sol(t)`` -> (q rad, qd rad/s).
    """
    from scipy.integrate import solve_ivp

    if isinstance(torque, (int, float)):
        torque_of = profile('constant', torque)
    else:
        torque_of = profile(torque, amplitude, frequency)

    def rhs(t, state):
        q, w = state
        return (w, dynamics.forward_acceleration(q, w, torque_of(t, q, w)))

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
