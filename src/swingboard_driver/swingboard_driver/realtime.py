"""Real-time scheduling of the driver's threads (SCHED_FIFO), the usual practice for a 1 kHz
fieldbus loop: on a loaded host a normal thread can wait tens of ms for a CPU."""
from __future__ import annotations

import logging
import os
import threading

logger = logging.getLogger(__name__)
_local = threading.local()


def make_current_thread_realtime(priority: int) -> str | None:
    """Put the calling thread under SCHED_FIFO at ``priority`` (1-99; 0 = leave it alone).

    Returns None on success (or when 0), else why it was not possible (the thread keeps running
    with normal scheduling). Idempotent per thread.
    """
    if priority <= 0 or getattr(_local, "done", False):
        return None
    _local.done = True
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as error:
        message = f"SCHED_FIFO priority {priority} refused ({error}); running with normal scheduling"
        logger.warning(message)
        return message
    return None
