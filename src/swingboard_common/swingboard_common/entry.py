"""The ``main()`` every swingboard node executable shares: init, spin, clean shutdown.

SIGINT/SIGTERM end the spin with KeyboardInterrupt or ExternalShutdownException (a known rclpy
behaviour), or with an error from the executor once the signal has already shut the context down
("failed to initialize wait set", an rclpy race): all three are a normal exit. A node that cannot
be built (bad parameters, bad config file) exits 1 with one line saying why; an error while
spinning on a live context is a bug and exits 1 with its traceback, in the node's log.
The node is destroyed before the context is shut down.
"""
from __future__ import annotations

import pathlib
import sys
import time
import traceback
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
        Process exit code: 0 on a normal shutdown, 1 if the node failed to start or crashed.
    """
    rclpy.init(args=sys.argv if args is None else args)
    node = None
    code = 0
    try:
        try:
            node = make_node()
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as error:  # a node that cannot start says why, in one line
            print(f"{_program_name()}: error: {error}", file=sys.stderr)
            return 1
        executor = SingleThreadedExecutor() if threads <= 1 else MultiThreadedExecutor(threads)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if not _shutting_down():  # a real failure, not the shutdown race
            traceback.print_exc()
            code = 1
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


def _shutting_down(grace_sec: float = 0.5) -> bool:
    """True if the context is (or within ``grace_sec`` becomes) shut down by a signal.

    After SIGINT the executor can fail (a handle already invalid) a moment before ``rclpy.ok()``
    turns false; waiting briefly tells that race from a real crash.
    """
    deadline = time.monotonic() + grace_sec
    while rclpy.ok():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def _program_name() -> str:
    return pathlib.Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "node"
