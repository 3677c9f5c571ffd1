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

import math
import os
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
for package in ("swingboard_driver", "swingboard_dynamics", "swingboard_controller"):
    sys.path.insert(0, str(ROOT / "src" / package))

from swingboard_dynamics import Linkage, LinkageDynamics, default_config  # noqa: E402

from swingboard_controller.control_law import ControlSettings, PidGains, Reference  # noqa: E402
from swingboard_controller.model_based_controller import BoardSample, ModelBasedController  # noqa: E402
from swingboard_driver.backends import dynamics_plant_factory  # noqa: E402
from swingboard_driver.can_link import LinkSettings  # noqa: E402
from swingboard_driver.cia402 import MODE_CYCLIC_SYNCHRONOUS_POSITION as CSP  # noqa: E402
from swingboard_driver.cia402 import MODE_CYCLIC_SYNCHRONOUS_TORQUE as CST  # noqa: E402
from swingboard_driver.cia402 import DriveState  # noqa: E402
from swingboard_driver.drive_model import DriveModel  # noqa: E402
from swingboard_driver.master import INHIBIT_COMMAND_STALE, CycleInput, DriveMaster, Supervision  # noqa: E402
from swingboard_driver.plant_backend import PlantLink  # noqa: E402
from swingboard_driver.units import DriveScaling  # noqa: E402

SYNC = 0.001
SCALING = DriveScaling(131072, 10.0, 1.27)
CONFIG = default_config()
LINKAGE = Linkage(CONFIG)
DYNAMICS = LinkageDynamics(CONFIG, linkage=LINKAGE)


def board_motion(t, amplitude=math.radians(18.0), period=8.0):
    w = 2.0 * math.pi / period
    ramp = min(1.0, t / 1.0)
    return ramp * amplitude * math.sin(w * t), ramp * amplitude * w * math.cos(w * t), \
        -ramp * amplitude * w * w * math.sin(w * t)


def run_bed(mode, host_period, seconds, stall=None):
    make_plant = dynamics_plant_factory("", -1.0, 0.0)
    q0 = LINKAGE.crank_angle_for_board_angle(0.0, "forward")
    model = DriveModel(make_plant, SCALING, initial_crank_angle=q0)
    link = PlantLink(model, LinkSettings(mode=mode, max_torque_per_mille=SCALING.torque_per_mille(34.0)))
    link.configure()
    master = DriveMaster(link, SCALING, Supervision(command_hold_time=0.5), SYNC, mode=mode)
    master.request("enable")
    settings = ControlSettings(torque_limit=34.0, torque_rate_limit=2000.0, integral_limit=10.0,
                               transition_time=0.05, max_time_step=2 * host_period, max_state_age=3 * host_period)
    controller = ModelBasedController(DYNAMICS, CONFIG.load, PidGains(68.0, 128.0, 7.2), settings, "ff_pid")
    controller.configure_modes(drive_mode=mode)
    every = max(1, round(host_period / SYNC))
    inputs = CycleInput(torque=DYNAMICS.gravity_torque(q0), torque_allowed=True, inhibit_flags=0, stop_category=None)
    errors, stalled, serial, output = [], [], 0, None
    host_cpu = drive_cpu = 0.0
    braked = False
    for k in range(round(seconds / SYNC)):
        t = k * SYNC
        in_stall = stall is not None and stall[0] <= t < stall[0] + stall[1]
        if k % every == 0 and output is not None and output.has_feedback and not in_stall:
            start = time.process_time()
            b, bd, bdd = board_motion(t)
            reference = Reference(*LINKAGE.crank_motion_for_board_motion(b, bd, bdd, "forward"))
            enabled = output.drive_state == DriveState.OPERATION_ENABLED
            applied = output.commanded_torque if enabled else controller.holding_torque(output.crank_angle)
            sample = BoardSample(t, output.crank_angle, output.crank_velocity, output.crank_acceleration,
                                 output.measured_torque, applied)
            result = controller.step(reference, sample, t) if enabled else controller.standby(output.crank_angle)
            serial += 1
            inputs = CycleInput(torque=result.output.torque, torque_allowed=True, inhibit_flags=0, stop_category=None,
                                target_crank_angle=reference.crank_angle,
                                target_crank_velocity=reference.crank_velocity, command_serial=serial)
            host_cpu += time.process_time() - start
        elif in_stall:
            inputs = CycleInput(torque=0.0, torque_allowed=False, inhibit_flags=INHIBIT_COMMAND_STALE,
                                stop_category=None)
        start = time.process_time()
        output = master.cycle(t, inputs)
        drive_cpu += time.process_time() - start
        board = LINKAGE.board_angle(model.crank_angle)
        if in_stall:
            stalled.append(board)
            braked |= model.brake_engaged
        elif t >= 3.0 and (stall is None or t >= stall[0] + stall[1] + 0.5):
            errors.append(board - board_motion(t)[0])
    return dict(errors=errors, stalled=stalled, faults=master.faults.texts(), host_cpu=host_cpu / seconds,
                drive_cpu=drive_cpu / seconds, brake=braked)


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
            rms = math.degrees(math.sqrt(sum(e * e for e in plain["errors"]) / len(plain["errors"])))
            worst = math.degrees(max(map(abs, plain["errors"])))
            hold = math.degrees(max(abs(b - stalled["stalled"][0]) for b in stalled["stalled"]))
            after = f"{math.degrees(math.sqrt(sum(e * e for e in stalled['errors']) / len(stalled['errors']))):.4f}"
            hold_text = f"{hold:.4f}" + (" brake" if stalled["brake"] else "")
            faults = "; ".join(plain["faults"] + stalled["faults"]) or "none"
            print(f"{name:5} {period * 1e3:7.1f} {rms:8.4f} {worst:8.4f} {hold_text:>14} {after:>12} "
                  f"{plain['host_cpu']:12.4f} {plain['drive_cpu']:13.4f}  {faults}")
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
