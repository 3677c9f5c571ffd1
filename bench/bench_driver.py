"""Benchmark: the driver's 1 kHz cycle over sim_can (the real CiA 402 master on a python-can
virtual bus to the emulated drive with swingboard_dynamics.Plant), next to a bare sleep loop
measured in the same run under the same scheduling.

Prints, per run, the fraction of cycles on time (started less than half a period late) of both
loops (the target: the driver's >= 95 % of the bare loop's), start lateness, cycle work p50/p99
(one master cycle, plus the board kinematics every ``--host-every`` cycles as the node computes
them for its BoardState; ROS publishing is not included), frames/s, bus load, and the CPU of
every thread of this process over the run's window (user+sys from /proc/self/task/<tid>/stat),
each labelled: the master's threads are the host's CPU; the emulated drive's threads (its CAN
receive thread, which runs the drive law and the plant on SYNC, and its supervision thread) stand
for the servo drive's firmware on a real bed and are not the host's CPU.

    .venv/bin/python bench/bench_driver.py [seconds_per_run] [realtime_priority] [cpu]
        [--mode csp|cst] [--host-every N] [--runs N] [--profile FILE]

``--profile FILE`` also runs ``--profile-cycles`` cycles under cProfile, stepped in one thread as
the lockstep steps them (Python 3.12's cProfile cannot take the wall-time run's threads apart),
prints the top functions and writes FILE for pstats.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import math
import os
import pathlib
import pstats
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
for package in ("swingboard_driver", "swingboard_dynamics"):
    sys.path.insert(0, str(ROOT / "src" / package))

from swingboard_driver.backends import BackendOptions, dynamics_plant_factory, open_stack  # noqa: E402
from swingboard_driver.board import board_kinematics  # noqa: E402
from swingboard_driver.can_link import LinkSettings  # noqa: E402
from swingboard_driver.cia402 import (MODE_CYCLIC_SYNCHRONOUS_POSITION, MODE_CYCLIC_SYNCHRONOUS_TORQUE,  # noqa: E402
                                      DriveState)
from swingboard_driver.cyclic import CyclicRunner  # noqa: E402
from swingboard_driver.master import CycleInput, DriveMaster, Supervision  # noqa: E402
from swingboard_driver.units import DriveScaling  # noqa: E402
from thread_cpu import cpu_by_thread, lines as cpu_lines, thread_stats  # noqa: E402

PERIOD = 0.001
EDS = str(ROOT / "config" / "eds" / "swingboard_drive.eds")
def bare_loop(seconds: float, priority: int, cpu: int) -> dict:
    runner = CyclicRunner(lambda now: None, PERIOD, realtime_priority=priority, realtime_cpu=cpu)
    runner.start()
    time.sleep(seconds)
    runner.stop()
    return dict(runner.stats.summary(), realtime_error=runner.realtime_error)


def make_bed(mode: int, priority: int = 0, cpu: int = -1):
    """(stack, master, dynamics, linkage, csp) of a sim_can bed as the bench runs it."""
    scaling = DriveScaling(131072, 10.0, 1.27)
    csp = mode == MODE_CYCLIC_SYNCHRONOUS_POSITION
    settings = LinkSettings(max_torque_per_mille=scaling.torque_per_mille(34.0), mode=mode,
                            following_error_window=0.1 if csp else 0.0, following_error_timeout=0.02)
    make_plant = dynamics_plant_factory("", -1.0, 0.0)
    dynamics, linkage = make_plant.dynamics, make_plant.dynamics.linkage
    stack = open_stack(BackendOptions(backend="sim_can", eds_path=EDS, realtime_priority=priority, realtime_cpu=cpu),
                       settings, scaling, make_plant)
    stack.link.configure()
    # Generous stale limit: the bench measures timing; a host stall must not end the run.
    master = DriveMaster(stack.link, scaling, Supervision(stale_fault_cycles=1000, heartbeat_timeout=1.0), PERIOD,
                         mode=mode)
    return stack, master, dynamics, linkage, csp


def host_step(master, dynamics, linkage, csp: bool, host_every: int):
    """``step(now)``: the cycle the node runs (a master cycle; a host command and the board
    kinematics every ``host_every`` cycles), and its state dict."""
    state = dict(cycles=0, serial=0, start=None, angle=0.0, command=CycleInput(), longest=0)

    def step(now):
        # The host: a new command every host_every cycles (CSP: a slow +-0.2 rad swing about the
        # start with its velocity and the gravity torque as feed-forward; CST: gravity + 0.2 N*m).
        if state["cycles"] % host_every == 0:
            if state["start"] is None:
                state["start"], state["angle0"] = now, state["angle"]
            t = now - state["start"]
            target = state["angle0"] + 0.2 * math.sin(2.0 * math.pi * 0.25 * t)
            velocity = 0.2 * 2.0 * math.pi * 0.25 * math.cos(2.0 * math.pi * 0.25 * t)
            state["serial"] += 1
            state["command"] = CycleInput(
                torque=dynamics.gravity_torque(target if csp else state["angle"]) + (0.0 if csp else 0.2),
                torque_allowed=True, inhibit_flags=0, stop_category=None,
                target_crank_angle=target if csp else None, target_crank_velocity=velocity if csp else 0.0,
                command_serial=state["serial"])
        output = master.cycle(now, state["command"])
        state["angle"] = output.crank_angle
        state["longest"] = max(state["longest"], output.stale_cycles)
        if state["cycles"] % host_every == 0:
            board_kinematics(linkage, output.crank_angle, output.crank_velocity, output.crank_acceleration)
        state["cycles"] += 1

    return step, state


def driver_loop(seconds: float, priority: int, cpu: int, mode: int, host_every: int) -> dict:
    stack, master, dynamics, linkage, csp = make_bed(mode, priority, cpu)
    drive = stack.emulator.model
    step, state = host_step(master, dynamics, linkage, csp, host_every)
    master.request("enable")
    runner = CyclicRunner(step, PERIOD, realtime_priority=priority, realtime_cpu=cpu)
    runner.start()
    deadline = time.monotonic() + 2.0
    while drive.state != DriveState.OPERATION_ENABLED and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.2)                                     # the first host commands joined
    link = stack.link
    frames0, bits0, t0 = link.frames_sent + link.frames_received, link.bits, time.monotonic()
    threads0, process0 = thread_stats(), os.times()
    runner.stats = type(runner.stats)(PERIOD)          # measure from here on
    state["longest"] = 0
    time.sleep(seconds)
    elapsed = time.monotonic() - t0
    threads1, process1 = thread_stats(), os.times()
    summary = runner.stats.summary()
    summary["frames_per_s"] = (link.frames_sent + link.frames_received - frames0) / elapsed
    summary["bus_load"] = (link.bits - bits0) / elapsed / 1e6
    summary["faults"] = master.faults.texts()
    summary["longest_tpdo_gap"] = state["longest"]
    summary["drive_state"] = drive.state.name
    summary["realtime_error"] = runner.realtime_error
    summary["cpu"] = cpu_by_thread(threads0, threads1, elapsed)
    summary["cpu_process"] = ((process1.user - process0.user) + (process1.system - process0.system)) / elapsed * 100
    runner.stop()
    stack.close()
    return summary


def component_times(cycles: int, mode: int, host_every: int) -> dict:
    """CPU per cycle (time.thread_time, no profiler) of the parts of a cycle stepped in ONE thread
    as the lockstep steps them: the master's cycle with the host command and kinematics (its
    frames sent on the virtual bus), the emulated drive's step (it takes RPDOs and SYNC, runs the
    drive law and the plant, sends its TPDOs) and the master's decoding of the TPDOs."""
    stack, master, dynamics, linkage, csp = make_bed(mode)
    step, _ = host_step(master, dynamics, linkage, csp, host_every)
    master.request("enable")
    now = 0.0
    stack.begin_lockstep(now)
    for _ in range(300):
        now += PERIOD
        step(now)
        stack.after_cycle(now)
    emulator, link = stack.emulator, stack.link
    clock = time.thread_time_ns
    spent = dict(master=0, drive=0, decode=0)
    for _ in range(cycles):
        now += PERIOD
        t0 = clock()
        step(now)
        t1 = clock()
        emulator.step(now)
        t2 = clock()
        link.poll(now)
        t3 = clock()
        spent["master"] += t1 - t0
        spent["drive"] += t2 - t1
        spent["decode"] += t3 - t2
    state = emulator.model.state.name
    stack.end_lockstep()
    stack.close()
    result = {key: value / cycles / 1000.0 for key, value in spent.items()}
    result["drive_state"] = state
    return result


def print_components(r: dict, cycles: int, host_every: int):
    print(f"\n== CPU per cycle, {cycles} cycles stepped in one thread (time.thread_time, no profiler; drive "
          f"{r['drive_state']}):\n"
          f"  master cycle, host command, kinematics every {host_every} (frames sent)  {r['master']:6.1f} us  (host)\n"
          f"  master decoding the TPDOs                                         {r['decode']:6.1f} us  (host)\n"
          f"  emulated drive: RPDOs + SYNC taken, drive law, plant, TPDOs sent {r['drive']:6.1f} us  "
          f"(the drive's firmware on a real bed)")


# Where a function's own time belongs: the emulated drive (firmware on a real bed) or the host.
DRIVE_FILES = ("emulator.py", "drive_model.py", "emulated_od.py", "swingboard_dynamics")


def profile_cycles(cycles: int, mode: int, host_every: int, path: str, top: int = 25):
    """cProfile of ``cycles`` cycles stepped in ONE thread as the lockstep does (master cycle, then
    the emulated drive takes the frames and answers, then the master decodes them), as fast as it
    goes: cProfile of Python 3.12 cannot profile the threads of the wall-time run separately."""
    stack, master, dynamics, linkage, csp = make_bed(mode)
    step, _ = host_step(master, dynamics, linkage, csp, host_every)
    master.request("enable")
    now = 0.0
    stack.begin_lockstep(now)
    for _ in range(300):                                # to Operation enabled, first commands joined
        now += PERIOD
        step(now)
        stack.after_cycle(now)
    profile = cProfile.Profile()
    started = time.thread_time()
    profile.enable()
    for _ in range(cycles):
        now += PERIOD
        step(now)
        stack.after_cycle(now)
    profile.disable()
    cpu = time.thread_time() - started
    drive_state = stack.emulator.model.state.name
    stack.end_lockstep()
    stack.close()
    stats = pstats.Stats(profile, stream=io.StringIO())
    stats.dump_stats(path)
    own = {"drive": 0.0, "host": 0.0}
    for (filename, _, _), (_, _, tottime, _, _) in stats.stats.items():
        own["drive" if any(name in filename for name in DRIVE_FILES) else "host"] += tottime
    total = sum(own.values()) or 1.0
    print(f"\n== cProfile of {cycles} cycles in one thread (lockstep stepping, drive {drive_state}; {path}): "
          f"{cpu / cycles * 1e6:.0f} us CPU per cycle under the profiler; own time in the emulated drive's "
          f"modules ({', '.join(DRIVE_FILES)}) {own['drive'] / total * 100:.0f} %, the rest (master, link, "
          f"python-can, canopen, the node's kinematics) {own['host'] / total * 100:.0f} %")
    for order in ("tottime", "cumulative"):
        stream = io.StringIO()
        pstats.Stats(profile, stream=stream).sort_stats(order).print_stats(top)
        text = stream.getvalue()
        print(f"-- sorted by {order}\n" + text[text.find("   ncalls"):].rstrip())


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("seconds", nargs="?", type=float, default=5.0, help="s per run")
    parser.add_argument("priority", nargs="?", type=int, default=40, help="SCHED_FIFO priority (0 = normal)")
    parser.add_argument("cpu", nargs="?", type=int, default=-1, help="pin the 1 kHz threads to this CPU")
    parser.add_argument("--mode", choices=("csp", "cst"), default="csp", help="drive mode (the bed's default: csp)")
    parser.add_argument("--host-every", type=int, default=4,
                        help="cycles per host command and board kinematics (control_period / cycle_period)")
    parser.add_argument("--runs", type=int, default=2, help="interleaved runs of each loop")
    parser.add_argument("--profile", default="", help="FILE: also cProfile the cycles in one thread (pstats file)")
    parser.add_argument("--profile-cycles", type=int, default=5000)
    parser.add_argument("--components", type=int, default=5000, metavar="CYCLES",
                        help="also time the parts of CYCLES cycles stepped in one thread (0 = no)")
    args = parser.parse_args()
    mode = MODE_CYCLIC_SYNCHRONOUS_POSITION if args.mode == "csp" else MODE_CYCLIC_SYNCHRONOUS_TORQUE
    print(f"bench_driver: load average at start {' '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)
    bare, driver = [], []
    for _ in range(args.runs):                          # interleaved: host load drifts
        bare.append(bare_loop(args.seconds, args.priority, args.cpu))
        driver.append(driver_loop(args.seconds, args.priority, args.cpu, mode, args.host_every))
    if not args.runs:
        return finish(args, mode)
    on_bare = sum(r["on_time_fraction"] for r in bare) / len(bare)
    on_driver = sum(r["on_time_fraction"] for r in driver) / len(driver)
    refused = [r["realtime_error"] for r in bare + driver if r["realtime_error"]]
    policy = "normal scheduling" if not args.priority else (
        f"SCHED_FIFO {args.priority} REFUSED: {refused[0]}" if refused else f"SCHED_FIFO priority {args.priority}")
    pinning = f", pinned to CPU {args.cpu}" if args.cpu >= 0 else ""
    print(f"bench_driver: 1 kHz, {args.seconds:g} s x {args.runs} runs each, both loops under {policy}{pinning}; "
          f"drive mode {args.mode}, a host command and board kinematics every {args.host_every} cycles")
    for name, runs in (("bare sleep loop", bare), ("driver cycle over sim_can", driver)):
        for i, r in enumerate(runs):
            line = (f"  {name:26s} run {i + 1}: on time {r['on_time_fraction'] * 100:6.2f} %, "
                    f"lateness p50 {r['lateness_p50'] * 1e6:6.0f} us p99 {r['lateness_p99'] * 1e6:7.0f} us "
                    f"max {r['lateness_max'] * 1e3:6.1f} ms, skipped {r['skipped']}")
            if "frames_per_s" in r:
                indent = " " * 36
                line += (f"\n{indent}work p50 {r['work_p50'] * 1e6:5.0f} us p99 {r['work_p99'] * 1e6:5.0f} us, "
                         f"{r['frames_per_s']:.0f} frames/s, bus load {r['bus_load'] * 100:.1f} % of 1 Mbit/s, "
                         f"longest TPDO gap {r['longest_tpdo_gap']} cycles, drive {r['drive_state']}, "
                         f"faults {r['faults'] or 'none'}\n" + "\n".join(cpu_lines(r["cpu"], indent))
                         + f"\n{indent}(process total from os.times(): {r['cpu_process']:.1f} %)")
            print(line)
    ratio = on_driver / on_bare if on_bare else float("nan")
    print(f"  on-time fraction: driver {on_driver * 100:.2f} % / bare {on_bare * 100:.2f} % = {ratio * 100:.1f} % "
          f"(target >= 95 %): {'PASS' if ratio >= 0.95 else 'FAIL'}")
    finish(args, mode)


def finish(args, mode: int):
    if args.components:
        print_components(component_times(args.components, mode, args.host_every), args.components, args.host_every)
    if args.profile:
        profile_cycles(args.profile_cycles, mode, args.host_every, args.profile)
    print(f"bench_driver: load average at end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
