"""A short-lived rclpy client for command-line tools: call a service, wait for messages.

It speaks only the standard interfaces (rcl_interfaces parameter services, std_srvs, the
project's srv), the same ones the ros2 CLI calls, so anything done here can also be done with
``ros2 param`` / ``ros2 service call`` on a real ROS install.
"""
from __future__ import annotations

import contextlib
import os
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


class ServiceError(RuntimeError):
    """A service could not be reached or did not answer in time (one-line message)."""


class RosClient(contextlib.AbstractContextManager):
    """A node in its own context, for one tool invocation.

    Parameters
    ----------
    name : str
        Base of the node name (the PID is appended so concurrent tools never clash).
    own_signals : bool
        True when the caller handles SIGINT/SIGTERM itself (an ordered shutdown): rclpy then
        installs no handler that would shut the context down under it.
    """

    def __init__(self, name: str = "swingboard_cli", own_signals: bool = False):
        self.context = Context()
        # No command-line arguments for rcl: by default rclpy hands it sys.argv, and rcl takes every
        # argument before --ros-args that looks like NAME:=VALUE for a remap rule in its deprecated
        # form (it applies it and warns "Found remap rule ... This syntax is deprecated"): the
        # session's own "--set driver:drive_mode:=csp" did. The tools take no ROS arguments.
        rclpy.init(args=[], context=self.context,
                   signal_handler_options=SignalHandlerOptions.NO if own_signals else None)
        self.node = Node(f"{name}_{os.getpid()}", context=self.context,
                         start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def call(self, service_type, service_name: str, request, timeout_sec: float = 5.0):
        """Call ``service_name`` and return its response, or raise :class:`ServiceError`."""
        client = self.node.create_client(service_type, service_name)
        try:
            if not client.wait_for_service(timeout_sec=timeout_sec):
                raise ServiceError(f"service {service_name} is not available "
                                   f"(is the node running on ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}?)")
            future = client.call_async(request)
            self.executor.spin_until_future_complete(future, timeout_sec=timeout_sec)
            if not future.done():
                raise ServiceError(f"service {service_name} did not answer within {timeout_sec:g} s")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))

    def __exit__(self, *exc_info):
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
        return False


def node_path(name: str) -> str:
    """``trajectory_generator`` or ``/trajectory_generator`` -> ``/trajectory_generator``."""
    name = name.strip()
    if not name:
        raise ValueError("a node name is required")
    return name if name.startswith("/") else "/" + name
