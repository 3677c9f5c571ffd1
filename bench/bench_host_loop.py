"""Benchmark: the host loop at host control periods of N SYNC cycles, CSP (the drive closes the
position/velocity loops, the host sends target + velocity + model torque feed-forward) against
CST (the host closes the loop with FF + PID, the paper's scheme), in process and without ROS.

Each run: the controller's own ModelBasedController once per host period on the latest board
state, the real DriveMaster every 1 ms SYNC on the plant backend (the emulated CiA 402 drive and
swingboard_dynamics.Plant); a head-like swing of +-18 deg board, 8 s period, errors over t >= 3 s;
then the same with a 0.3 s host stall (the controller stops answering) at t = 6 s.

Prints per mode and host period: board tracking RMS / max (deg), the board's largest excursion
during the stall from where it was when the stall began (deg), faults, and the CPU time per
simulated second of the controller steps and of the 1 kHz master + drive cycles (process time,
this process only), with the load average.

    .venv/bin/python bench/bench_host_loop.py [seconds] [host periods in ms, comma separated]
"""
from __future__ import annotations

import importlib.util
import math
import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
for package in ("swingboard_driver", "swingboard_dynamics", "swingboard_controller"):
    sys.path.insert(0, str(ROOT / "src" / package))

# The bed (controller, master, emulated drive on the plant, head-like swing, stall) is the one
# src/swingboard_controller/test/test_csp_host_loop.py checks: one set-up for the tests and the bench.
_SPEC = importlib.util.spec_from_file_location(
    "csp_host_loop_bed", ROOT / "src" / "swingboard_controller" / "test" / "test_csp_host_loop.py")
_BED = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(_BED)
CSP, CST, run_bed = _BED.CSP, _BED.CST, _BED.run_bed


def main():
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 12.0
    periods = [float(x) * 1e-3 for x in (sys.argv[2] if len(sys.argv) > 2 else "1,2,4,5,10").split(",")]
    load = os.getloadavg()[0]
    print(f"host loop benchmark, {seconds:g} s simulated per run, load average {load:.2f} on {os.cpu_count()} cores")
    print(f"{'mode':5} {'host ms':>7} {'RMS deg':>8} {'max deg':>8} {'stall hold deg':>14} {'RMS after':>12} "
          f"{'host CPU s/s':>12} {'drive CPU s/s':>13}  faults")
    for mode, name in ((CSP, "csp"), (CST, "cst")):
        for period in periods:
            plain = run_bed(mode, period, seconds)
            stalled = run_bed(mode, period, seconds, stall=(6.0, 0.3))
            rms = math.degrees(math.sqrt(sum(e * e for e in plain.errors) / len(plain.errors)))
            worst = math.degrees(max(map(abs, plain.errors)))
            hold = math.degrees(max(abs(b - stalled.stalled[0]) for b in stalled.stalled))
            after = f"{math.degrees(math.sqrt(sum(e * e for e in stalled.errors) / len(stalled.errors))):.4f}"
            hold_text = f"{hold:.4f}" + (" brake" if stalled.braked else "")
            faults = "; ".join(plain.master.faults.texts() + stalled.master.faults.texts()) or "none"
            print(f"{name:5} {period * 1e3:7.1f} {rms:8.4f} {worst:8.4f} {hold_text:>14} {after:>12} "
                  f"{plain.host_cpu:12.4f} {plain.drive_cpu:13.4f}  {faults}")
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
