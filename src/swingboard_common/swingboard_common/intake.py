"""Subscriptions a node's own thread takes messages from, without a second (hidden) node.

A 1 kHz input costs an executor round per message (~150 µs of Python here); taking every queued
message of a subscription in one go from a thread costs a few µs each. The recorder and the safety
monitor do that. Their subscriptions belong to the node itself (``ros2 node info`` shows them, a
renamed node keeps them) and sit in a :class:`TakenByThread` callback group, which no executor
ever waits on or runs, so the executor and the thread never compete for a message.
"""
from __future__ import annotations

from rclpy.callback_groups import CallbackGroup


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
