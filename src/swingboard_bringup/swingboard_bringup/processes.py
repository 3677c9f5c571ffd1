"""Node processes of one bring-up: started with a log each, ended in order, by PID only.

No rclpy here: this is process bookkeeping. A process is asked to stop with SIGINT (rclpy nodes
then shut down cleanly, the recorder closes its bag), then SIGTERM, then SIGKILL, each after a
grace period; nothing but the PIDs this module started is ever signalled.

Every node is told its supervisor's PID (``SWINGBOARD_SUPERVISOR_PID``): with the parent-death
signal armed in ``swingboard_common.entry`` a node ends when the process that started it dies,
however it dies (SIGKILL included), so the bed never runs unsupervised.

A node may be started behind a start gate (``gated=True``): it gets the read end of a pipe
(``SWINGBOARD_START_GATE``) and waits there, its start-up done, before it joins the ROS domain,
until :meth:`ProcessSet.open_gates` writes to it; stopping a gated node first closes its gate, and
it exits without ever having joined (``swingboard_common.entry.wait_for_start_gate``).
"""
from __future__ import annotations

import contextlib
import os
import pathlib
import signal
import subprocess
import time
from dataclasses import dataclass, field


@dataclass
class NodeProcess:
    """One started executable and where its output goes."""

    name: str
    argv: list[str]
    log_path: pathlib.Path
    process: subprocess.Popen | None = field(default=None, repr=False)
    gate: int | None = field(default=None, repr=False)     # write end of its start gate, while shut

    @property
    def pid(self) -> int | None:
        return self.process.pid if self.process else None

    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def log_tail(self, lines: int = 15) -> str:
        with contextlib.suppress(OSError):
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        return ""


class ProcessSet:
    """The node processes of a run, in start order; :meth:`stop_all` ends them in reverse."""

    def __init__(self, env: dict, log_dir: pathlib.Path):
        self.env = env
        self.log_dir = log_dir
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.nodes: list[NodeProcess] = []

    def start(self, name: str, argv: list[str], gated: bool = False) -> NodeProcess:
        """Start ``argv`` as node ``name``; ``gated``: behind a start gate (see the module docstring)."""
        node = NodeProcess(name, argv, self.log_dir / f"{name}.log")
        log = open(node.log_path, "ab")
        read_end = None
        try:
            # Own session: a Ctrl-C in the terminal reaches only the bring-up, which then stops
            # the nodes in order instead of all of them at once.
            env = dict(self.env, SWINGBOARD_SUPERVISOR_PID=str(os.getpid()))
            env.pop("SWINGBOARD_START_GATE", None)
            if gated:
                read_end, node.gate = os.pipe()          # both not inheritable (PEP 446) but by pass_fds
                env["SWINGBOARD_START_GATE"] = str(read_end)
            node.process = subprocess.Popen(argv, env=env, stdout=log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, start_new_session=True,
                                            pass_fds=(read_end,) if gated else ())
        except BaseException:
            if node.gate is not None:
                os.close(node.gate)
                node.gate = None
            raise
        finally:
            log.close()
            if read_end is not None:
                os.close(read_end)
        self.nodes.append(node)
        return node

    def open_gates(self) -> None:
        """Let every gated node join the ROS domain."""
        for node in self.nodes:
            if node.gate is not None:
                with contextlib.suppress(OSError):     # a node that has died already
                    os.write(node.gate, b"1")
                os.close(node.gate)
                node.gate = None

    @staticmethod
    def _close_gate(node: NodeProcess, grace_sec: float) -> None:
        """Keep a still-gated node off the domain: close its gate; it exits on its own."""
        if node.gate is None:
            return
        os.close(node.gate)
        node.gate = None
        deadline = time.monotonic() + grace_sec
        while node.process is not None and node.process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)

    def get(self, name: str) -> NodeProcess:
        return next(node for node in self.nodes if node.name == name)

    def dead(self) -> list[NodeProcess]:
        """Processes that have exited on their own."""
        return [node for node in self.nodes if node.process is not None and not node.running()]

    @staticmethod
    def stop(node: NodeProcess, grace_sec: float = 5.0) -> int | None:
        """End one process: SIGINT, SIGTERM, SIGKILL, each after ``grace_sec``; returns its exit code."""
        process = node.process
        if process is None:
            return None
        ProcessSet._close_gate(node, grace_sec)
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if process.poll() is not None:
                break
            with contextlib.suppress(ProcessLookupError):
                os.kill(process.pid, sig)
            deadline = time.monotonic() + grace_sec
            while process.poll() is None and time.monotonic() < deadline:
                time.sleep(0.05)
        return process.wait()

    def stop_all(self, order: list[str] | None = None, grace_sec: float = 5.0) -> dict[str, int | None]:
        """Stop every process, ``order`` first (by name), then the rest in reverse start order."""
        names = list(order or [])
        names += [node.name for node in reversed(self.nodes) if node.name not in names]
        return {name: self.stop(self.get(name), grace_sec) for name in names
                if any(node.name == name for node in self.nodes)}
