"""Stepping a canopen ``Network`` synchronously (lockstep) instead of from its notifier thread."""
from __future__ import annotations

import can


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
