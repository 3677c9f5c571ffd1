"""The ``main()`` every swingboard node executable shares: init, spin, clean shutdown.

SIGINT/SIGTERM end the spin with KeyboardInterrupt or ExternalShutdownException (a known rclpy
behaviour); both are a normal exit. The node is destroyed before the context is shut down.
"""
from __future__ import annotations

import sys
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor


def run_node(make_node: Callable[[], "rclpy.node.Node"], args=None, threads: int = 1) -> int:
    """Create the node with ``make_node()`` after ``rclpy.init`` and spin it until shut down.

    Parameters
    ----------
    make_node : callable
        Builds the node (its constructor reads ``--ros-args`` through the global context).
    args : list of str, optional
        Command line (defaults to ``sys.argv``).
    threads : int
        1 for a SingleThreadedExecutor, more for a MultiThreadedExecutor.

    Returns
    -------
    int
        Process exit code: 0 on a normal shutdown, 1 if the node failed to start.
    """
    rclpy.init(args=sys.argv if args is None else args)
    node = None
    try:
        node = make_node()
        executor = SingleThreadedExecutor() if threads <= 1 else MultiThreadedExecutor(threads)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as error:  # a node that cannot start says why, in one line
        print(f"{getattr(node, 'get_name', lambda: 'node')()}: error: {error}", file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0
