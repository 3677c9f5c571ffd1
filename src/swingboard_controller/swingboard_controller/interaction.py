"""Patient interaction torque and sustained-resistance detection (the trigger of a load reversal).

The interaction torque is what the drive applies beyond what the model needs for the measured
motion::

    interaction = applied_torque - model.inverse_dynamics(q, qd, qdd).total     (N*m at the crank)

where ``applied_torque`` is the drive's measured torque (or the commanded one, when the drive's
torque measurement is not trusted) and (q, qd, qdd) the measured crank state. A patient who
resists (spasm, cramp) makes the drive push harder than the model: the interaction torque grows.
It is low-passed (the measured acceleration is noisy), and when its magnitude stays at or above
``threshold`` for ``hold_time`` the detector asks once for a load reversal. It re-arms only after
the magnitude fell below ``release_fraction * threshold`` and ``cooldown`` has passed since the
last request, so one spasm gives one request.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple


@dataclass(frozen=True)
class InteractionSettings:
    """Detection settings.

    Attributes
    ----------
    threshold : float
        N*m at the crank, magnitude of the filtered interaction torque that counts as resistance.
    hold_time : float
        s, how long it must stay at or above the threshold before a reversal is requested.
    filter_time : float
        s, time constant of the first-order low-pass on the interaction torque (0 = none).
    release_fraction : float
        Re-arm once the magnitude is below this fraction of the threshold (hysteresis), in (0, 1].
    cooldown : float
        s, shortest time between two requests.
    max_gap : float
        s, a longer gap between samples restarts the hold timer (unobserved time never counts).
    """

    threshold: float = 8.0
    hold_time: float = 0.3
    filter_time: float = 0.02
    release_fraction: float = 0.5
    cooldown: float = 5.0
    max_gap: float = 0.05

    def validate(self) -> None:
        """Raise ValueError naming the first setting out of its range."""
        for name in ("threshold", "max_gap"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        for name in ("hold_time", "filter_time", "cooldown"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if not 0.0 < self.release_fraction <= 1.0:
            raise ValueError(f"release_fraction must be in (0, 1], got {self.release_fraction}")


class InteractionStatus(NamedTuple):
    """One sample's verdict.

    Attributes
    ----------
    interaction_torque : float
        N*m, applied minus model torque of this sample.
    filtered_torque : float
        N*m, its low-passed value (what the threshold applies to).
    above_threshold_for : float
        s, how long the filtered magnitude has been at or above the threshold (0 if not).
    reversal_requested : bool
        True on the one sample where a load reversal must be requested.
    reason : str
        Why, with the measured values (only when ``reversal_requested``).
    """

    interaction_torque: float
    filtered_torque: float
    above_threshold_for: float
    reversal_requested: bool = False
    reason: str = ""


class InteractionDetector:
    """Filters the interaction torque and decides when a load reversal is due (see the module docstring)."""

    def __init__(self, settings: InteractionSettings):
        settings.validate()
        self.settings = settings
        self.reset()

    def set_settings(self, settings: InteractionSettings) -> None:
        """New settings (ValueError and no change if invalid); the detection state is kept."""
        settings.validate()
        self.settings = settings

    def reset(self) -> None:
        """Forget the filter and timers (e.g. after torque was off)."""
        self._filtered: float | None = None
        self._last_stamp: float | None = None
        self._above_since: float | None = None
        self._armed = True
        self._last_request = -math.inf

    @property
    def active(self) -> bool:
        """True while the filtered interaction torque is at or above the threshold."""
        return self._above_since is not None

    def update(self, stamp: float, applied_torque: float, model_torque: float) -> InteractionStatus:
        """Add one sample.

        Parameters
        ----------
        stamp : float
            s, when it was measured (monotonic within a run).
        applied_torque : float
            N*m at the crank, measured (or commanded) drive torque.
        model_torque : float
            N*m at the crank, the model's torque for the measured motion.
        """
        settings = self.settings
        interaction = applied_torque - model_torque
        if not math.isfinite(interaction):
            self._above_since = None
            return InteractionStatus(interaction, self._filtered or 0.0, 0.0)
        gap = None if self._last_stamp is None else stamp - self._last_stamp
        if gap is None or gap > settings.max_gap or self._filtered is None:
            self._filtered = interaction
            self._above_since = None
        elif gap > 0.0:
            alpha = gap / (settings.filter_time + gap) if settings.filter_time > 0.0 else 1.0
            self._filtered += alpha * (interaction - self._filtered)
        self._last_stamp = stamp if self._last_stamp is None else max(stamp, self._last_stamp)

        magnitude = abs(self._filtered)
        if magnitude < settings.release_fraction * settings.threshold:
            self._armed = True
        if magnitude >= settings.threshold:
            if self._above_since is None:
                self._above_since = stamp
        else:
            self._above_since = None
        duration = 0.0 if self._above_since is None else stamp - self._above_since
        due = (self._above_since is not None and duration >= settings.hold_time and self._armed
               and stamp - self._last_request >= settings.cooldown)
        if not due:
            return InteractionStatus(interaction, self._filtered, duration)
        self._armed = False
        self._last_request = stamp
        reason = (f"patient resistance: interaction torque {self._filtered:+.1f} N*m beyond "
                  f"+-{settings.threshold:.1f} N*m for {duration:.2f} s")
        return InteractionStatus(interaction, self._filtered, duration, True, reason)
