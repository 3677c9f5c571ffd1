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

from .realtime import make_current_thread_realtime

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


class CyclicRunner:
    """Runs ``step(now)`` every ``period`` s in its own thread until :meth:`stop`."""

    def __init__(self, step: Callable[[float], None], period: float, name: str = "driver-cycle",
                 realtime_priority: int = 0, realtime_cpu: int = -1):
        self.step = step
        self.realtime_priority = realtime_priority
        self.realtime_cpu = realtime_cpu
        self.realtime_error: str | None = None
        self.period = period
        self.name = name
        self.stats = CycleStats(period)
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self):
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _run(self):
        self.realtime_error = make_current_thread_realtime(self.realtime_priority, self.realtime_cpu)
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
