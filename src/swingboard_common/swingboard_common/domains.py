"""Reserving a ROS domain id so concurrent test runs and benchmarks on one machine never share one.

A domain is held by an exclusive ``flock`` on ``<TMPDIR>/swingboard-ros-domains/<id>.lock`` for
as long as the context is open; the lock goes away with the process, even on a crash.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
import pathlib

LOCK_DIR = pathlib.Path(os.environ.get("TMPDIR", "/tmp")) / "swingboard-ros-domains"


class DomainTaken(RuntimeError):
    """The ROS domain id is held by another swingboard process."""


def _try_lock(domain_id: int):
    """The open, exclusively locked lock file of ``domain_id``, or None when another process holds it."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    handle = open(LOCK_DIR / f"{domain_id}.lock", "w")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        return None
    return handle


@contextlib.contextmanager
def hold_domain_id(domain_id: int):
    """Hold exactly ``domain_id`` (a bed's own domain) while the context is open.

    Raises
    ------
    DomainTaken
        Another swingboard process (a bed, a test, a benchmark) holds it.
    """
    handle = _try_lock(domain_id)
    if handle is None:
        raise DomainTaken(f"ROS domain {domain_id} is in use by another swingboard process on this computer "
                          f"(lock {LOCK_DIR / f'{domain_id}.lock'})")
    try:
        yield domain_id
    finally:
        fcntl.flock(handle, fcntl.LOCK_UN)
        handle.close()


@contextlib.contextmanager
def reserve_domain_id(domain_ids: range, start: int = 0):
    """Yield a domain id from ``domain_ids`` no other swingboard process holds.

    Parameters
    ----------
    domain_ids : range
        Ids that may be taken (ROS allows 0-232 with the default port mapping).
    start : int
        Where in the range to begin looking (e.g. the PID, to spread concurrent runs).
    """
    for offset in range(len(domain_ids)):
        domain_id = domain_ids[(start + offset) % len(domain_ids)]
        handle = _try_lock(domain_id)
        if handle is None:
            continue
        try:
            yield domain_id
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
        return
    raise RuntimeError(f"every ROS domain id in {domain_ids.start}-{domain_ids.stop - 1} is taken")
