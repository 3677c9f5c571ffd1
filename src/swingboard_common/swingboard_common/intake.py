"""Subscriptions a node takes messages from itself (its own thread, or a timer or callback that
takes what has arrived), without a second (hidden) node.

A host-rate input costs an executor round per message (~150 µs of Python here with rclpy's
SingleThreadedExecutor); taking every queued message of a subscription in one go from a thread
costs a few µs each. The recorder and the safety
monitor do that. Their subscriptions belong to the node itself (``ros2 node info`` shows them, a
renamed node keeps them) and sit in a :class:`TakenByThread` callback group, which no executor
ever waits on or runs, so the executor and the thread never compete for a message.
"""
from __future__ import annotations

from contextlib import ExitStack

from rclpy.callback_groups import CallbackGroup
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy


class TakenByThread(CallbackGroup):
    """Callback group whose entities no executor runs: their owner takes their messages itself."""

    def can_execute(self, entity) -> bool:
        """Never: the executor leaves these subscriptions out of its wait set."""
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        """Nothing started, nothing to end."""


def taken_by_thread(_message) -> None:
    """The callback of such a subscription, which no executor calls."""


def wait_for_messages(context, subscriptions, timeout_sec: float) -> None:
    """Block (without the GIL) until one of ``subscriptions`` has a message or ``timeout_sec`` passes.

    For the thread that takes a :class:`TakenByThread` group's messages: it wakes on an arrival
    instead of polling on a period. Returns without saying which is ready: the caller takes from
    each until it is empty.
    """
    with ExitStack() as stack:
        for subscription in subscriptions:
            stack.enter_context(subscription.handle)
        stack.enter_context(context.handle)
        wait_set = _rclpy.WaitSet(len(subscriptions), 0, 0, 0, 0, 0, context.handle)
        wait_set.clear_entities()
        for subscription in subscriptions:
            wait_set.add_subscription(subscription.handle)
        wait_set.wait(int(timeout_sec * 1e9))
