"""Stepping a canopen ``Network`` synchronously (lockstep) instead of from its notifier thread."""
from __future__ import annotations

import can

# s, the longest a network's receive thread (python-can Notifier) waits on the bus per read, and so
# the longest pause_notifier waits for it to stop (canopen's default, 1 s, made the lockstep's start
# wait ~1 s: simulated time began ~1 s after activate in every simulated bring-up). While frames
# flow (every SYNC) the reads return on them; only an idle bus wakes the thread this often.
NOTIFIER_CYCLE = 0.05


def short_cycle(network) -> None:
    """Give ``network`` (before ``connect``) the short receive cycle :data:`NOTIFIER_CYCLE`."""
    network.NOTIFIER_CYCLE = NOTIFIER_CYCLE


def pause_notifier(network) -> None:
    """Stop the network's receive thread; frames then wait on the bus for :func:`drain`."""
    if network.notifier is not None:
        network.notifier.stop(network.NOTIFIER_SHUTDOWN_TIMEOUT)
        network.notifier = None


def resume_notifier(network) -> None:
    if network.notifier is None and network.bus is not None:
        network.notifier = can.Notifier(network.bus, network.listeners, network.NOTIFIER_CYCLE)


def drain(network) -> int:
    """Hand every frame waiting on the network's bus to its listeners, in order; returns the count."""
    count = 0
    while (message := network.bus.recv(0.0)) is not None:
        for listener in network.listeners:
            listener.on_message_received(message)
        count += 1
    return count
