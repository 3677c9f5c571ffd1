"""Benchmark: the driver's 1 kHz cycle over sim_can (the real CiA 402 master on a python-can
virtual bus to the emulated drive with swingboard_dynamics.Plant), next to a bare sleep loop
measured in the same run under the same scheduling.

Prints cycle work p50/p99 (master cycle + board kinematics, what the node does each cycle besides
publishing), start lateness, frames/s, bus load, and the fraction of cycles on time (started
less than half a period late) of both loops; the target is >= 95 % of the bare loop's fraction.

    .venv/bin/python bench/bench_driver.py [seconds_per_run] [realtime_priority] [cpu]
"""
from __future__ import annotations

import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
for package in ("swingboard_driver", "swingboard_dynamics"):
    sys.path.insert(0, str(ROOT / "src" / package))

from swingboard_driver.backends import BackendOptions, dynamics_plant_factory, open_stack  # noqa: E402
from swingboard_driver.board import board_kinematics  # noqa: E402
from swingboard_driver.can_link import LinkSettings  # noqa: E402
from swingboard_driver.cia402 import DriveState  # noqa: E402
from swingboard_driver.cyclic import CyclicRunner  # noqa: E402
from swingboard_driver.master import CycleInput, DriveMaster, Supervision  # noqa: E402
from swingboard_driver.units import DriveScaling  # noqa: E402

PERIOD = 0.001
EDS = str(ROOT / "config" / "eds" / "swingboard_drive.eds")


def bare_loop(seconds: float, priority: int, cpu: int) -> dict:
    runner = CyclicRunner(lambda now: None, PERIOD, realtime_priority=priority, realtime_cpu=cpu)
    runner.start()
    time.sleep(seconds)
    runner.stop()
    return dict(runner.stats.summary(), realtime_error=runner.realtime_error)


def driver_loop(seconds: float, priority: int, cpu: int) -> dict:
    scaling = DriveScaling(131072, 10.0, 1.27)
    settings = LinkSettings(max_torque_per_mille=scaling.torque_per_mille(34.0))
    make_plant = dynamics_plant_factory("", -1.0, 0.0)
    dynamics, linkage = make_plant.dynamics, make_plant.dynamics.linkage
    stack = open_stack(BackendOptions(backend="sim_can", eds_path=EDS, realtime_priority=priority, realtime_cpu=cpu),
                       settings, scaling, make_plant)
    stack.link.configure()
    # Generous stale limit: the bench measures timing; a host stall must not end the run.
    master = DriveMaster(stack.link, scaling, Supervision(stale_fault_cycles=1000, heartbeat_timeout=1.0), PERIOD)
    drive = stack.emulator.model

    def step(now):
        output = master.cycle(now, CycleInput(torque=dynamics.gravity_torque(output_angle[0]) + 0.2,
                                              torque_allowed=True, inhibit_flags=0, stop_category=None))
        output_angle[0] = output.crank_angle
        longest[0] = max(longest[0], output.stale_cycles)
        board_kinematics(linkage, output.crank_angle, output.crank_velocity, output.crank_acceleration)

    output_angle = [0.0]
    longest = [0]                                       # longest run of cycles without a TPDO pair
    master.request("enable")
    runner = CyclicRunner(step, PERIOD, realtime_priority=priority, realtime_cpu=cpu)
    runner.start()
    deadline = time.monotonic() + 2.0
    while drive.state != DriveState.OPERATION_ENABLED and time.monotonic() < deadline:
        time.sleep(0.01)
    link = stack.link
    frames0, bits0, t0 = link.frames_sent + link.frames_received, link.bits, time.monotonic()
    runner.stats = type(runner.stats)(PERIOD)          # measure from here on
    longest[0] = 0
    time.sleep(seconds)
    elapsed = time.monotonic() - t0
    summary = runner.stats.summary()
    summary["frames_per_s"] = (link.frames_sent + link.frames_received - frames0) / elapsed
    summary["bus_load"] = (link.bits - bits0) / elapsed / 1e6
    summary["faults"] = master.faults.texts()
    summary["longest_tpdo_gap"] = longest[0]
    summary["drive_state"] = drive.state.name
    summary["realtime_error"] = runner.realtime_error
    runner.stop()
    stack.close()
    return summary


def main():
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0
    priority = int(sys.argv[2]) if len(sys.argv) > 2 else 40
    cpu = int(sys.argv[3]) if len(sys.argv) > 3 else -1
    bare, driver = [], []
    for _ in range(2):                                  # interleaved: host load drifts
        bare.append(bare_loop(seconds, priority, cpu))
        driver.append(driver_loop(seconds, priority, cpu))
    on_bare = sum(r["on_time_fraction"] for r in bare) / len(bare)
    on_driver = sum(r["on_time_fraction"] for r in driver) / len(driver)
    refused = [r["realtime_error"] for r in bare + driver if r["realtime_error"]]
    policy = "normal scheduling" if not priority else (f"SCHED_FIFO {priority} REFUSED: {refused[0]}" if refused
                                                      else f"SCHED_FIFO priority {priority}")
    pinning = f", pinned to CPU {cpu}" if cpu >= 0 else ""
    print(f"bench_driver: 1 kHz, {seconds:g} s x 2 runs each, both loops under {policy}{pinning}")
    for name, runs in (("bare sleep loop", bare), ("driver cycle over sim_can", driver)):
        for i, r in enumerate(runs):
            line = (f"  {name:26s} run {i + 1}: on time {r['on_time_fraction'] * 100:6.2f} %, "
                    f"lateness p50 {r['lateness_p50'] * 1e6:6.0f} us p99 {r['lateness_p99'] * 1e6:7.0f} us "
                    f"max {r['lateness_max'] * 1e3:6.1f} ms, skipped {r['skipped']}")
            if "frames_per_s" in r:
                line += (f"\n  {'':26s}        work p50 {r['work_p50'] * 1e6:5.0f} us p99 {r['work_p99'] * 1e6:5.0f} us, "
                         f"{r['frames_per_s']:.0f} frames/s, bus load {r['bus_load'] * 100:.1f} % of 1 Mbit/s, "
                         f"longest TPDO gap {r['longest_tpdo_gap']} cycles, drive {r['drive_state']}, "
                         f"faults {r['faults'] or 'none'}")
            print(line)
    ratio = on_driver / on_bare if on_bare else float("nan")
    print(f"  on-time fraction: driver {on_driver * 100:.2f} % / bare {on_bare * 100:.2f} % = {ratio * 100:.1f} % "
          f"(target >= 95 %): {'PASS' if ratio >= 0.95 else 'FAIL'}")


if __name__ == "__main__":
    main()
