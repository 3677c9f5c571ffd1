"""The nodes' one clock: ROS time, which is simulated time (``/clock``) when ``use_sim_time`` is set.

On the simulated bed (backends ``plant`` and ``sim_can``) the driver publishes ``/clock`` and
steps the simulation in lockstep (docs/architecture.md, "Clock and lockstep"); every node runs
with ``use_sim_time:=true`` and takes every time from its node clock. On the bed (``socketcan``)
the same node clock is the system clock. Nothing here reads ``time.monotonic()``.

Helpers shared by the node shells (rclpy only; the logic modules take ``now`` as an argument).
"""
from __future__ import annotations

NS = 1_000_000_000


def uses_sim_time(node) -> bool:
    """True when the node runs on simulated time (parameter ``use_sim_time``)."""
    return bool(node.get_parameter("use_sim_time").value)


def now_ns(node) -> int:
    """The node clock's time in integer nanoseconds."""
    return node.get_clock().now().nanoseconds


def now_seconds(node) -> float:
    """The node clock's time in seconds."""
    return node.get_clock().now().nanoseconds * 1e-9


def stamp_ns(stamp) -> int:
    """A builtin_interfaces/Time as integer nanoseconds (exact, no float rounding)."""
    return stamp.sec * NS + stamp.nanosec


def stamp_seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def to_stamp(stamp, nanoseconds: int):
    """Write ``nanoseconds`` into the builtin_interfaces/Time ``stamp``; returns it."""
    stamp.sec, stamp.nanosec = divmod(int(nanoseconds), NS)
    return stamp


def take_queued(subscription, handler) -> int:
    """Hand every message already waiting in ``subscription``'s queue to ``handler``, in order.

    A watchdog calls this before judging an input stale, so that it judges the newest message
    and never a queue the executor has not emptied yet. Returns the number of messages taken.
    """
    taken = 0
    while True:
        try:
            message = subscription.handle.take_message(subscription.msg_type, subscription.raw)
        except Exception:            # the subscription is being destroyed (shutdown)
            return taken
        if message is None:
            return taken
        handler(message[0])
        taken += 1
