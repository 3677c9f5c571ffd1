"""Crank torque control law: computed-torque feed-forward plus PID, with the safeguards a patient bed needs.

Conventions (SI, swingboard_dynamics' sign conventions): angles in rad at the crank, torque in
N*m at the crank (after the reducer), positive torque drives the crank counter-clockwise. Errors
are ``reference - measured``.

The torque each cycle::

    feedforward = model.inverse_dynamics(q_ref, qd_ref, qdd_ref).total
    feedback    = Kp * e + I + Kd * lowpass(e_dot)        e = q_ref - q, e_dot = qd_ref - qd
    I          += Ki * e * dt      (only while not pushing further into a saturation)
    torque      = rate_limit(clip(w_ff * feedforward + w_fb * feedback, +-torque_limit))

* The derivative acts on the velocity error (measured velocity, no numerical differentiation),
  low-passed with a first-order filter; the filter and the integral use the measured time step,
  bounded by ``max_time_step`` so a missed cycle or a late state never produces a kick.
* The integral is kept in torque units, so a change of Ki never rescales its history; it is
  bounded by ``integral_limit`` and frozen while the output is clipped in the error's direction
  (conditional integration anti-windup).
* Bumpless transfer: gains and the mode weights ``w_ff``/``w_fb`` move to new values linearly
  over ``transition_time``; on enable the command starts at the torque being applied (0 with the
  brake holding) and joins the law's output over the same time. The torque-rate limit bounds the
  step of the command in any case.
* A board state older than ``max_state_age`` gives zero torque with the reason, and the law
  disables itself: the next fresh state starts a new bumpless enable.

The model is passed in (any object with ``inverse_dynamics(q, qd, qdd)`` returning a breakdown
with ``.total``, normally :class:`swingboard_dynamics.LinkageDynamics`); nothing here re-derives
the physics.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

MODES = ("ff_pid", "pid_only", "ff_only")
_MODE_WEIGHTS = {"ff_pid": (1.0, 1.0), "pid_only": (0.0, 1.0), "ff_only": (1.0, 0.0)}


@dataclass(frozen=True)
class PidGains:
    """PID gains at the crank.

    Attributes
    ----------
    proportional : float
        N*m/rad on the crank angle error.
    integral : float
        N*m/(rad*s) on the integrated crank angle error.
    derivative : float
        N*m*s/rad on the (filtered) crank velocity error.
    """

    proportional: float
    integral: float
    derivative: float

    def validate(self) -> None:
        """Raise ValueError naming the first gain that is negative or not finite."""
        for name in ("proportional", "integral", "derivative"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{name} gain must be finite and >= 0, got {value}")


@dataclass(frozen=True)
class ControlSettings:
    """Limits and timing of the law.

    Attributes
    ----------
    torque_limit : float
        N*m at the crank, |command| bound (motor peak torque through the reducer, or less).
    torque_rate_limit : float
        N*m/s at the crank, bound of the command's rate of change.
    integral_limit : float
        N*m, bound of the integral part.
    derivative_filter_time : float
        s, time constant of the first-order low-pass on the velocity error (0 = unfiltered).
    max_time_step : float
        s, longest time step the integral, filter, rate limit and transitions advance by; a
        longer gap between states (missed cycles) counts as this much.
    max_state_age : float
        s, a board state older than this gives zero torque.
    transition_time : float
        s, duration of the bumpless blend on enable and on gain or mode changes (0 = at once).
    """

    torque_limit: float
    torque_rate_limit: float
    integral_limit: float
    derivative_filter_time: float = 0.002
    max_time_step: float = 0.002
    max_state_age: float = 0.02
    transition_time: float = 0.2

    def validate(self) -> None:
        """Raise ValueError naming the first setting out of its range."""
        positive = ("torque_limit", "torque_rate_limit", "max_time_step", "max_state_age")
        for name in positive:
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        for name in ("integral_limit", "derivative_filter_time", "transition_time"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{name} must be finite and >= 0, got {value}")


class Reference(NamedTuple):
    """Reference crank motion: angle (rad, unwrapped), velocity (rad/s), acceleration (rad/s^2)."""

    crank_angle: float
    crank_velocity: float
    crank_acceleration: float


class MeasuredState(NamedTuple):
    """Measured crank state.

    Attributes
    ----------
    stamp : float
        s, when it was measured (same clock as the ``now`` given to :meth:`ControlLaw.update`).
    crank_angle : float
        rad, unwrapped.
    crank_velocity : float
        rad/s.
    applied_torque : float
        N*m, torque the drive applies now (start of a bumpless enable; 0 with the brake holding).
    """

    stamp: float
    crank_angle: float
    crank_velocity: float
    applied_torque: float = 0.0


class ControlOutput(NamedTuple):
    """One cycle's command and its parts, N*m at the crank; errors in rad and rad/s."""

    torque: float
    feedforward_torque: float
    feedback_torque: float
    proportional_torque: float
    integral_torque: float
    derivative_torque: float
    crank_angle_error: float
    crank_velocity_error: float
    saturated: bool
    breakdown: Any = None            # the model's breakdown at the reference, None when not computed
    zero_torque_reason: str = ""     # empty while torque is given

    @property
    def torque_given(self) -> bool:
        return not self.zero_torque_reason


def _zero_output(reason: str, crank_angle_error: float = 0.0,
                 crank_velocity_error: float = 0.0) -> ControlOutput:
    return ControlOutput(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, crank_angle_error, crank_velocity_error,
                         False, None, reason)


class _Ramp:
    """A value moving linearly from ``start`` to ``target`` over a duration, advanced by time steps."""

    def __init__(self, value: float):
        self.start = self.target = self.value = value
        self._progress = 1.0

    def set(self, target: float, duration: float) -> None:
        self.start, self.target = self.value, target
        self._progress = 0.0 if duration > 0.0 else 1.0
        if self._progress >= 1.0:
            self.value = target

    def jump(self, value: float) -> None:
        self.start = self.target = self.value = value
        self._progress = 1.0

    def advance(self, dt: float, duration: float) -> float:
        if self._progress < 1.0:  # (a finished ramp costs one comparison: this runs at 1 kHz)
            self._progress = min(1.0, self._progress + dt / duration) if duration > 0.0 else 1.0
            self.value = self.start + (self.target - self.start) * self._progress
        return self.value


class ControlLaw:
    """Feed-forward + PID crank torque law (see the module docstring).

    Parameters
    ----------
    model : object
        Inverse-dynamics model with ``inverse_dynamics(q, qd, qdd) -> breakdown`` (``.total`` in
        N*m), e.g. :class:`swingboard_dynamics.LinkageDynamics` with the patient load.
    gains : PidGains
    settings : ControlSettings
    mode : str
        One of :data:`MODES`.
    """

    def __init__(self, model, gains: PidGains, settings: ControlSettings, mode: str = "ff_pid"):
        gains.validate()
        settings.validate()
        self._check_mode(mode)
        self.model = model
        self.settings = settings
        self._mode = mode
        self._kp, self._ki, self._kd = _Ramp(gains.proportional), _Ramp(gains.integral), _Ramp(gains.derivative)
        ff_weight, fb_weight = _MODE_WEIGHTS[mode]
        self._ff_weight, self._fb_weight = _Ramp(ff_weight), _Ramp(fb_weight)
        self._gains = gains
        self._enabled = False
        self._enable_blend = _Ramp(1.0)
        self._enable_from = 0.0
        self._integral = 0.0
        self._velocity_error_filtered = 0.0
        self._last_stamp: float | None = None
        self._last_torque = 0.0

    # ----- configuration (all bumpless) -----
    @property
    def gains(self) -> PidGains:
        """The gains last set (the ones in effect once a transition has finished)."""
        return self._gains

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def enabled(self) -> bool:
        return self._enabled

    @property
    def integral_torque(self) -> float:
        return self._integral

    @staticmethod
    def _check_mode(mode: str) -> None:
        if mode not in MODES:
            raise ValueError(f"mode {mode!r} is not one of {', '.join(MODES)}")

    def set_gains(self, gains: PidGains) -> None:
        """New gains, reached linearly over ``transition_time`` (ValueError and no change if invalid)."""
        gains.validate()
        duration = self.settings.transition_time if self._enabled else 0.0
        for ramp, value in ((self._kp, gains.proportional), (self._ki, gains.integral),
                            (self._kd, gains.derivative)):
            ramp.set(value, duration)
        self._gains = gains

    def set_mode(self, mode: str) -> None:
        """Switch among :data:`MODES`, blending the feed-forward and feedback weights bumplessly."""
        self._check_mode(mode)
        duration = self.settings.transition_time if self._enabled else 0.0
        ff_weight, fb_weight = _MODE_WEIGHTS[mode]
        self._ff_weight.set(ff_weight, duration)
        self._fb_weight.set(fb_weight, duration)
        self._mode = mode

    def set_settings(self, settings: ControlSettings) -> None:
        """New limits/timing (ValueError and no change if invalid); the integral is re-bounded."""
        settings.validate()
        self.settings = settings
        self._integral = max(-settings.integral_limit, min(settings.integral_limit, self._integral))

    def set_model(self, model) -> None:
        """Replace the inverse-dynamics model (e.g. another patient load)."""
        self.model = model

    # ----- cycle -----
    def inhibit(self, reason: str) -> ControlOutput:
        """Zero torque for ``reason`` (safety not OK, no setpoint...); the next update re-enables bumplessly."""
        self._disable()
        return _zero_output(reason)

    def standby(self, holding_torque: float) -> ControlOutput:
        """The drive is not enabled yet: command ``holding_torque`` (N*m) as pure feed-forward.

        Nothing is applied while the drive is disabled, but the first cycle after the brake
        releases then already carries the board; the next update enables bumplessly from it.
        """
        self._disable()
        return ControlOutput(holding_torque, holding_torque, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)

    def _disable(self) -> None:
        self._enabled = False
        self._last_torque = 0.0
        self._last_stamp = None

    def _enable(self, state: MeasuredState, velocity_error: float) -> None:
        self._enabled = True
        self._integral = 0.0
        self._velocity_error_filtered = velocity_error
        self._enable_from = state.applied_torque
        self._last_torque = state.applied_torque
        self._enable_blend.jump(0.0)
        self._enable_blend.set(1.0, self.settings.transition_time)
        self._last_stamp = state.stamp
        for ramp in (self._kp, self._ki, self._kd, self._ff_weight, self._fb_weight):
            ramp.jump(ramp.target)

    def update(self, reference: Reference, state: MeasuredState, now: float) -> ControlOutput:
        """Compute this cycle's command.

        Parameters
        ----------
        reference : Reference
        state : MeasuredState
        now : float
            s, current time on the clock of ``state.stamp``.

        Returns
        -------
        ControlOutput
            Zero torque with ``zero_torque_reason`` when the state is too old or not finite.
        """
        settings = self.settings
        angle_error = reference.crank_angle - state.crank_angle
        velocity_error = reference.crank_velocity - state.crank_velocity
        age = now - state.stamp
        if age > settings.max_state_age:
            self._disable()
            return _zero_output(f"board state stale: age {age * 1e3:.1f} ms > "
                                f"{settings.max_state_age * 1e3:.1f} ms", angle_error, velocity_error)
        if not (math.isfinite(angle_error) and math.isfinite(velocity_error)
                and math.isfinite(reference.crank_acceleration) and math.isfinite(state.applied_torque)):
            self._disable()
            return _zero_output("reference or board state not finite")
        if not self._enabled:
            self._enable(state, velocity_error)
        # Measured step, never negative (repeated or out-of-order state), never above max_time_step.
        dt = min(max(state.stamp - self._last_stamp, 0.0), settings.max_time_step)
        self._last_stamp = max(self._last_stamp, state.stamp)

        duration = settings.transition_time
        kp = self._kp.advance(dt, duration)
        ki = self._ki.advance(dt, duration)
        kd = self._kd.advance(dt, duration)
        ff_weight = self._ff_weight.advance(dt, duration)
        fb_weight = self._fb_weight.advance(dt, duration)
        enable_blend = self._enable_blend.advance(dt, duration)

        breakdown = self.model.inverse_dynamics(reference.crank_angle, reference.crank_velocity,
                                                reference.crank_acceleration)
        feedforward = ff_weight * breakdown.total
        if settings.derivative_filter_time > 0.0:
            self._velocity_error_filtered += (dt / (settings.derivative_filter_time + dt)
                                              * (velocity_error - self._velocity_error_filtered))
        else:
            self._velocity_error_filtered = velocity_error
        if fb_weight == 0.0:
            self._integral = 0.0   # feedback off: no stale integral when it comes back
        proportional = fb_weight * kp * angle_error
        derivative = fb_weight * kd * self._velocity_error_filtered
        integral_candidate = max(-settings.integral_limit, min(
            settings.integral_limit, self._integral + ki * angle_error * dt))

        law = feedforward + proportional + derivative + fb_weight * integral_candidate
        desired = self._enable_from + enable_blend * (law - self._enable_from)
        torque = max(-settings.torque_limit, min(settings.torque_limit, desired))
        max_step = settings.torque_rate_limit * dt
        torque = max(self._last_torque - max_step, min(self._last_torque + max_step, torque))
        saturated = abs(torque - desired) > 1e-12
        # Conditional integration: keep the new integral unless it pushes into the clipped side.
        winding_up = saturated and (desired - torque) * angle_error > 0.0
        if not winding_up:
            self._integral = integral_candidate
        integral = fb_weight * self._integral
        self._last_torque = torque
        return ControlOutput(torque, feedforward, proportional + integral + derivative,
                             proportional, integral, derivative, angle_error, velocity_error,
                             saturated, breakdown, "")
