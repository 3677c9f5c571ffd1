"""The cyclic thread: one master cycle per period on a monotonic grid, with timing statistics.

Missed periods are skipped (never burst to catch up), like rcl timers. A cycle is "on time" when
it starts less than half a period after its scheduled time.
"""
from __future__ import annotations

import collections
import logging
import threading
import time
from typing import Callable

import numpy as np

from .realtime import THREAD_CYCLE, THREAD_LOCKSTEP, make_current_thread_realtime

logger = logging.getLogger(__name__)


class CycleStats:
    """Rolling cycle timing: work duration and start lateness of the last ``window`` cycles."""

    def __init__(self, period: float, window: int = 2000):
        self.period = period
        self.work = collections.deque(maxlen=window)
        self.lateness = collections.deque(maxlen=window)
        self.cycles = 0
        self.on_time = 0
        self.skipped = 0

    def record(self, lateness: float, work: float):
        self.cycles += 1
        self.on_time += lateness < self.period / 2
        self.lateness.append(lateness)
        self.work.append(work)

    def summary(self) -> dict:
        work = np.array(self.work) if self.work else np.zeros(1)
        late = np.array(self.lateness) if self.lateness else np.zeros(1)
        return dict(cycles=self.cycles, skipped=self.skipped,
                    on_time_fraction=self.on_time / self.cycles if self.cycles else 0.0,
                    work_p50=float(np.percentile(work, 50)), work_p99=float(np.percentile(work, 99)),
                    lateness_p50=float(np.percentile(late, 50)), lateness_p99=float(np.percentile(late, 99)),
                    lateness_max=float(late.max()))


class _ThreadRunner:
    """A loop in its own daemon thread (``_run``, which watches ``_stop``): start, stop, running."""

    def __init__(self, name: str, realtime_priority: int, realtime_cpu: int):
        self.name = name
        self.realtime_priority, self.realtime_cpu = realtime_priority, realtime_cpu
        self.realtime_error: str | None = None
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self):
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0):
        self._stop.set()
        self._wake()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _wake(self):
        """Wake the loop from whatever it waits on besides ``_stop`` (nothing here)."""

    def _run(self):
        raise NotImplementedError


class CyclicRunner(_ThreadRunner):
    """Runs ``step(now)`` every ``period`` s in its own thread until :meth:`stop`."""

    def __init__(self, step: Callable[[float], None], period: float, name: str = THREAD_CYCLE,
                 realtime_priority: int = 0, realtime_cpu: int = -1):
        super().__init__(name, realtime_priority, realtime_cpu)
        self.step = step
        self.period = period
        self.stats = CycleStats(period)

    def _run(self):
        self.realtime_error = make_current_thread_realtime(self.realtime_priority, self.realtime_cpu, self.name)
        scheduled = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if scheduled > now:
                time.sleep(scheduled - now)
                now = time.monotonic()
            try:
                self.step(now)
            except BaseException as error:   # the loop must not die silently: the drive would fault
                logger.exception("driver cycle failed")
                self.error = error
                return
            self.stats.record(now - scheduled, time.monotonic() - now)
            scheduled += self.period
            behind = time.monotonic() - scheduled
            if behind > self.period:
                missed = int(behind // self.period)
                self.stats.skipped += missed
                scheduled += missed * self.period


class LockstepRunner(_ThreadRunner):
    """The simulated bed's cycle in lockstep on simulated time (integer ns), in its own thread.

    ``ready()`` tells whether every participant is on the graph; until it is (at most
    ``startup_timeout`` wall-clock s) simulated time stays at zero. Then ``first(0)`` publishes the
    state at t = 0 and each step waits for the answers (:class:`~swingboard_driver.lockstep.StepInputs`,
    at most ``stall_limit`` s), paces to ``realtime_factor`` and calls ``advance(t_k, t_k+1)``, which
    runs the drive cycles of the step and publishes the state at t_k+1. ``on_missing(topics, t_k)``
    is told which participants the step went on without.
    """

    def __init__(self, first: Callable[[int], None], advance: Callable[[int, int], None], period_ns: int,
                 inputs, stall_limit: float, realtime_factor: float, ready: Callable[[], bool],
                 startup_timeout: float, on_missing: Callable[[list, int], None] | None = None,
                 settle: float = 0.3, name: str = THREAD_LOCKSTEP, realtime_priority: int = 0,
                 realtime_cpu: int = -1, start_ns: int | None = None):
        from .lockstep import Pacer

        super().__init__(name, realtime_priority, realtime_cpu)
        self.first, self.advance, self.period_ns = first, advance, period_ns
        self.inputs, self.stall_limit = inputs, stall_limit
        self.ready, self.startup_timeout, self.settle = ready, startup_timeout, settle
        self.on_missing = on_missing
        self.pacer = Pacer(realtime_factor)
        self.stats = CycleStats(period_ns * 1e-9)
        self.stalls = 0                      # steps that went on without a participant
        self.start_ns = start_ns             # None: wait for the participants, start at t = 0
        self.sim_ns = start_ns or 0
        self.stepping = threading.Event()    # set once the first state is published

    def _wake(self):
        self.inputs.wake()                   # a step waiting for its answers

    def summary(self) -> dict:
        summary = self.stats.summary()
        summary.update(realtime_factor=self.pacer.achieved(), realtime_factor_overall=self.pacer.achieved_overall(),
                       stalls=self.stalls, sim_time=self.sim_ns * 1e-9)
        return summary

    def _run(self):
        self.realtime_error = make_current_thread_realtime(self.realtime_priority, self.realtime_cpu, self.name)
        if self.start_ns is None:
            deadline = time.monotonic() + self.startup_timeout
            while not self._stop.is_set() and not self.ready() and time.monotonic() < deadline:
                self._stop.wait(0.05)
            if self._stop.wait(self.settle):        # discovery settles on the readers' side too
                return
        try:
            t_ns = self.sim_ns
            self.first(t_ns)
            self.pacer.record(t_ns)
            self.stepping.set()
            while not self._stop.is_set():
                missing = self.inputs.wait(t_ns, self.stall_limit, self._stop)
                if self._stop.is_set():
                    return
                if missing:
                    self.stalls += 1
                    if self.on_missing is not None:
                        self.on_missing(missing, t_ns)
                next_ns = t_ns + self.period_ns
                self.pacer.wait_until(next_ns, self._stop)
                started = time.monotonic()
                self.advance(t_ns, next_ns)
                self.stats.record(0.0, time.monotonic() - started)
                t_ns = self.sim_ns = next_ns
                self.pacer.record(t_ns)
        except BaseException as error:       # the loop must not die silently
            logger.exception("driver lockstep failed")
            self.error = error
