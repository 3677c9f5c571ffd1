"""Lockstep of the simulated bed: simulated time advances one host control period only when the
answers of the last step have arrived, or after a wall-clock stall limit without them.

Plain Python (no rclpy): the driver node feeds :class:`StepInputs` from its subscriptions and
:class:`LockstepRunner` (``cyclic.py``) waits on it. Times of the simulation are integer
nanoseconds of simulated time; the stall limit and the pacing are wall-clock seconds.

The rule (docs/architecture.md, "Clock and lockstep"):

* Step k publishes BoardState and ``/clock`` at ``t_k``. The participants answer it: the
  trajectory generator with the setpoint stamped ``t_k``, the safety monitor with the status
  stamped ``t_k``, the controller with the TorqueCommand stamped ``t_k`` (computed from that
  board state, setpoint and status).
* The driver runs the N drive cycles from ``t_k`` to ``t_k+1`` only when every participant that is
  *in step* has answered ``t_k`` (an answer is a message of its topic stamped ``>= t_k``).
* A participant that has not answered within ``stall_limit`` wall-clock seconds is *out of step*:
  the simulation advances without it (its last message keeps ageing in simulated time, so the
  bed's own watchdogs trip exactly as on the bed) and no longer waits for it, until it answers a
  step again.
"""
from __future__ import annotations

import threading
import time


class StepInputs:
    """The newest stamp per lockstep input topic, and which topics the lockstep waits for."""

    def __init__(self, topics):
        self.topics = tuple(topics)
        self._condition = threading.Condition()
        self._stamp = {topic: -1 for topic in self.topics}
        self._out: set[str] = set()
        self._step_ns = 0

    def note(self, topic: str, stamp_ns: int) -> None:
        """A message of ``topic`` stamped ``stamp_ns`` arrived (any thread)."""
        with self._condition:
            if stamp_ns > self._stamp[topic]:
                self._stamp[topic] = stamp_ns
            if topic in self._out and stamp_ns >= self._step_ns:
                self._out.discard(topic)                 # answered the present step: in step again
            self._condition.notify_all()

    def leave_out(self, topics) -> None:
        """Topics the lockstep does not wait for until they answer a step (absent participants)."""
        with self._condition:
            self._out.update(topics)
            self._condition.notify_all()

    def missing(self, step_ns: int) -> list[str]:
        with self._condition:
            return self._missing(step_ns)

    def _missing(self, step_ns: int) -> list[str]:
        return [t for t in self.topics if t not in self._out and self._stamp[t] < step_ns]

    def wait(self, step_ns: int, stall_limit: float, stop: threading.Event | None = None) -> list[str]:
        """Wait until every topic in step has answered ``step_ns``, at most ``stall_limit`` s.

        Returns the topics that did not answer in time; they are out of step from now on.
        """
        deadline = time.monotonic() + stall_limit
        with self._condition:
            self._step_ns = step_ns
            while True:
                missing = self._missing(step_ns)
                if not missing or (stop is not None and stop.is_set()):
                    return []
                left = deadline - time.monotonic()
                if left <= 0.0:
                    self._out.update(missing)
                    return missing
                self._condition.wait(min(left, 0.05))

    def wake(self) -> None:
        with self._condition:
            self._condition.notify_all()


class Pacer:
    """Holds the simulation to ``realtime_factor`` x wall-clock speed (0 = as fast as possible)
    and measures the factor achieved. Never bursts: after falling behind by more than
    ``max_lag`` s it continues from the present instead of catching up."""

    def __init__(self, realtime_factor: float, max_lag: float = 0.1, window: float = 2.0):
        self.realtime_factor = realtime_factor
        self.max_lag = max_lag
        self.window = window
        self._origin: tuple[float, int] | None = None     # (wall s, sim ns)
        self._samples: list[tuple[float, int]] = []
        self._first: tuple[float, int] | None = None

    def wait_until(self, sim_ns: int, stop: threading.Event | None = None) -> None:
        now = time.monotonic()
        if self._origin is None:
            self._origin = (now, sim_ns)
        if self.realtime_factor > 0.0:
            wall0, sim0 = self._origin
            due = wall0 + (sim_ns - sim0) * 1e-9 / self.realtime_factor
            if due > now:
                if stop is not None:
                    stop.wait(due - now)
                else:
                    time.sleep(due - now)
            elif now - due > self.max_lag:
                self._origin = (now, sim_ns)

    def record(self, sim_ns: int) -> None:
        """The simulation reached ``sim_ns`` now."""
        now = time.monotonic()
        if self._first is None:
            self._first = (now, sim_ns)
        self._samples.append((now, sim_ns))
        while len(self._samples) > 2 and now - self._samples[0][0] > self.window:
            self._samples.pop(0)

    @staticmethod
    def _factor(a, b) -> float:
        wall = b[0] - a[0]
        return (b[1] - a[1]) * 1e-9 / wall if wall > 0 else 0.0

    def achieved(self) -> float:
        """Simulated seconds per wall-clock second over the last ``window`` s."""
        return self._factor(self._samples[0], self._samples[-1]) if len(self._samples) > 1 else 0.0

    def achieved_overall(self) -> float:
        return self._factor(self._first, self._samples[-1]) if self._first and self._samples else 0.0
