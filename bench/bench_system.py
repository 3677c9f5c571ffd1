"""Whole-system benchmark: every node as its own process, a therapy session running, measured in one run.

What it runs: the lead's bring-up pieces (swingboard_bringup.bringup.Session: the node processes
with their config/<node>.yaml, driver configure + activate, safety OK, session start, the ordered
shutdown by PID), the sim_can backend, a head session made long enough by faster moves and no cycle
bound, on a ROS domain of its own (230-232, reserved with a lock file). Beside it, a bare sleep
loop process (the driver's CyclicRunner with an empty step, same priority) as the timing baseline,
and no extra subscriber: the figures come from the session's own bag (the recorder keeps every
message with its DDS reception time), read back with the mcap library after the ordered shutdown.

What it prints, over the measurement window:
  * CPU per node process: user+sys from /proc/<pid>/stat, % of one core, and per thread
    (/proc/<pid>/task/<tid>/stat, by OS thread name; every driver thread, so the emulated drive's
    share, which a real bed's drive firmware carries, shows apart from the master's); load average.
  * Latency, matched per message (see ``match_controller_inputs`` / ``match_applications``):
      board state k -> the torque command computed from it (controller: transport + compute),
      setpoint -> the torque command that used it,
      torque command -> first board state that applied it (driver) / that measured it (drive's
      torque actual 0x6077 back in a TPDO), and the chains setpoint -> measured, board -> measured;
      plus each topic's stamp -> DDS reception at the recorder.
  * Host periods on time from the BoardState stamps (one per driver ``control_period``) beside the
    bare 1 kHz loop's tick times: intervals within 1.5 periods, missed periods; and the driver's own
    SYNC cycle counters from /diagnostics.

Usage: .venv/bin/python bench/bench_system.py [--duration 30] [--settle 4] [--set NODE:NAME:=VALUE]
       [--backend sim_can|plant] [--wall-clock] [--baseline] [--keep-run]
       (Ctrl-C ends every process by PID, in order)
``--baseline`` runs the bed twice in one run, the host loop as before issue 13 (1 kHz) and the
defaults (config/<node>.yaml), and prints the CPU per process of both and their ratio.
A benchmark only: nothing here is a test; the figures depend on the host's load.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

import numpy as np

from session_runner import cpu_seconds, reexec_under_env_sh
from thread_cpu import thread_stats

ROOT = pathlib.Path(__file__).resolve().parents[1]
ENV_MARKER = "SWINGBOARD_BENCH_SYSTEM_ENV"
DOMAIN_IDS = range(230, 233)
MATCH_WINDOW = 0.5          # s, how far back a torque command's inputs / forward its application are sought
SESSION_SETTINGS = ["trajectory_generator:board_speed_deg_s:=10.0", "trajectory_generator:hold_flexion:=0.5",
                    "trajectory_generator:hold_extension:=0.5"]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=30.0, help="measurement window, s (default 30)")
    parser.add_argument("--settle", type=float, default=4.0, help="s after the session start before measuring")
    parser.add_argument("--backend", choices=["sim_can", "plant"], default="plant",
                        help="driver backend (default plant, as run.sh; sim_can: the emulated CiA 402 drive "
                             "on a virtual CAN bus)")
    parser.add_argument("--set", action="append", default=[], metavar="NODE:NAME:=VALUE",
                        help="extra parameter override (after the bench's session settings)")
    parser.add_argument("--keep-run", action="store_true", help="keep the run directory (bag, logs)")
    parser.add_argument("--wall-clock", action="store_true",
                        help="every node on wall time (use_sim_time:=false): the bed's own timing, no lockstep")
    parser.add_argument("--baseline", action="store_true",
                        help="first run the host loop as it was before issue 13 (BoardState, setpoint and torque "
                             "command at 1 kHz: driver control_period:=0.001, generator control_rate:=1000), then "
                             "the defaults, and print the CPU ratios")
    parser.add_argument("--sleep-loop", metavar="OUT", help=argparse.SUPPRESS)   # the baseline process
    parser.add_argument("--priority", type=int, default=0, help=argparse.SUPPRESS)
    return parser


# --- the baseline process ------------------------------------------------------------------------
def sleep_loop(out: str, priority: int) -> int:
    """1 kHz CyclicRunner with an empty step; writes its tick times (system clock, ns) on SIGINT/SIGTERM."""
    from swingboard_driver.cyclic import CyclicRunner

    ticks: list[int] = []
    runner = CyclicRunner(lambda now: ticks.append(time.time_ns()), 0.001, name="bare-loop",
                          realtime_priority=priority)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    runner.start()
    while not stop:
        time.sleep(0.05)
    runner.stop()
    np.save(out, np.array(ticks, dtype=np.int64))
    print(f"bare loop: {len(ticks)} ticks, realtime: {runner.realtime_error or 'ok'}", flush=True)
    return 0


# --- CPU -------------------------------------------------------------------------------------------
# --- the data: the recorder's bag ----------------------------------------------------------------
CONTROL_FIELDS = {
    "/swingboard/board_state": ("BoardState", ["board_angle", "commanded_torque", "measured_torque", "drive_state"]),
    "/swingboard/setpoint": ("TherapySetpoint", ["board_angle"]),
    "/swingboard/torque_command": ("TorqueCommand", ["torque", "source"]),
    "/swingboard/controller_state": ("ControllerState", ["board_angle_error"]),
}


def read_bag(run_dir: pathlib.Path) -> dict[str, dict[str, np.ndarray]]:
    """The control topics of the session's bag as columns, sorted by header stamp.

    Each topic: ``stamp`` (header, ns), ``received`` (DDS reception at the recorder, the bag's log
    time), ``published`` (DDS source timestamp) and its fields; plus ``safety`` (level and causes
    on each change) and ``driver_timing`` (the driver's cycle counters from /diagnostics).
    Read with the mcap library and rclpy's deserializer, not with the recorder's own reader.
    """
    import swingboard_msgs.msg as messages
    from diagnostic_msgs.msg import DiagnosticArray
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    types = {topic: getattr(messages, name) for topic, (name, _) in CONTROL_FIELDS.items()}
    types.update({"/swingboard/safety_status": messages.SafetyStatus, "/diagnostics": DiagnosticArray})
    columns = {topic: {"stamp": [], "received": [], "published": [], **{f: [] for f in fields}}
               for topic, (_, fields) in CONTROL_FIELDS.items()}
    safety, driver_timing = [], []
    for path in sorted(run_dir.glob("*.mcap")):
        with open(path, "rb") as handle:
            for _, channel, record in make_reader(handle).iter_messages(topics=list(types)):
                message = deserialize_message(record.data, types[channel.topic])
                stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
                if channel.topic in columns:
                    row = columns[channel.topic]
                    row["stamp"].append(stamp)
                    row["received"].append(record.log_time)
                    row["published"].append(record.publish_time)
                    for name in CONTROL_FIELDS[channel.topic][1]:
                        row[name].append(getattr(message, name))
                elif channel.topic == "/swingboard/safety_status":
                    causes = ", ".join(fault.name for fault in message.active_faults)
                    if not safety or safety[-1][1:] != (message.level, causes):
                        safety.append((stamp, message.level, causes))
                else:
                    driver_timing += [(stamp, {kv.key: kv.value for kv in status.values})
                                      for status in message.status if status.name == "driver: cycle timing"]
    data = {}
    for topic, row in columns.items():
        arrays = {name: np.array(values) for name, values in row.items()}
        order = np.argsort(arrays["stamp"], kind="stable")
        data[topic] = {name: values[order] for name, values in arrays.items()}
    data["safety"], data["driver_timing"] = sorted(safety), sorted(driver_timing, key=lambda item: item[0])
    return data


def watch(session) -> None:
    """Session and safety status into ``session.latest`` (what the bring-up's helpers read)."""
    from swingboard_common import names
    from swingboard_common.qos import LATCHED, STATUS
    from swingboard_msgs.msg import SafetyStatus, SessionStatus

    node = session.client.node
    node.create_subscription(SessionStatus, names.SESSION_STATUS, lambda m: session.latest.__setitem__("session", m),
                             LATCHED)
    node.create_subscription(SafetyStatus, names.SAFETY_STATUS, lambda m: session.latest.__setitem__("safety", m),
                             STATUS)


# --- matching ------------------------------------------------------------------------------------
@dataclass
class Matches:
    board: np.ndarray      # index of the BoardState a ControllerState was computed from, -1 = none / ambiguous
    setpoint: np.ndarray   # index of the TherapySetpoint it used, -1 = none / ambiguous (e.g. in a hold)


def match_controller_inputs(controller: dict, board: dict, setpoint: dict, window_ns: int) -> Matches:
    """Which board state and setpoint each ControllerState was computed from.

    The controller publishes ``board_angle_error = setpoint.board_angle - board.board_angle`` of the
    latest setpoint and the board state it is reacting to (controller_node._on_board_state), and its
    TorqueCommand with the same stamp. The pair (board state, setpoint), each stamped within
    ``window_ns`` before the ControllerState, whose float64 difference equals that error exactly
    identifies both; a side that several candidates fit (a board at rest, a setpoint in a hold)
    stays unmatched rather than guessed. Setpoints are searched by value (sorted), so a wide window
    stays cheap.
    """
    count = len(controller["stamp"])
    board_match, setpoint_match = np.full(count, -1), np.full(count, -1)
    for i, (stamp, error) in enumerate(zip(controller["stamp"], controller["board_angle_error"])):
        b0, b1 = np.searchsorted(board["stamp"], [stamp - window_ns, stamp], side="right")
        s0, s1 = np.searchsorted(setpoint["stamp"], [stamp - window_ns, stamp], side="right")
        if b1 <= b0 or s1 <= s0:
            continue
        boards = board["board_angle"][b0:b1]
        order = np.argsort(setpoint["board_angle"][s0:s1], kind="stable")
        values = setpoint["board_angle"][s0:s1][order]
        position = np.searchsorted(values, boards + error)
        hit_boards, hit_positions = [], []
        for offset in (-1, 0, 1):            # s - b == error exactly; s is within an ulp of error + b
            candidate = np.clip(position + offset, 0, len(values) - 1)
            hit = values[candidate] - boards == error
            hit_boards.append(np.flatnonzero(hit))
            hit_positions.append(candidate[hit])
        hit_boards, hit_positions = np.unique(np.concatenate(hit_boards)), np.concatenate(hit_positions)
        if len(hit_boards) == 1:
            board_match[i] = b0 + hit_boards[0]
        hit_values = np.unique(values[hit_positions])
        if len(hit_values) == 1:
            lo, hi = np.searchsorted(values, [hit_values[0], hit_values[0]], side="left")[0], \
                np.searchsorted(values, hit_values[0], side="right")
            if hi - lo == 1:
                setpoint_match[i] = s0 + order[lo]
    return Matches(board_match, setpoint_match)


def match_applications(command: dict, board: dict, quantize, window_ns: int, field: str):
    """Index of the first BoardState whose ``field`` shows a torque change, per TorqueCommand (-1 = none),
    and which commands are identifiable changes.

    The driver applies the latest fresh command each cycle as an INT16 per mille of rated torque
    and reports it in ``commanded_torque``; the emulated drive reports what it applied back in
    0x6077 (``measured_torque``). A command whose quantized torque differs from the previous
    command's starts a change; when no other change to the same value starts within
    ``window_ns``, the first board state after it showing that value is the one that took it.
    Every other command (same value as the one before, ambiguous value, zero torque, or a change
    replaced before a cycle took it) stays -1.
    """
    values = np.array([quantize(t) for t in command["torque"]])
    stamps = command["stamp"]
    starts = np.flatnonzero(np.r_[True, values[1:] != values[:-1]] & command["given"] & (values != 0.0))
    result, identifiable = np.full(len(values), -1), np.zeros(len(values), dtype=bool)
    for i in starts:
        stamp, value = stamps[i], values[i]
        lo, hi = np.searchsorted(stamps[starts], [stamp - window_ns, stamp + window_ns])
        if np.count_nonzero(values[starts[lo:hi]] == value) != 1:
            continue
        identifiable[i] = True
        b0, b1 = np.searchsorted(board["stamp"], [stamp, stamp + window_ns], side="right")
        found = np.flatnonzero(board[field][b0:b1] == value)
        if len(found):
            result[i] = b0 + found[0]
    return result, identifiable


# --- figures ---------------------------------------------------------------------------------------
def percentiles_ms(values_ns) -> str:
    values = np.asarray(values_ns, dtype=float) / 1e6
    if len(values) == 0:
        return "no samples"
    p50, p99 = np.percentile(values, [50, 99])
    return f"p50 {p50:7.3f}  p99 {p99:7.3f}  max {values.max():7.3f} ms  (n={len(values)})"


def cycle_figures(stamps_ns: np.ndarray, period: float) -> dict:
    intervals = np.diff(np.sort(stamps_ns)) / 1e9
    if len(intervals) == 0:
        return dict(intervals=0)
    missed = np.maximum(np.rint(intervals / period) - 1, 0).astype(int)
    return dict(intervals=len(intervals), on_time=float(np.mean(intervals <= 1.5 * period)),
                missed=int(missed.sum()), gaps=int(np.count_nonzero(missed)),
                p50=float(np.median(intervals)), p99=float(np.percentile(intervals, 99)),
                max=float(intervals.max()), rate=len(intervals) / max((stamps_ns.max() - stamps_ns.min()) / 1e9, 1e-9))


def print_cycles(label: str, figures: dict, period: float) -> None:
    if not figures.get("intervals"):
        print(f"  {label:<34} no samples")
        return
    print(f"  {label:<34} {figures['on_time'] * 100:6.2f} % of intervals <= {1.5 * period * 1e3:.1f} ms; "
          f"{figures['missed']} missed periods in {figures['gaps']} gaps; interval p50 {figures['p50'] * 1e3:.3f} "
          f"p99 {figures['p99'] * 1e3:.3f} max {figures['max'] * 1e3:.1f} ms; {figures['rate']:.1f} Hz")


# --- the run -------------------------------------------------------------------------------------
def _config_value(node: str, name: str):
    import yaml

    return yaml.safe_load((ROOT / "config" / f"{node}.yaml").read_text())[node]["ros__parameters"][name]


WALL_CLOCK = [f"{node}:use_sim_time:=false" for node in ("driver", "controller", "trajectory_generator",
                                                           "safety_monitor", "linkage_state_publisher")]
BASELINE = ["driver:control_period:=0.001", "trajectory_generator:control_rate:=1000.0"]


def _effective(overrides: list[str], node: str, name: str) -> float:
    """A node parameter as the run sets it: the last ``NODE:NAME:=VALUE`` override, else its config value."""
    value = _config_value(node, name)
    for entry in overrides:
        if entry.startswith(f"{node}:{name}:="):
            value = entry.split(":=", 1)[1]
    return float(value)


def run(args, domain_id: int, label: str = "defaults") -> dict | None:
    from lifecycle_msgs.msg import Transition
    from swingboard_bringup.bringup import START_ORDER, STOP_ORDER, BringupError, Session
    from swingboard_bringup.ros_client import RosClient, ServiceError
    from swingboard_common import names
    from swingboard_driver.drive_description import load_description

    period = float(_config_value("driver", "cycle_period"))
    priority = int(_config_value("driver", "realtime_priority"))
    max_torque = float(_config_value("driver", "max_torque"))
    scaling = load_description(str(ROOT / "config" / "drives" / _config_value("driver", "drive_description"))).scaling()

    runs_dir = pathlib.Path(tempfile.mkdtemp(prefix="bench_system-"))
    run_dir = runs_dir / "bench-system"
    run_dir.mkdir()
    session_args = argparse.Namespace(profile=None, cycles=0, backend=args.backend, hardware=False, params_file=[],
                                      set=SESSION_SETTINGS + (WALL_CLOCK if args.wall_clock else [])
                                      + (BASELINE if label == "baseline" else []) + args.set)
    host_period = _effective(session_args.set, "driver", "control_period")
    session = Session(session_args, run_dir)
    signal.signal(signal.SIGINT, lambda *_: setattr(session, "interrupted", True))
    signal.signal(signal.SIGTERM, lambda *_: setattr(session, "interrupted", True))
    baseline_path = run_dir / "bare_loop.npy"
    print(f"\n######## {label}" + (f" ({', '.join(BASELINE)})" if label == "baseline" else " (config/<node>.yaml)"))
    print(f"bench_system: ROS_DOMAIN_ID={domain_id}, run directory {run_dir}, host {os.cpu_count()} CPUs "
          f"(shared with other work), load average at start {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"  nodes: {', '.join(START_ORDER)} (config/<node>.yaml; driver backend {args.backend}, cycle "
          f"{period * 1e3:g} ms, SCHED_FIFO {priority}; host control_period {host_period * 1e3:g} ms); "
          f"trajectory_generator control_rate {_effective(session_args.set, 'trajectory_generator', 'control_rate'):g} "
          f"Hz, profile "
          f"{_config_value('trajectory_generator', 'profile')} "
          f"{_config_value('trajectory_generator', 'flexion_deg')}/{_config_value('trajectory_generator', 'extension_deg')} deg")
    print(f"  overrides: cycles:=0 (unbounded, the bench stops the session), {', '.join(session_args.set)}")
    print(f"  baseline: bare 1 kHz sleep loop process (CyclicRunner, empty step, SCHED_FIFO {priority}); "
          f"window {args.duration:g} s after {args.settle:g} s of session")
    outcome, figures = "not started", None
    try:
        session.client = RosClient("bench_system", own_signals=True)
        watch(session)
        session.start_nodes(ROOT / "config")
        session.processes.start("bare_loop", [sys.executable, str(pathlib.Path(__file__).resolve()),
                                              "--sleep-loop", str(baseline_path), "--priority", str(priority)])
        session.wait_ready()
        session.driver_transition(Transition.TRANSITION_CONFIGURE, "configure")
        session.driver_transition(Transition.TRANSITION_ACTIVATE, "activate")
        try:
            print(f"  session start: {start_session(session, 60.0)}")
            session.bench_running = True
        except BringupError as error:       # still measured: timing, CPU and latency need no motion
            print(f"  session NOT started: {error}")
            session.bench_running = False
        figures = measure(session, args)
        outcome = "measured" if figures else "interrupted"
    except (BringupError, ServiceError) as error:
        outcome = f"failed: {error}"
    finally:
        codes = session.shutdown()
        if session.client is not None:
            session.client.__exit__(None, None, None)
    print(f"bench_system: {outcome}; exit codes " + ", ".join(f"{name}={code}" for name, code in codes.items()))
    if figures:
        report(figures, read_bag(run_dir), baseline_path, scaling, max_torque, period, host_period)
    if args.keep_run or not figures:
        print(f"run directory kept: {run_dir} (logs/, bag)")
    else:
        shutil.rmtree(runs_dir, ignore_errors=True)
    return figures


def compare(results: dict) -> None:
    """CPU per process of each configuration, and the defaults' as a fraction of the baseline's."""
    from swingboard_bringup.bringup import START_ORDER

    base, new = results.get("baseline"), results.get("defaults")
    print("\n== CPU per process, % of one core: baseline (1 kHz host loop) vs defaults (ratio = defaults / baseline)")
    for name in [*START_ORDER, "the bed together"]:
        def share(figures):
            if figures is None:
                return None
            if name == "the bed together":
                return sum(figures["cpu"][n] or 0.0 for n in START_ORDER)
            return figures["cpu"].get(name)
        b, n = share(base), share(new)
        ratio = f"{n / b:5.2f} x" if b and n is not None else "   -"
        print(f"  {name:<26} {'-' if b is None else f'{b * 100:6.1f} %'}  ->  {'-' if n is None else f'{n * 100:6.1f} %'}"
              f"   ratio {ratio}")
    for label, figures in results.items():
        if figures:
            load0, load1 = figures["load"]
            print(f"  load average {label}: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} -> "
                  f"{load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")


def start_session(session, timeout_sec: float) -> str:
    """Reset a latched STOP (the loaded host trips input watchdogs) until OK holds, then start.

    ``Session.wait_safety_ok`` resets once; on a host loaded by other work one reset is often not
    enough, and the bench wants a session, so it keeps resetting; every reset is counted and printed.
    """
    from swingboard_bringup.bringup import BringupError
    from swingboard_common import names
    from swingboard_msgs.msg import SafetyStatus

    deadline = time.monotonic() + timeout_sec
    ok_since, last_reset = None, 0.0
    while time.monotonic() < deadline and not session.interrupted:
        session._check_alive()
        session.client.spin_for(0.1)
        safety = session.latest.get("safety")
        if safety is None or safety.level == SafetyStatus.LEVEL_STOP:
            ok_since = None
            driver_faults = [fault.text for fault in (safety.active_faults if safety else [])
                             if fault.name == "driver_fault_flags"]
            if driver_faults:
                raise BringupError(f"driver fault latched ({driver_faults[0]}); the bench does not call "
                                   f"/driver/recover: see logs/driver.log")
            if safety is not None and safety.latched and time.monotonic() - last_reset > 1.0:
                last_reset = time.monotonic()
                session.resets = getattr(session, "resets", 0) + 1
                with contextlib.suppress(BringupError):
                    session.command(names.SAFETY_RESET, "bench_system: reset before the session")
            continue
        ok_since = ok_since or time.monotonic()
        if time.monotonic() - ok_since >= 0.5:
            with contextlib.suppress(BringupError):
                message = session.command(names.SESSION_START, "bench_system")
                session.latest.pop("session", None)        # the IDLE status from before the start
                return message
    raise BringupError(f"no session start within {timeout_sec:g} s (safety resets tried: {getattr(session, 'resets', 0)})")


def measure(session, args) -> dict | None:
    """Settle, then the window: CPU of every process, load average, session state at both ends."""
    from swingboard_bringup.bringup import BringupError
    from swingboard_msgs.msg import SessionStatus

    restarts = []

    def spin_checked(seconds: float) -> bool:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if session.interrupted:
                return False
            session._check_alive()
            session.client.spin_for(min(0.5, max(0.0, deadline - time.monotonic())))
            state = session.latest.get("session")
            if session.bench_running and state is not None and state.state in (SessionStatus.STATE_FAULTED,
                                                                               SessionStatus.STATE_IDLE):
                restarts.append((time.time_ns(), state.state_name))
                try:
                    start_session(session, 30.0)
                except BringupError as error:
                    print(f"  session restart failed, measuring on without one: {error}")
                    session.bench_running = False
        return True

    if not spin_checked(args.settle):
        return None
    pids = {node.name: node.pid for node in session.processes.nodes}
    pids["bench (bring-up client)"] = os.getpid()
    cpu0 = {name: cpu_seconds(pid) for name, pid in pids.items()}
    threads0 = {name: thread_stats(pid) for name, pid in pids.items()}
    start_ns, wall0, load0 = time.time_ns(), time.monotonic(), os.getloadavg()
    elapsed = 0.0
    while elapsed < args.duration:
        if not spin_checked(min(5.0, args.duration - elapsed)):
            return None
        elapsed = time.monotonic() - wall0
        session_state = session.latest.get("session")
        state = session_state.state_name if session_state is not None else "?"
        safety = session.latest.get("safety")
        print(f"  {elapsed:5.1f} s  session {state}, safety {'?' if safety is None else ('OK', 'WARN', 'STOP')[safety.level]}",
              flush=True)
    end_ns, wall1 = time.time_ns(), time.monotonic()
    cpu1 = {name: cpu_seconds(pid) for name, pid in pids.items()}
    threads1 = {name: thread_stats(pid) for name, pid in pids.items()}
    load1 = os.getloadavg()
    spin_checked(0.5)                      # messages stamped inside the window still in flight
    window = wall1 - wall0
    cpu = {name: (None if cpu0[name] is None or cpu1[name] is None else (cpu1[name] - cpu0[name]) / window)
           for name in pids}
    threads = {}
    for name in pids:            # per thread name: (threads, CPU share, policies); a thread gone counts 0
        by_name = {}
        for tid, (thread, seconds, policy) in threads1[name].items():
            before = threads0[name].get(tid, (thread, 0.0, policy))[1]
            count, share, policies = by_name.get(thread, (0, 0.0, set()))
            by_name[thread] = (count + 1, share + (seconds - before) / window, policies | ({policy} - {""}))
        threads[name] = by_name
    return dict(start_ns=start_ns, end_ns=end_ns, window=window, cpu=cpu, pids=pids, load=(load0, load1),
                restarts=restarts, threads=threads)


def print_threads(figures: dict, name: str, everything: bool) -> None:
    """One process's CPU per thread name, largest first (``everything``: also the threads below 0.5 %)."""
    rows = sorted(figures["threads"].get(name, {}).items(), key=lambda item: -item[1][1])
    shown = [f"{thread}{f' x{count}' if count > 1 else ''} {share * 100:.1f} %"
             + (f" ({', '.join(sorted(policies))})" if policies else "")
             for thread, (count, share, policies) in rows if everything or share >= 0.005]
    print(f"      threads: {'; '.join(shown) or 'none above 0.5 %'}")


EMULATED_DRIVE_THREADS = ("emu-",)   # the driver's threads that run the emulated drive (sim_can)
DRIVER_THREADS = ("      driver threads: 'driver-cycle' (SCHED_FIFO) runs the SYNC cycle and the CiA 402 master, "
                  "'master-can-rx' the master's CAN receive; on sim_can 'emu-drive-rx' and 'emu-drive-sup' are the "
                  "emulated drive (what a real bed's servo drive does in its own firmware, not the host's CPU); "
                  "'driver' = the main thread (executor) and the DDS threads it started")


def report(figures: dict, bag: dict, baseline_path: pathlib.Path, scaling, max_torque: float, period: float,
           host_period: float) -> None:
    from swingboard_bringup.bringup import START_ORDER
    from swingboard_common import names

    start_ns, end_ns = figures["start_ns"], figures["end_ns"]
    print(f"\n== CPU per process over {figures['window']:.1f} s (% of one core; user+sys from /proc/<pid>/stat)")
    for name, share in figures["cpu"].items():
        print(f"  {name:<34} {'gone' if share is None else f'{share * 100:6.1f} %'}   pid {figures['pids'][name]}")
        print_threads(figures, name, everything=name == "driver")
        if name == "driver":
            print(DRIVER_THREADS)
    total = sum(figures["cpu"][name] or 0.0 for name in START_ORDER)
    print(f"  {f'the bed together ({len(START_ORDER)} processes)':<34} {total * 100:6.1f} %  of one core "
          f"({os.cpu_count()} cores)")
    emulated = sum(share for thread, (_, share, _) in figures["threads"].get("driver", {}).items()
                   if thread.startswith(EMULATED_DRIVE_THREADS))
    print(f"  {'... without the emulated drive':<34} {(total - emulated) * 100:6.1f} %  (its threads "
          f"{', '.join(EMULATED_DRIVE_THREADS)}*: {emulated * 100:.1f} %, a real bed's drive firmware)")
    load0, load1 = figures["load"]
    print(f"  load average (1/5/15 min) at start {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}, at end "
          f"{load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}: the host is shared with other work")

    inside = lambda t: start_ns <= t <= end_ns
    stops = [causes for t, level, causes in bag["safety"] if level == 2 and inside(t)]
    restarts = [name for t, name in figures["restarts"] if inside(t)]
    print(f"\n== Safety and session in the window: {len(stops)} changes to STOP"
          + (f" (causes: {'; '.join(sorted(set(stops)))})" if stops else "")
          + f"; session restarted by the bench {len(restarts)} times" + (f" (after {', '.join(restarts)})" if restarts else ""))

    board, setpoint = bag[names.BOARD_STATE], bag[names.SETPOINT]
    command, controller = bag[names.TORQUE_COMMAND], bag[names.CONTROLLER_STATE]
    command["given"] = np.array([source != "controller/zero_torque" for source in command["source"]], dtype=bool)

    def in_window(data):
        return (data["stamp"] >= start_ns) & (data["stamp"] <= end_ns)

    print(f"\n== Messages stamped in the window, as recorded in the bag (one per host period of "
          f"{host_period * 1e3:g} ms would be {figures['window'] / host_period:.0f})")
    for label, data in (("board_state", board), ("setpoint", setpoint), ("torque_command", command),
                        ("controller_state", controller)):
        print(f"  {label:<18} {np.count_nonzero(in_window(data)):6d}")
    enabled = board["drive_state"][in_window(board)] == 4           # BoardState.DRIVE_OPERATION_ENABLED
    print(f"  board states with the drive in Operation enabled: {np.mean(enabled) * 100 if len(enabled) else 0:.1f} %")
    zero = np.count_nonzero(~command["given"][in_window(command)])
    print(f"  torque commands with zero torque (controller inhibited): {zero} "
          f"({zero / max(np.count_nonzero(in_window(command)), 1) * 100:.1f} %)")

    window_ns = int(MATCH_WINDOW * 1e9)
    matches = match_controller_inputs(controller, board, setpoint, window_ns)
    by_stamp = {int(s): i for i, s in enumerate(command["stamp"])}
    quantize = lambda torque: scaling.crank_torque(scaling.torque_per_mille(max(-max_torque, min(max_torque, torque))))
    applied, identifiable = match_applications(command, board, quantize, window_ns, "commanded_torque")
    measured, _ = match_applications(command, board, quantize, window_ns, "measured_torque")
    n_changes = np.count_nonzero(identifiable & in_window(command))

    rows = {k: [] for k in ("board_to_command", "setpoint_to_command", "command_to_applied", "command_to_measured",
                            "setpoint_to_measured", "board_to_measured")}
    unmatched_board = unmatched_setpoint = 0
    controller_window = in_window(controller)
    for i in np.flatnonzero(controller_window):
        c_stamp = int(controller["stamp"][i])
        b, s = matches.board[i], matches.setpoint[i]
        k = by_stamp.get(c_stamp)
        unmatched_board += b < 0
        unmatched_setpoint += s < 0
        if b >= 0:
            rows["board_to_command"].append(c_stamp - board["stamp"][b])
        if s >= 0:
            rows["setpoint_to_command"].append(c_stamp - setpoint["stamp"][s])
        if k is None:
            continue
        if applied[k] >= 0:
            rows["command_to_applied"].append(board["stamp"][applied[k]] - c_stamp)
        if measured[k] >= 0:
            m_stamp = board["stamp"][measured[k]]
            rows["command_to_measured"].append(m_stamp - c_stamp)
            if s >= 0:
                rows["setpoint_to_measured"].append(m_stamp - setpoint["stamp"][s])
            if b >= 0:
                rows["board_to_measured"].append(m_stamp - board["stamp"][b])
    given_in_window = np.count_nonzero(command["given"] & in_window(command))
    print("\n== End-to-end latency (header stamps; every node stamps with the same system clock)")
    print("  matching: a ControllerState to the (BoardState, TherapySetpoint) pair whose float64 difference is its "
          "board_angle_error exactly; its TorqueCommand by the same stamp; the BoardState that applied "
          "(commanded_torque) / measured (measured_torque = drive's 0x6077) a command by its per-mille torque, for "
          f"commands changing the torque to a value no other change within {MATCH_WINDOW * 1e3:.0f} ms has")
    print(f"  controller states in window {np.count_nonzero(controller_window)}: board state unmatched or "
          f"ambiguous {unmatched_board}, setpoint unmatched or ambiguous {unmatched_setpoint} (a hold repeats a setpoint)")
    print(f"  torque commands giving torque {given_in_window}: applied found {len(rows['command_to_applied'])}, "
          f"measured found {len(rows['command_to_measured'])} of {n_changes} identifiable torque changes "
          f"(the rest: replaced before a cycle took them, or not received)")
    labels = {
        "board_to_command": "board state k -> torque command from it",
        "setpoint_to_command": "setpoint -> torque command using it",
        "command_to_applied": "torque command -> board state applying it",
        "command_to_measured": "torque command -> board state measuring it",
        "setpoint_to_measured": "setpoint -> measured state (the chain)",
        "board_to_measured": "board state k -> state measuring the reaction",
    }
    for key, label in labels.items():
        print(f"  {label:<46} {percentiles_ms(rows[key])}")
    print("  transport, header stamp -> DDS reception at the recorder (a further subscriber):")
    for label, data in (("board_state", board), ("setpoint", setpoint), ("torque_command", command)):
        mask = in_window(data)
        print(f"    {label:<44} {percentiles_ms(data['received'][mask] - data['stamp'][mask])}")

    print(f"\n== Control cycles on time (an interval within 1.5 periods is on time; a longer one counts "
          f"round(interval / period) - 1 missed periods): BoardState every host period ({host_period * 1e3:g} ms), "
          f"the bare loop every {period * 1e3:g} ms (the drive's SYNC period)")
    driver = cycle_figures(board["stamp"][in_window(board)], host_period)
    print_cycles(f"driver (BoardState stamps, {host_period * 1e3:g} ms)", driver, host_period)
    baseline = None
    if baseline_path.exists():
        ticks = np.load(baseline_path)
        baseline = cycle_figures(ticks[(ticks >= start_ns) & (ticks <= end_ns)], period)
        print_cycles("bare sleep loop (baseline process)", baseline, period)
    else:
        print("  bare sleep loop: no data (the baseline process did not write its ticks)")
    if baseline and baseline.get("on_time") and driver.get("intervals"):
        print(f"  ratio driver / bare loop on-time fraction: {driver['on_time'] / baseline['on_time']:.3f}")
    timing = [(t, values) for t, values in bag["driver_timing"] if start_ns <= t <= end_ns + 1_000_000_000]
    if len(timing) >= 2:
        first, last = timing[0][1], timing[-1][1]
        cycles = int(float(last["cycles"]) - float(first["cycles"]))
        skipped = int(float(last["skipped"]) - float(first["skipped"]))
        seconds = (timing[-1][0] - timing[0][0]) / 1e9
        print(f"  driver's own counters (/diagnostics over {seconds:.1f} s): {cycles} cycles run, {skipped} periods "
              f"skipped ({cycles / (cycles + skipped) * 100 if cycles + skipped else 0:.2f} % run); its last 2 s: "
              f"{float(last['on_time_fraction']) * 100:.1f} % started < half a period late, lateness p99 "
              f"{float(last['lateness_p99']) * 1e3:.2f} ms, work p99 {float(last['work_p99']) * 1e6:.0f} us")
        every = max(1, round(host_period / period))
        print(f"  board states in the bag for the window: {np.count_nonzero(in_window(board))}, cycles the driver ran "
              f"in it ~{cycles * figures['window'] / seconds:.0f}, one board state every {every}: "
              f"~{cycles * figures['window'] / seconds / every:.0f} (a difference = messages the recorder lost, "
              f"or host periods the driver skipped)")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = _parser().parse_args(argv)
    if args.sleep_loop:
        return sleep_loop(args.sleep_loop, args.priority)
    reexec_under_env_sh(__file__, ENV_MARKER, argv)
    from swingboard_common.domains import reserve_domain_id

    with reserve_domain_id(DOMAIN_IDS) as domain_id:
        os.environ["ROS_DOMAIN_ID"] = str(domain_id)       # before rclpy starts, for this process and the nodes
        if not args.baseline:
            return 0 if run(args, domain_id) else 1
        results = {"baseline": run(args, domain_id, "baseline"), "defaults": run(args, domain_id, "defaults")}
        compare(results)
        return 0 if all(results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
