"""``swingboard-session``: the whole bed from one command (what ``scripts/run.sh`` runs).

Starts every node as its own process with its params YAML from ``config/`` (recorder first, so
nothing is missed; then safety monitor, driver, controller, trajectory generator), waits until
each is ready, configures and activates the driver, waits for the safety monitor's OK, runs the
therapy session for the requested cycles with a live progress line, then shuts down in order:
session stop (return to rest), driver deactivate (controlled stop, disable), nodes ended by PID
(on the simulated bed the driver first: it is the clock, so simulated time stands still while the
others end), recorder last so its bag closes with everything in it. Ctrl-C at any point does the same ordered
shutdown. Finally the session report is written beside the bag and its summary printed.

On the simulated backends (``plant``, ``sim_can``) every node runs with ``use_sim_time:=true`` on the
``/clock`` the driver publishes in lockstep (docs/architecture.md, "Clock and lockstep"), paced to
``--realtime-factor`` (1 = real time, 0 = as fast as the host allows); the progress line and the
summary show the real-time factor achieved. The bed's own values in ``config/<node>.yaml`` apply
unchanged. ``socketcan`` (the bed) runs on wall time.
"""
from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import math
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from swingboard_common import names, safety_auth
from swingboard_common.qos import CONTROL, LATCHED, STATUS
from swingboard_msgs.msg import ControllerState, SafetyStatus, SessionStatus
from swingboard_msgs.srv import Command

from .cli import format_status
from .params_check import ParamsFileError, check_session_inputs
from .processes import ProcessSet
from .ros_client import RosClient, ServiceError

from . import bed
from .bed import OPTIONAL_NODES, SIM_STOP_ORDER, START_ORDER, STOP_ORDER  # noqa: F401 (the bring-up's names)


class BringupError(RuntimeError):
    """The bed could not be brought up or the session could not run; one-line reason."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="swingboard-session", description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", choices=["head", "arm"],
                        help="exercise profile (default: the params file's, head); choosing one loads its defaults")
    parser.add_argument("--cycles", type=int, default=2, help="therapy cycles (default 2)")
    parser.add_argument("--backend", choices=["sim_can", "plant", "socketcan"], default="sim_can",
                        help="driver backend: sim_can (default: the CiA 402 master over a virtual bus to an "
                             "emulated drive, stepped in lockstep by the master's SYNC), plant (the simulated "
                             "bed without CAN), socketcan (the bed)")
    parser.add_argument("--hardware", action="store_true", help="the real bed: --backend socketcan")
    parser.add_argument("--params-file", action="append", default=[], metavar="YAML",
                        help="extra params file for every node (e.g. a therapist preset)")
    parser.add_argument("--set", action="append", default=[], metavar="NODE:NAME:=VALUE",
                        help="parameter override, e.g. trajectory_generator:board_speed_deg_s:=4.0")
    parser.add_argument("--config-dir", type=pathlib.Path, help="params YAMLs (default: <repo>/config)")
    parser.add_argument("--runs-dir", type=pathlib.Path, help="where run directories go (default <repo>/runs)")
    parser.add_argument("--timeout", type=float, default=0.0,
                        help="abort the session after S seconds (default: estimated length x 3 + 60 s)")
    parser.add_argument("--course-id", type=_course_id, default=None,
                        help="patient/course id (letters, digits, . _ -; no personal data): recorded with the "
                             "session; swingboard-report --course DIR groups sessions by it")
    parser.add_argument("--realtime-factor", type=float, default=1.0, metavar="F",
                        help="simulated backends: simulated seconds per wall-clock second (default 1 = real "
                             "time; 0 = as fast as the host allows, for tests and benchmarks)")
    parser.add_argument("--start-at", type=float, default=-1.0, metavar="S",
                        help="simulated backends: the session starts by itself at simulated time S (the same "
                             "in every run: a reproducible session) instead of by the start service")
    parser.add_argument("--no-report", action="store_true", help="skip the session report")
    parser.add_argument("--domain", type=int, metavar="N",
                        help="ROS domain id of this bed (default: $ROS_DOMAIN_ID, else 0); one bed per domain")
    parser.add_argument("--live-view", action="store_true",
                        help="also start foxglove_bridge: the bed live in Foxglove (ws://127.0.0.1:8765)")
    parser.add_argument("--panel", action="store_true",
                        help="also start the therapist panel (http://127.0.0.1:PORT/); the session is started "
                             "there, and the bed shuts down when it has ended")
    parser.add_argument("--panel-port", type=int, default=8080, help="TCP port of the panel (default 8080)")
    return parser


def _course_id(text: str) -> str:
    if not re.fullmatch(r"[A-Za-z0-9._-]{1,64}", text):
        raise argparse.ArgumentTypeError(f"{text!r}: use 1-64 letters, digits, '.', '_' or '-'")
    return text


def _repo_root() -> pathlib.Path:
    return bed.repo_root()


def node_argv(node: str, config_dir: pathlib.Path, extra_files: list[str], params: list[str]) -> list[str]:
    """Command line of one node: its executable, its params YAML, extra files, ``-p`` overrides."""
    launch = bed.NodeLaunch(node, bed.PACKAGES[node], (str(config_dir / f"{node}.yaml"), *extra_files),
                            tuple(params))
    return executable_argv(launch)


def executable_argv(launch: bed.NodeLaunch) -> list[str]:
    """``<venv>/bin/<node> --ros-args <its ROS arguments>``."""
    return [str(pathlib.Path(sys.prefix) / "bin" / launch.name), "--ros-args", *launch.ros_arguments()]


def planned_nodes(args, config_dir: pathlib.Path, run_dir: pathlib.Path,
                  safety_key_file: pathlib.Path | None = None) -> list[bed.NodeLaunch]:
    """The nodes ``swingboard-session`` with these options starts (the launch file starts the same)."""
    try:
        return bed.bed_nodes(config_dir, run_dir.parent, run_dir.name, profile=args.profile,
                             cycles=args.cycles, backend="socketcan" if args.hardware else args.backend,
                             params_files=args.params_file, overrides=args.set,
                             live_view=getattr(args, "live_view", False),
                             course_id=getattr(args, "course_id", None), safety_key_file=safety_key_file,
                             realtime_factor=getattr(args, "realtime_factor", 1.0),
                             start_at=getattr(args, "start_at", -1.0))
    except bed.BedOptionsError as error:
        raise BringupError(str(error)) from None


class Session:
    """One bring-up: processes, a ROS client watching them, the ordered shutdown."""

    def __init__(self, args, run_dir: pathlib.Path):
        self.args = args
        self.run_dir = run_dir
        self.processes = ProcessSet(dict(os.environ), run_dir / "logs")
        self.client: RosClient | None = None
        self.latest: dict = {}
        self.tracking_errors: list[float] = []
        self.interrupted = False
        self.nodes = START_ORDER + ([names.FOXGLOVE_BRIDGE] if getattr(args, "live_view", False) else [])
        self.clock_samples: list[tuple[float, float]] = []   # (wall s, simulated s) of /clock
        self.first_clock: tuple[float, float] | None = None

    @property
    def simulated(self) -> bool:
        return not self.args.hardware and self.args.backend != "socketcan"

    @property
    def start_at(self) -> float:
        return getattr(self.args, "start_at", -1.0)

    # --- bring-up -------------------------------------------------------------------------
    def start_nodes(self, config_dir: pathlib.Path, gated: bool = False) -> None:
        """Start every node; ``gated``: each waits at its start gate before joining the domain."""
        # The bed's safety key (mode 0600): the safety heartbeat and SessionStatus are authenticated.
        key = self.run_dir / safety_auth.KEY_FILE_NAME
        if not key.exists():
            safety_auth.create_key_file(self.run_dir)
        for launch in planned_nodes(self.args, config_dir, self.run_dir, safety_key_file=key):
            self.processes.start(launch.name, executable_argv(launch), gated=gated)

    def _check_alive(self) -> None:
        dead = self.processes.dead()
        if dead:
            node = dead[0]
            raise BringupError(f"{node.name} exited with code {node.process.returncode}; "
                               f"last lines of {node.log_path}:\n{node.log_tail()}")

    def wait_ready(self, timeout_sec: float = 60.0) -> None:
        """Every node on the graph and the services the bring-up calls available."""
        needed_services = {names.SESSION_START, f"/{names.DRIVER}/change_state", names.SAFETY_RESET}
        deadline = time.monotonic() + timeout_sec
        while time.monotonic() < deadline and not self.interrupted:
            self._check_alive()
            nodes = {name for name, _ in self.client.node.get_node_names_and_namespaces()}
            services = {name for name, _ in self.client.node.get_service_names_and_types()}
            if set(self.nodes) <= nodes and needed_services <= services:
                return
            self.client.spin_for(0.2)
        missing = set(self.nodes) - {name for name, _ in self.client.node.get_node_names_and_namespaces()}
        raise BringupError(f"nodes not ready within {timeout_sec:g} s: {', '.join(sorted(missing)) or 'services'}")

    def driver_transition(self, transition_id: int, label: str) -> None:
        request = ChangeState.Request()
        request.transition.id = transition_id
        response = self.client.call(ChangeState, f"/{names.DRIVER}/change_state", request, timeout_sec=30.0)
        if not response.success:
            raise BringupError(f"driver refused to {label}; see {self.processes.get(names.DRIVER).log_path}")

    def watch(self) -> None:
        node = self.client.node
        node.create_subscription(SessionStatus, names.SESSION_STATUS,
                                 lambda m: self.latest.__setitem__("session", m), LATCHED)
        node.create_subscription(SafetyStatus, names.SAFETY_STATUS,
                                 lambda m: self.latest.__setitem__("safety", m), STATUS)
        node.create_subscription(ControllerState, names.CONTROLLER_STATE, self._on_controller_state, CONTROL)
        node.create_subscription(Clock, "/clock", self._on_clock,
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))

    def _on_clock(self, message: Clock) -> None:
        sample = (time.monotonic(), message.clock.sec + message.clock.nanosec * 1e-9)
        if self.first_clock is None:
            self.first_clock = sample
        self.clock_samples.append(sample)
        while len(self.clock_samples) > 2 and sample[0] - self.clock_samples[0][0] > 2.0:
            self.clock_samples.pop(0)

    def now(self) -> float:
        """The bed's time, s: the simulated time of the newest /clock (simulated backends), else
        the system clock (the stamps of the bed's messages are on the same clock)."""
        if self.simulated:
            return self.clock_samples[-1][1] if self.clock_samples else 0.0
        return time.time()

    def spin_until_time(self, instant: float, timeout_sec: float = 60.0) -> None:
        """Spin until the bed's clock (:meth:`now`) reaches ``instant`` (at most ``timeout_sec`` s)."""
        deadline = time.monotonic() + timeout_sec
        while self.now() < instant and time.monotonic() < deadline and not self.interrupted:
            self.client.spin_for(0.05)

    def realtime_factor(self, overall: bool = False) -> float | None:
        """Simulated s per wall-clock s over the last 2 s (or since the first /clock); None on wall time."""
        if not self.clock_samples:
            return None
        first, last = (self.first_clock if overall else self.clock_samples[0]), self.clock_samples[-1]
        wall = last[0] - first[0]
        return (last[1] - first[1]) / wall if wall > 0 else None

    def _on_controller_state(self, message: ControllerState) -> None:
        if not message.zero_torque_reason:
            self.tracking_errors.append(message.board_angle_error)

    def wait_safety_ok(self, timeout_sec: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_sec
        reset_tried = False
        while time.monotonic() < deadline and not self.interrupted:
            self._check_alive()
            safety = self.latest.get("safety")
            if safety is not None and safety.level != SafetyStatus.LEVEL_STOP:
                return
            if safety is not None and safety.latched and not reset_tried:
                reset_tried = True
                self.command(names.SAFETY_RESET, "bring-up: start-up reset")
            self.client.spin_for(0.2)
        text = format_status(self.latest)
        raise BringupError(f"safety monitor not OK within {timeout_sec:g} s ({text})")

    def command(self, service: str, reason: str) -> str:
        response = self.client.call(Command, service, Command.Request(reason=reason), timeout_sec=10.0)
        if not response.success:
            raise BringupError(f"{service} refused: {response.message}")
        return response.message

    def check_domain_free(self, wait_sec: float = 1.5) -> None:
        """Refuse to start when nodes of another bed are already on this ROS domain.

        Another bed = a node with one of the bed's node names, or a publisher of a /swingboard
        topic. ``wait_sec`` lets discovery find the participants already there.
        """
        deadline = time.monotonic() + wait_sec
        found: list[str] = []
        while not found and time.monotonic() < deadline and not self.interrupted:
            self.client.spin_for(0.1)
            node = self.client.node
            found = sorted({f"{namespace.rstrip('/')}/{name}" for name, namespace in node.get_node_names_and_namespaces()
                            if name in START_ORDER + OPTIONAL_NODES})
            found += sorted(topic for topic, _ in node.get_topic_names_and_types()
                            if topic.startswith(names.NAMESPACE + "/") and node.count_publishers(topic))
        if found:
            domain = os.environ.get("ROS_DOMAIN_ID", "0")
            raise BringupError(f"another bed is already on ROS domain {domain} ({', '.join(found)}): "
                               "stop it, or start this one on another domain with --domain N")

    def bring_up(self, config_dir: pathlib.Path) -> None:
        """Start every node, wait until ready, enable the driver, wait for the safety OK."""
        self.client = RosClient("swingboard_session", own_signals=True)
        # The nodes start (their imports take seconds) while the domain check waits for discovery;
        # each waits at its start gate and joins the domain only once the check has passed, so no
        # node of this bed is ever on a domain another bed is on (and none is seen by the check).
        self.start_nodes(config_dir, gated=True)
        self.check_domain_free()
        self.processes.open_gates()
        self.watch()
        self.wait_ready()
        self.driver_transition(Transition.TRANSITION_CONFIGURE, "configure")
        self.driver_transition(Transition.TRANSITION_ACTIVATE, "activate")
        self.wait_safety_ok()

    # --- the session ----------------------------------------------------------------------
    def run_session(self, timeout_sec: float) -> str:
        """Start the session (or let it start at ``--start-at``) and follow it to its end."""
        if not (self.simulated and self.start_at >= 0.0):
            self.command(names.SESSION_START, f"swingboard-session: {self.args.cycles} cycles")
        return self.follow_session(timeout_sec)

    def follow_session(self, timeout_sec: float) -> str:
        """Follow a started session with the progress line until it ends; returns how it ended."""
        left_idle = False
        deadline = time.monotonic() + timeout_sec
        last_print = 0.0
        while not self.interrupted:
            self._check_alive()
            self.client.spin_for(0.1)
            session = self.latest.get("session")
            if session is not None and session.state != SessionStatus.STATE_IDLE:
                left_idle = True
            if time.monotonic() - last_print >= 1.0:
                last_print = time.monotonic()
                self._progress()
            if session is not None and session.state == SessionStatus.STATE_FAULTED:
                return "faulted: " + format_status(self.latest)
            if left_idle and session is not None and session.state == SessionStatus.STATE_IDLE:
                return "completed"
            if time.monotonic() > deadline:
                return f"timed out after {timeout_sec:.0f} s"
        return "interrupted (Ctrl-C)"

    def follow_panel_sessions(self) -> str:
        """With the panel: wait for the therapist's start, follow until a session has ended.

        A FAULTED session does not end the bed: the therapist may reset and start again.
        """
        left_idle, last_print = False, 0.0
        while not self.interrupted:
            self._check_alive()
            self.client.spin_for(0.1)
            session = self.latest.get("session")
            state = session.state if session is not None else None
            if state not in (None, SessionStatus.STATE_IDLE, SessionStatus.STATE_FAULTED):
                left_idle = True
            elif state == SessionStatus.STATE_FAULTED:
                left_idle = False
            if time.monotonic() - last_print >= 1.0:
                last_print = time.monotonic()
                self._progress()
            if left_idle and state == SessionStatus.STATE_IDLE:
                return "completed"
        return "interrupted (Ctrl-C)"

    def _progress(self) -> None:
        errors = self.tracking_errors[-2000:]
        rms = math.degrees(math.sqrt(sum(e * e for e in errors) / len(errors))) if errors else float("nan")
        line = f"{format_status(self.latest)} | tracking RMS {rms:.3f} deg"
        factor = self.realtime_factor()
        if factor is not None:
            line += f" | sim t {self.clock_samples[-1][1]:.1f} s, realtime factor {factor:.2f}"
        print(("\r" + line + "\x1b[K") if sys.stdout.isatty() else line, end="" if sys.stdout.isatty() else "\n",
              flush=True)

    # --- shutdown -------------------------------------------------------------------------
    def shutdown(self) -> dict:
        """Ordered shutdown; every step tolerates a node that is already gone."""
        if self.client is not None:
            session = self.latest.get("session")
            if session is not None and session.state not in (SessionStatus.STATE_IDLE, SessionStatus.STATE_FAULTED):
                self._try(lambda: self.command(names.SESSION_STOP, "swingboard-session: shutdown"))
                self._wait_idle(30.0)
            if self._driver_state() == State.PRIMARY_STATE_ACTIVE:
                self._try(lambda: self.driver_transition(Transition.TRANSITION_DEACTIVATE, "deactivate"))
        return self.processes.stop_all(SIM_STOP_ORDER if self.simulated else STOP_ORDER)

    def close(self) -> dict:
        """Ordered shutdown, then release the ROS client; returns the nodes' exit codes."""
        codes = self.shutdown()
        if self.client is not None:
            self.client.__exit__(None, None, None)
            self.client = None
        return codes

    def _driver_state(self) -> int | None:
        """The driver's lifecycle state id, or None when it does not answer."""
        try:
            return self.client.call(GetState, f"/{names.DRIVER}/get_state", GetState.Request(),
                                    timeout_sec=5.0).current_state.id
        except ServiceError:
            return None

    def _wait_idle(self, timeout_sec: float) -> None:
        deadline = time.monotonic() + timeout_sec
        while time.monotonic() < deadline:
            session = self.latest.get("session")
            if session is None or session.state in (SessionStatus.STATE_IDLE, SessionStatus.STATE_FAULTED):
                return
            self.client.spin_for(0.2)

    @staticmethod
    def _try(step) -> None:
        try:
            step()
        except (BringupError, ServiceError) as error:
            print(f"swingboard-session: shutdown: {error}", file=sys.stderr)


def _estimated_length(args) -> float:
    """Rough session length for the default timeout: a generous per-cycle allowance."""
    return 90.0 * max(args.cycles, 1)


def _report(run_dir: pathlib.Path) -> None:
    report_dir = run_dir / "report"
    result = subprocess.run([str(pathlib.Path(sys.prefix) / "bin" / "swingboard-report"), str(run_dir),
                             "--out", str(report_dir)], capture_output=True, text=True, timeout=300)
    print(result.stdout.rstrip())
    if result.returncode != 0:
        print(f"swingboard-session: report: {result.stderr.strip()}", file=sys.stderr)
    else:
        print(f"report: {report_dir}")


def panel_argv(port: int, run_dir: pathlib.Path) -> list[str]:
    """``swingboard panel`` of this bed: its port, the report to link, the bed's safety key."""
    return [str(pathlib.Path(sys.prefix) / "bin" / "swingboard"), "panel", "--port", str(port),
            "--report-dir", str(run_dir / "report"),
            "--safety-key-file", str(run_dir / safety_auth.KEY_FILE_NAME)]


def _start_panel(port: int, run_dir: pathlib.Path) -> subprocess.Popen:
    """``swingboard panel`` for this bed (its own process group, ended by PID)."""
    log = open(run_dir / "logs" / "panel.log", "ab")
    try:
        process = subprocess.Popen(panel_argv(port, run_dir),
                                   stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                   start_new_session=True)
    finally:
        log.close()
    print(f"swingboard-session: therapist panel on http://127.0.0.1:{port}/ : start the session there "
          "(Ctrl-C ends the bed)", flush=True)
    return process


def _keep_panel(panel: subprocess.Popen, session: Session) -> None:
    """Leave the panel up with the report linked until Ctrl-C, then end it by PID."""
    if panel.poll() is None and not session.interrupted:
        print("swingboard-session: the panel links the report; Ctrl-C ends it", flush=True)
        while panel.poll() is None and not session.interrupted:
            time.sleep(0.2)
    for sig in (signal.SIGINT, signal.SIGKILL):
        if panel.poll() is not None:
            break
        os.kill(panel.pid, sig)
        try:
            panel.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            pass


def parse_args(argv=None):
    """The command line of ``swingboard-session`` (also used by the system tests)."""
    return _parser().parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:  # before anything starts: a typo in a params file must not run the bed on a default
        check_session_inputs(args.params_file, args.set)
    except ParamsFileError as error:
        print(f"swingboard-session: error: {error}", file=sys.stderr)
        return 2
    from swingboard_common.domains import DomainTaken, hold_domain_id

    if args.domain is not None:
        if not 0 <= args.domain <= 232:
            print(f"swingboard-session: error: --domain {args.domain}: ROS domain ids are 0-232", file=sys.stderr)
            return 2
        os.environ["ROS_DOMAIN_ID"] = str(args.domain)   # before rclpy starts, for us and every node
    domain = int(os.environ.get("ROS_DOMAIN_ID") or 0)
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(hold_domain_id(domain))
        except DomainTaken as error:
            print(f"swingboard-session: error: {error}: one bed per domain; choose another with --domain N",
                  file=sys.stderr)
            return 1
        return _run(args)


def _run(args) -> int:
    """The session on the (held) domain of ``ROS_DOMAIN_ID``."""
    root = _repo_root()
    config_dir = args.config_dir or root / "config"
    runs_dir = args.runs_dir or root / "runs"
    session_id = bed.default_session_id(args.profile)
    run_dir = runs_dir / session_id
    run_dir.mkdir(parents=True, exist_ok=False)
    session = Session(args, run_dir)
    signal.signal(signal.SIGINT, lambda *_: setattr(session, "interrupted", True))
    signal.signal(signal.SIGTERM, lambda *_: setattr(session, "interrupted", True))
    outcome = "not started"
    print(f"swingboard-session: run directory {run_dir} (ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')})")
    panel = None
    try:
        session.bring_up(config_dir)
        if args.panel:
            panel = _start_panel(args.panel_port, run_dir)
            outcome = session.follow_panel_sessions()
        else:
            outcome = session.run_session(args.timeout or _estimated_length(args) * 3 + 60.0)
    except (BringupError, ServiceError) as error:
        outcome = f"failed: {error}"
    finally:
        if sys.stdout.isatty():
            print()
        codes = session.close()
    print(f"swingboard-session: session {outcome}")
    factor = session.realtime_factor(overall=True)
    if factor is not None:
        print(f"simulated time {session.clock_samples[-1][1]:.2f} s at a realtime factor of {factor:.2f} "
              f"(asked: {args.realtime_factor:g}{', as fast as possible' if args.realtime_factor == 0 else ''})")
    print("node exit codes: " + ", ".join(f"{name}={code}" for name, code in codes.items()))
    print(f"logs: {run_dir / 'logs'}")
    if not args.no_report and (run_dir / "metadata.yaml").exists():   # no bag when nothing started
        _report(run_dir)
    if panel is not None:
        _keep_panel(panel, session)
    return 0 if outcome == "completed" else 1


if __name__ == "__main__":
    sys.exit(main())
