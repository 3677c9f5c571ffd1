"""Whole bed, per drive mode: board tracking over a default head session, and the board holding
its position through a 0.3 s stall of the controller process (SIGSTOP ... SIGCONT).

For each drive mode (``driver:drive_mode`` csp, cst) it brings the bed up with the bring-up's own
pieces (``swingboard_bringup.bringup.Session``: every node its own process, the simulated bed on
sim_can in lockstep, the config/<node>.yaml values) on a ROS domain of its own (226-229) and runs:

* **tracking**: the default head session (``--cycles 2``, the shipped profile); the board tracking
  error is the controller's ``ControllerState.board_angle_error`` (setpoint board angle minus the
  measured one, the same instant) over every step with torque given, from the session's start to
  its end. Prints RMS and max (deg) and how the session ended.
* **stall**: the same session; 10 s of bed time into it (mid-swing) the controller process is stopped with
  SIGSTOP for 0.3 s of the bed's (simulated) time, then SIGCONT. The driver runs with
  ``lockstep_stall_limit`` 0.05 s (wall clock), so simulated time goes on without the stalled
  controller, as a late host on the bed. Prints the board's largest excursion from where it was
  when the stall began (deg, over the stall and 0.2 s after it), the drive state, and every safety
  STOP cause seen from the stall on, split into motion-caused (codes 100-106, 220-222) and others
  (e.g. the monitor's torque-command watchdog 402).

The load average (1 min) is printed with every figure. Usage:
    .venv/bin/python bench/bench_drive_modes.py [--modes csp cst] [--runs tracking stall]
        [--set NODE:NAME:=VALUE ...]
A benchmark only: nothing here is a test.
"""
from __future__ import annotations

import argparse
import math
import os
import pathlib
import signal
import sys
import time

from session_runner import bench_domain, reexec_under_env_sh, run_session

ROOT = pathlib.Path(__file__).resolve().parents[1]
ENV_MARKER = "SWINGBOARD_BENCH_DRIVE_MODES_ENV"
DOMAIN_IDS = range(226, 230)         # <= 232 (Fast DDS port arithmetic); bench_lockstep takes 230-232
STALL = 0.3                     # s of bed time
STALL_LIMIT = 0.05              # s wall clock: lockstep goes on without the stalled controller
AFTER = 0.2                     # s after the stall still counted in the hold excursion
STALL_AT = 10.0                 # s of bed time into the session (mid-swing of the first cycle)
MOTION_CODES = set(range(100, 107)) | {220, 221, 222}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--modes", nargs="+", default=["csp", "cst"], choices=["csp", "cst", "csv"])
    parser.add_argument("--runs", nargs="+", default=["tracking", "stall"], choices=["tracking", "stall"])
    parser.add_argument("--cycles", type=int, default=2)
    parser.add_argument("--realtime-factor", type=float, default=0.0,
                        help="what the driver paces to (default 0: as fast as possible; the stall is timed "
                             "in the bed's simulated time either way)")
    parser.add_argument("--set", action="append", default=[], metavar="NODE:NAME:=VALUE")
    return parser


def load() -> str:
    return f"{os.getloadavg()[0]:.2f}"


def _stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def run_once(args, mode: str, kind: str, runs_dir: pathlib.Path) -> bool:
    from swingboard_common import names
    from swingboard_common.qos import CONTROL, STATUS
    from swingboard_msgs.msg import BoardState, ControllerState, SafetyStatus, SessionStatus

    run_dir = runs_dir / f"{mode}-{kind}"
    run_dir.mkdir()
    stall = kind == "stall"
    sets = [f"driver:drive_mode:={mode}", *args.set] + ([f"driver:lockstep_stall_limit:={STALL_LIMIT}"]
                                                         if stall else [])
    cli = ["--cycles", str(args.cycles), "--no-report", "--realtime-factor", str(args.realtime_factor),
           *[x for entry in sets for x in ("--set", entry)]]
    errors: list[tuple[float, float]] = []
    boards: list[tuple[float, float, int]] = []
    stops: list[tuple[float, list]] = []
    window = {"start": None, "end": None}
    stalled = {"at": None, "wall": 0.0}
    loads = {"start": load()}

    def on_controller(message):
        if not message.zero_torque_reason:
            errors.append((_stamp(message.header), message.board_angle_error))

    def on_board(message):
        boards.append((_stamp(message.header), message.board_angle, message.drive_state))

    def on_safety(message):
        if message.level == SafetyStatus.LEVEL_STOP:
            stops.append((_stamp(message.header), [(f.code, f.name) for f in message.active_faults]))

    def on_up(session):
        node = session.client.node
        node.create_subscription(ControllerState, names.CONTROLLER_STATE, on_controller, CONTROL)
        node.create_subscription(SafetyStatus, names.SAFETY_STATUS, on_safety, STATUS)
        if stall:
            node.create_subscription(BoardState, names.BOARD_STATE, on_board, CONTROL)
        session.command(names.SESSION_START, f"bench_drive_modes: {mode}")

    def on_start(session):
        window["start"], loads["start"] = session.now(), load()

    def on_tick(session, status):
        moving = status.state in (SessionStatus.STATE_WARMUP, SessionStatus.STATE_RUNNING)
        if stall and stalled["at"] is None and moving and session.now() >= window["start"] + STALL_AT:
            controller = session.processes.get(names.CONTROLLER).process
            stalled["at"], wall = session.now(), time.monotonic()
            os.kill(controller.pid, signal.SIGSTOP)
            try:
                while session.now() < stalled["at"] + STALL and time.monotonic() - wall < 30.0:
                    session.client.spin_for(0.01)
            finally:
                os.kill(controller.pid, signal.SIGCONT)
            stalled["wall"] = time.monotonic() - wall
        if stall and stalled["at"] is not None and session.now() > stalled["at"] + STALL + 2.0:
            return f"stall seen, session {status.state_name}"
        return None

    def on_end(session, outcome):
        window["end"] = session.now()
        if outcome == "faulted":
            session.spin_until_time(session.now() + 0.5, timeout_sec=5.0)

    outcome = run_session(cli, run_dir, on_up, on_start, on_tick, on_end)
    load_start, stall_at, stall_wall = loads["start"], stalled["at"], stalled["wall"]
    load_end = load()
    label = f"  {mode:4s} {kind:8s}"
    if window["start"] is None or window["end"] is None:
        print(f"{label}: {outcome}; load average {load_start} -> {load_end}")
        return False
    seen = [e for t, e in errors if window["start"] <= t <= window["end"]]
    if stall and stall_at is not None:
        during = [(t, b, s) for t, b, s in boards if stall_at <= t <= stall_at + STALL + AFTER]
        base = during[0][1] if during else math.nan
        excursion = max((abs(b - base) for _, b, _ in during), default=math.nan)
        states = sorted({s for _, _, s in during})
        later = [(t, causes) for t, causes in stops if t >= stall_at]
        motion = sorted({c for _, causes in later for c in causes if c[0] in MOTION_CODES})
        other = sorted({c for _, causes in later for c in causes if c[0] not in MOTION_CODES})
        first = f"first STOP at +{later[0][0] - stall_at:.3f} s" if later else "no STOP"
        print(f"{label}: {outcome}; stall {STALL:g} s of bed time from t = {stall_at:.3f} s "
              f"({stall_wall:.2f} s wall): board excursion {math.degrees(excursion):.3f} deg "
              f"(goal < 0.5); drive states {states}; {first}; motion-caused STOP causes: "
              f"{motion or 'none'}; other STOP causes: {other or 'none'}; load average {load_start} -> {load_end}")
    else:
        rms = math.degrees(math.sqrt(sum(e * e for e in seen) / len(seen))) if seen else math.nan
        worst = math.degrees(max(map(abs, seen))) if seen else math.nan
        motion = sorted({c for _, causes in stops for c in causes if c[0] in MOTION_CODES})
        print(f"{label}: {outcome}; board tracking RMS {rms:.4f} deg, max {worst:.4f} deg over "
              f"{len(seen)} steps ({window['end'] - window['start']:.1f} s of bed time; goal RMS < 0.1 deg in csp); "
              f"motion-caused STOP causes: {motion or 'none'}; load average {load_start} -> {load_end}")
    return outcome == "completed" or outcome.startswith("stall seen")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    reexec_under_env_sh(__file__, ENV_MARKER, argv)
    args = _parser().parse_args(argv)
    with bench_domain(DOMAIN_IDS, "bench_drive_modes") as (domain_id, runs_dir):
        print(f"bench_drive_modes: ROS_DOMAIN_ID={domain_id}, {os.cpu_count()} CPUs, load average {load()}, "
              f"{args.cycles} cycle(s) of the default head session, extra {args.set or 'none'}")
        for mode in args.modes:
            for kind in args.runs:
                run_once(args, mode, kind, runs_dir)
    return 0


if __name__ == "__main__":
    sys.exit(main())
