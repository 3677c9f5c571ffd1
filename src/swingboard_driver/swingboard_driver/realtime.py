"""Real-time scheduling of the driver's threads (SCHED_FIFO, optional CPU pinning), the usual
practice for a 1 kHz fieldbus loop: on a loaded host a normal thread can wait tens of ms for a CPU."""
from __future__ import annotations

import ctypes
import logging
import os
import threading

logger = logging.getLogger(__name__)
_local = threading.local()
_PR_SET_NAME = 15

# The OS names of the driver's threads (``/proc/<pid>/task/<tid>/comm``, ``top -H``, ``perf``): the
# host's (the master) and the emulated drive's (sim_can only: the drive's firmware on a real bed).
THREAD_CYCLE = "driver-cycle"
THREAD_LOCKSTEP = "driver-lockstep"
THREAD_MASTER_RX = "master-can-rx"
THREAD_DRIVE_RX = "emu-drive-rx"
THREAD_DRIVE_SUPERVISION = "emu-drive-sup"
EMULATED_DRIVE_THREADS = (THREAD_DRIVE_RX, THREAD_DRIVE_SUPERVISION)


def name_current_thread(name: str) -> None:
    """Give the calling thread its OS name (at most 15 bytes; Linux only, otherwise nothing)."""
    try:
        ctypes.CDLL(None).prctl(_PR_SET_NAME, name.encode()[:15], 0, 0, 0)
    except (OSError, AttributeError):
        pass


def make_current_thread_realtime(priority: int, cpu: int = -1, name: str = "") -> str | None:
    """Put the calling thread under SCHED_FIFO at ``priority`` (1-99; 0 = leave it alone) and,
    if ``cpu`` >= 0, pin it to that CPU; give it the OS thread ``name`` when one is given.

    Pinning the cyclic thread and the CAN receive threads (master and, in sim_can, the emulated
    drive) to one CPU makes them stall together when the host takes that CPU away, instead of the
    drive's thread stalling alone while the master counts missing TPDOs.

    Returns None on success (or when there is nothing to do), else why it was not possible (the
    thread keeps running with normal scheduling). Idempotent per thread.
    """
    if getattr(_local, "done", False):
        return None
    _local.done = True
    if name:
        name_current_thread(name)
    if priority <= 0 and cpu < 0:
        return None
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
