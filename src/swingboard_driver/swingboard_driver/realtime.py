"""Real-time scheduling of the driver's threads (SCHED_FIFO, optional CPU pinning), the usual
practice for a 1 kHz fieldbus loop: on a loaded host a normal thread can wait tens of ms for a CPU."""
from __future__ import annotations

import logging
import os
import threading

logger = logging.getLogger(__name__)
_local = threading.local()


def make_current_thread_realtime(priority: int, cpu: int = -1) -> str | None:
    """Put the calling thread under SCHED_FIFO at ``priority`` (1-99; 0 = leave it alone) and,
    if ``cpu`` >= 0, pin it to that CPU.

    Pinning the cyclic thread and the CAN receive threads (master and, in sim_can, the emulated
    drive) to one CPU makes them stall together when the host takes that CPU away, instead of the
    drive's thread stalling alone while the master counts missing TPDOs.

    Returns None on success (or when there is nothing to do), else why it was not possible (the
    thread keeps running with normal scheduling). Idempotent per thread.
    """
    if getattr(_local, "done", False) or (priority <= 0 and cpu < 0):
        return None
    _local.done = True
    problems = []
    if cpu >= 0:
        try:
            os.sched_setaffinity(0, {cpu})
        except (OSError, AttributeError) as error:
            problems.append(f"pinning to CPU {cpu} refused ({error})")
    if priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (OSError, AttributeError) as error:
            problems.append(f"SCHED_FIFO priority {priority} refused ({error})")
    if problems:
        message = "; ".join(problems) + "; running with normal scheduling"
        logger.warning(message)
        return message
    return None
