"""The ``main()`` every swingboard node executable shares: init, spin, clean shutdown.

SIGINT/SIGTERM end the spin with KeyboardInterrupt or ExternalShutdownException (a known rclpy
behaviour), or with an error from the executor once the signal has already shut the context down
("failed to initialize wait set", an rclpy race): all three are a normal exit. A node that cannot
be built (bad parameters, bad config file) exits 1 with one line saying why; an error while
spinning on a live context is a bug and exits 1 with its traceback, in the node's log.
The node is destroyed before the context is shut down.

Supervision (:func:`supervise`, called first): a node never outlives its supervisor. On Linux the
process asks for SIGTERM when its parent dies (``prctl(PR_SET_PDEATHSIG)``), so a SIGKILL of
``swingboard-session`` ends every node through its normal shutdown path (the driver stops the
crank and disables the drive); a supervisor that exported ``SWINGBOARD_SUPERVISOR_PID`` and is
already gone when the node starts makes the node exit at once. SIGHUP (a closed terminal, a dead
session leader) is handled like SIGTERM. A node started behind the supervisor's start gate
(:func:`wait_for_start_gate`) joins the ROS domain only once the gate opens.
"""
from __future__ import annotations

import contextlib
import ctypes
import os
import pathlib
import signal
import sys
import threading
import time
import traceback
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor


def make_executor(events: bool = False, threads: int = 1, lean: bool = False):
    """The executor a node spins in.

    Parameters
    ----------
    events : bool
        True for rclpy's ``EventsExecutor`` (``rclpy.experimental``). No node uses it: with the
        pinned ros-jazzy-rclpy 7.1.6 wheel, spun in the main thread beside a Python thread, it
        took a whole core, fired no timer and starved the thread of the GIL
        (``bench/bench_executor.py``; the driver's cyclic thread and the safety monitor's intake
        thread are such threads, the controller and the generator need their timers). It also
        ignores callback groups (rclpy PR #1478), which the monitor's and the recorder's
        :class:`~swingboard_common.intake.TakenByThread` subscriptions rely on.
    threads : int
        Without ``events``: 1 for a SingleThreadedExecutor, more for a MultiThreadedExecutor.
    lean : bool
        With one thread: :class:`~swingboard_common.lean_executor.LeanExecutor`, rclpy's wait with
        the ready callbacks run in place (no Task per message, no second wait-set round per
        callback); the host-loop nodes spin in it.
    """
    if events:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if lean and threads <= 1:
        from swingboard_common.lean_executor import LeanExecutor
        return LeanExecutor()
    return SingleThreadedExecutor() if threads <= 1 else MultiThreadedExecutor(threads)


def run_node(make_node: Callable[[], "rclpy.node.Node"], args=None, threads: int = 1,
             events: bool = False, lean: bool = False,
             finish_first: bool = False) -> int:
    """Create the node with ``make_node()`` after ``rclpy.init`` and spin it until shut down.

    Parameters
    ----------
    make_node : callable
        Builds the node (its constructor reads ``--ros-args`` through the global context).
    args : list of str, optional
        Command line (defaults to ``sys.argv``).
    threads : int
        1 for a SingleThreadedExecutor, more for a MultiThreadedExecutor.
    events : bool
        Spin in rclpy's EventsExecutor instead (see :func:`make_executor`: not usable yet).
    lean : bool
        Spin in the :class:`~swingboard_common.lean_executor.LeanExecutor` (see :func:`make_executor`).
    finish_first : bool
        SIGINT and SIGTERM (so SIGHUP and the supervisor's death too) end the spin but leave the
        ROS context up until the node is destroyed, so ``destroy_node`` can still publish and take
        (the driver's quick stop goes out and is recorded, the recorder records it). rclpy's own
        handlers shut the context down at the signal; here both signals are blocked in every
        thread and taken by one waiting thread (:func:`_take_stop_signals`), which wakes the
        spin to end it (a second signal changes nothing; SIGKILL still ends the process).

    Returns
    -------
    int
        Process exit code: 0 on a normal shutdown, 1 if the node failed to start or crashed.
    """
    if finish_first and hasattr(signal, "sigwait"):
        # Blocked before any thread exists (the SIGHUP thread, rclpy's and DDS's inherit it).
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    if not supervise():
        print(f"{_program_name()}: error: supervisor {os.environ.get(SUPERVISOR_ENV)} is gone; not starting",
              file=sys.stderr)
        return 1
    if not wait_for_start_gate():
        print(f"{_program_name()}: not started: the supervisor closed the start gate (bring-up refused)",
              file=sys.stderr)
        return 1
    name_os_threads()
    if finish_first:
        from rclpy.signals import SignalHandlerOptions
        rclpy.init(args=sys.argv if args is None else args, signal_handler_options=SignalHandlerOptions.NO)
        stop = _take_stop_signals()
    else:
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
        executor = make_executor(events, threads, lean)
        executor.add_node(node)
        if finish_first:
            stop.executor = executor
            while not stop.is_set():
                executor.spin_once()         # the signal thread wakes it
        else:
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


_PR_SET_NAME = 15


def name_os_threads() -> None:
    """Give every Python thread started from now on its name in the OS too (``/proc/<pid>/task/
    <tid>/comm``, ``top -H``, ``perf``; the first 15 bytes), so that per-thread CPU figures
    (``bench/bench_system.py``) say which thread is which. Python 3.12 does not do it (3.14 does)."""
    if not sys.platform.startswith("linux") or getattr(threading.Thread, "_swingboard_named", False):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
    except OSError:
        return
    original = threading.Thread._bootstrap_inner

    def bootstrap_named(self):
        with contextlib.suppress(Exception):
            libc.prctl(_PR_SET_NAME, ctypes.c_char_p(self.name.encode("utf-8", "replace")[:15]), 0, 0, 0)
        original(self)

    threading.Thread._bootstrap_inner = bootstrap_named
    threading.Thread._swingboard_named = True


class _StopSignal(threading.Event):
    """Set by SIGINT/SIGTERM (``finish_first``); wakes ``executor`` (set once it spins)."""
    executor = None


def _take_stop_signals() -> _StopSignal:
    """``finish_first``: a thread takes SIGINT/SIGTERM (blocked in every thread), sets the event
    the spin loop checks and wakes its executor; later signals are taken and dropped.

    Threads that existed before the signals were blocked (numpy's OpenBLAS workers, started at
    import) can still receive them: there a Python handler, run by the main thread, hands the
    signal on to the waiting thread, instead of the default action ending the process.
    """
    stop = _StopSignal()

    def wait_for_stop():
        while True:
            signal.sigwait({signal.SIGINT, signal.SIGTERM})
            stop.set()
            executor = stop.executor
            if executor is not None:
                with contextlib.suppress(Exception):
                    executor.wake()

    thread = threading.Thread(target=wait_for_stop, name="stop-signals", daemon=True)
    thread.start()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: signal.pthread_kill(thread.ident, signum))
    return stop


SUPERVISOR_ENV = "SWINGBOARD_SUPERVISOR_PID"
START_GATE_ENV = "SWINGBOARD_START_GATE"
_PR_SET_PDEATHSIG = 1


def wait_for_start_gate() -> bool:
    """Wait at the supervisor's start gate, before joining the ROS domain.

    ``swingboard-session`` starts the nodes while it checks that no other bed is on its domain
    (that check waits for discovery), so their start-up (imports) overlaps the check; a node may
    join the domain only once the check has passed. ``SWINGBOARD_START_GATE`` names an inherited
    pipe (its read end's file descriptor): one byte ``1`` opens the gate; end of file (the
    supervisor refused the bring-up, or died) keeps it shut. Without the variable: no gate.

    Returns
    -------
    bool
        True to go on (no gate, or the gate opened), False to exit without having joined.
    """
    fd = os.environ.pop(START_GATE_ENV, "")
    if not fd.isdigit():
        return True
    try:
        opened = os.read(int(fd), 1) == b"1"
    except OSError:
        opened = False
    with contextlib.suppress(OSError):
        os.close(int(fd))
    return opened


def supervise() -> bool:
    """Tie this process to its supervisor: SIGTERM on parent death, SIGHUP handled as SIGTERM.

    Returns
    -------
    bool
        False if the supervisor named by ``SWINGBOARD_SUPERVISOR_PID`` is no longer this
        process's parent (it died before the parent-death signal was armed): do not start.
    """
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
                print(f"{_program_name()}: warning: prctl(PR_SET_PDEATHSIG) failed "
                      f"(errno {ctypes.get_errno()})", file=sys.stderr)
        except (OSError, AttributeError) as error:
            print(f"{_program_name()}: warning: no parent-death signal: {error}", file=sys.stderr)
    expected = os.environ.get(SUPERVISOR_ENV, "")
    if expected.isdigit() and os.getppid() != int(expected):
        return False
    _forward_sighup()
    return True


def _forward_sighup() -> None:
    """SIGHUP becomes SIGTERM (which rclpy's own handler turns into a clean shutdown).

    SIGHUP is blocked in this thread (and so in every thread started later: rclpy's, DDS's) and
    taken by one waiting thread, so it is acted on at once whatever the executor is doing.
    Threads started before (numpy's OpenBLAS workers, at import) can still receive it: there a
    Python handler, run by the main thread, hands it on to the waiting thread (before, the
    default action ended such a process at once, without its shutdown: exit 129).
    """
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "sigwait"):
        return
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGHUP})

    def wait_for_hangup():
        while True:
            signal.sigwait({signal.SIGHUP})
            os.kill(os.getpid(), signal.SIGTERM)

    thread = threading.Thread(target=wait_for_hangup, name="sighup", daemon=True)
    thread.start()
    signal.signal(signal.SIGHUP, lambda signum, _frame: signal.pthread_kill(thread.ident, signum))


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
