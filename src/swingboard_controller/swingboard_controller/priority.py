"""Raising the scheduling priority of the whole current process, as far as the system allows (no rclpy).

The safety monitor must not be starved into silence by the control nodes it watches. On Linux a
process may ask for the real-time policy ``SCHED_FIFO`` (it then runs before every normal
``SCHED_OTHER`` process, as the control nodes are) when it has ``CAP_SYS_NICE`` or an
``RLIMIT_RTPRIO`` that covers the priority; otherwise it may lower its nice value (a larger share
of the CPU than the nice-0 control nodes, not strict precedence) when it has ``CAP_SYS_NICE`` or an
``RLIMIT_NICE`` that covers it. :func:`raise_process_priority` tries them in that order and says
what was granted. Every thread that exists is changed (a policy is per thread on Linux); threads
created afterwards inherit their creator's policy.
"""
from __future__ import annotations

import dataclasses
import os


@dataclasses.dataclass(frozen=True)
class PriorityGrant:
    """What the system granted.

    Attributes
    ----------
    policy : str
        ``"SCHED_FIFO"`` or ``"SCHED_OTHER"``.
    priority : int
        The real-time priority (1-99) under SCHED_FIFO, else 0.
    nice : int
        The process's nice value afterwards.
    threads : int
        Number of threads changed.
    text : str
        One line for the log, naming what was asked, granted and refused.
    """

    policy: str
    priority: int
    nice: int
    threads: int
    text: str

    @property
    def above_normal(self) -> bool:
        """True when the process now runs ahead of (FIFO) or weighted above (nice < 0) nice-0 processes."""
        return self.policy == "SCHED_FIFO" or self.nice < 0


def _thread_ids() -> list[int]:
    try:
        return sorted(int(name) for name in os.listdir("/proc/self/task"))
    except OSError:
        return [0]          # no /proc: the calling thread only


def raise_process_priority(realtime_priority: int, nice: int) -> PriorityGrant:
    """Ask for SCHED_FIFO at ``realtime_priority``, else for ``nice``; report what was granted.

    Parameters
    ----------
    realtime_priority : int
        SCHED_FIFO priority, 1-99; 0 = do not ask for a real-time policy.
    nice : int
        Nice value to ask for when SCHED_FIFO is not asked for or refused, -20-0; 0 = none.

    Returns
    -------
    PriorityGrant
        The policy, priority and nice value the process has afterwards.
    """
    threads = _thread_ids()
    refused = []
    if realtime_priority > 0 and hasattr(os, "sched_setscheduler"):
        changed = 0
        try:
            for tid in threads:
                try:
                    os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(realtime_priority))
                    changed += 1
                except ProcessLookupError:      # a thread that ended meanwhile
                    pass
        except OSError as error:
            refused.append(f"SCHED_FIFO {realtime_priority} refused ({error.strerror})")
            for tid in threads[:changed]:       # all threads alike, or none
                try:
                    os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
                except OSError:
                    pass
        else:
            current = os.getpriority(os.PRIO_PROCESS, 0)
            return PriorityGrant("SCHED_FIFO", realtime_priority, current, changed,
                                 f"priority: SCHED_FIFO {realtime_priority} granted for {changed} threads "
                                 "(runs before every normal process, the control nodes included)")
    if nice < 0:
        applied, nice_refused = 0, False
        for tid in threads:
            try:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
                applied += 1
            except ProcessLookupError:
                pass
            except OSError as error:
                refused.append(f"nice {nice} refused ({error.strerror})")
                nice_refused = True
                break
        if applied and not nice_refused:
            text = "; ".join(refused + [f"nice {nice} granted for {applied} threads (a larger CPU share "
                                        "than the nice-0 control nodes, not strict precedence)"])
            return PriorityGrant("SCHED_OTHER", 0, nice, applied, "priority: " + text)
    current = os.getpriority(os.PRIO_PROCESS, 0)
    text = "; ".join(refused) or "nothing asked"
    return PriorityGrant("SCHED_OTHER", 0, current, 0,
                         f"priority: {text}; running at nice {current} like the control nodes")
