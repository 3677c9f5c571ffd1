"""Simulated bed in lockstep: real-time factor achieved and the bed's CPU per simulated second.

For each backend (plant, sim_can) and each load (quiet; two busy processes beside it,
``python3 -c "while True: pass"``, started and ended here by PID) it runs one short head session
with the bring-up's own pieces (``swingboard_bringup.bringup.Session``: every node its own process,
``use_sim_time`` on the driver's /clock, the session starting by itself at simulated t = 0.5 s) on
a ROS domain of its own (230-232), and prints over the session (start to end):

  * the real-time factor achieved: simulated s / wall-clock s (the driver paces to
    ``--realtime-factor``; 0 = as fast as the host allows, the default here),
  * CPU seconds of the bed's processes (user + sys, /proc/<pid>/stat) per simulated second, in all
    and per node,
  * the load average (1, 5, 15 min, as ``uptime`` prints it) at the start and the end of the window.

Usage: .venv/bin/python bench/bench_lockstep.py [--backends plant sim_can] [--loads quiet busy]
       [--realtime-factor 0] [--set NODE:NAME:=VALUE ...]
A benchmark only: nothing here is a test; the figures depend on the host's load.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import signal
import subprocess
import sys
import time

from session_runner import bench_domain, cpu_seconds, load, reexec_under_env_sh, run_session

ROOT = pathlib.Path(__file__).resolve().parents[1]
ENV_MARKER = "SWINGBOARD_BENCH_LOCKSTEP_ENV"
DOMAIN_IDS = range(230, 233)
SESSION = ["trajectory_generator:flexion_deg:=8.0", "trajectory_generator:extension_deg:=8.0",
           "trajectory_generator:board_speed_deg_s:=8.0", "trajectory_generator:hold_flexion:=0.3",
           "trajectory_generator:hold_extension:=0.3"]
BUSY = "while True: pass"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--backends", nargs="+", default=["plant", "sim_can"], choices=["plant", "sim_can"])
    parser.add_argument("--loads", nargs="+", default=["quiet", "busy"], choices=["quiet", "busy"])
    parser.add_argument("--realtime-factor", type=float, default=0.0,
                        help="what the driver paces to (default 0: as fast as the host allows)")
    parser.add_argument("--cycles", type=int, default=1, help="therapy cycles per session (default 1)")
    parser.add_argument("--set", action="append", default=[], metavar="NODE:NAME:=VALUE")
    return parser


def snapshot(session) -> dict:
    return {"wall": time.monotonic(), "sim": session.clock_samples[-1][1] if session.clock_samples else 0.0,
            "load": load(), "cpu": {node.name: cpu_seconds(node.process.pid) for node in session.processes.nodes}}


def run_once(args, backend: str, busy: bool, runs_dir: pathlib.Path) -> dict | None:
    run_dir = runs_dir / f"{backend}-{'busy' if busy else 'quiet'}"
    run_dir.mkdir()
    cli = ["--backend", backend, "--cycles", str(args.cycles), "--start-at", "0.5",
           "--realtime-factor", str(args.realtime_factor), "--no-report",
           *[x for entry in SESSION + args.set for x in ("--set", entry)]]
    burners = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(2 if busy else 0)]
    window = {}
    try:
        outcome = run_session(cli, run_dir, on_start=lambda session: window.update(start=snapshot(session)),
                              on_end=lambda session, outcome: window.update(end=snapshot(session))
                              if outcome == "completed" else None)
    finally:
        for burner in burners:               # only the processes started here, by PID
            burner.send_signal(signal.SIGTERM)
            burner.wait(timeout=5)
    start, end = window.get("start"), window.get("end")
    if start is None or end is None:
        print(f"  {backend:8s} {'busy' if busy else 'quiet':5s}: {outcome}")
        return None
    sim, wall = end["sim"] - start["sim"], end["wall"] - start["wall"]
    cpu = {name: end["cpu"][name] - start["cpu"][name] for name in start["cpu"]
           if start["cpu"][name] is not None and end["cpu"][name] is not None}
    total = sum(cpu.values())
    print(f"  {backend:8s} {'busy' if busy else 'quiet':5s}: {outcome}; realtime factor {sim / wall:.2f} "
          f"({sim:.2f} simulated s in {wall:.2f} s); bed CPU {total / sim:.2f} s per simulated s "
          f"({total / wall * 100:.0f} % of one core); load average {start['load']} -> {end['load']}")
    print("           per node, CPU s per simulated s: "
          + ", ".join(f"{name} {value / sim:.3f}" for name, value in cpu.items()))
    return {"rtf": sim / wall, "cpu_per_sim_s": total / sim}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    reexec_under_env_sh(__file__, ENV_MARKER, argv)
    args = _parser().parse_args(argv)
    with bench_domain(DOMAIN_IDS, "bench_lockstep") as (domain_id, runs_dir):
        print(f"bench_lockstep: ROS_DOMAIN_ID={domain_id}, {os.cpu_count()} CPUs, load average {load()}, "
              f"realtime factor asked {args.realtime_factor:g} (0 = as fast as possible), "
              f"{args.cycles} cycle(s) of {', '.join(SESSION + args.set)}")
        results = [run_once(args, backend, load_name == "busy", runs_dir)
                   for backend in args.backends for load_name in args.loads]
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main())
