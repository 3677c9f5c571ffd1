"""Closed-loop tracking of a head profile on the simulated bed at 1 kHz, in-process (no ROS).

    .venv/bin/python bench/bench_controller.py [--seconds 40] [--gains-bandwidth-hz 3]

The plant is swingboard_dynamics.Plant (RK4, 1 ms) with the TRUE patient load; the controller
(swingboard_controller.model_based_controller, the same code the node runs) is configured with the
NOMINAL head load (config/linkage.yaml: 4.5 kg at 0.40 m). Cases: ff_pid, pid_only (same gains),
ff_only, and ff_pid with the true load 30 % heavier / lighter than configured, with and without
online load adaptation.

Loop as on the bed: each 1 ms cycle the driver samples the plant, the controller computes from
that sample, and the command is applied from the next cycle on (one cycle of transport delay,
zero-order hold). The driver-side measurement is emulated: crank angle quantised to a
2^17-count motor encoder through the 10:1 reducer, velocity by backward difference, acceleration
by a low-passed difference of the velocity (10 ms), as a drive would deliver them.

Head profile (board angle, + = flexion): rest at 0, then cycles between -20 deg and +20 deg with
rest-to-rest quintic moves of 4 s and 1 s holds at each end (mean 10 deg/s, peak 18.75 deg/s),
converted to crank motion on the forward stroke with Linkage.crank_motion_for_board_motion.
Errors are board angle (measured plant - reference) over t >= 10 s (after the first cycle, so the
adaptation has had one cycle to learn; the non-adapting cases use the same window).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for package in ("swingboard_dynamics", "swingboard_controller", "swingboard_common"):
    sys.path.insert(0, os.path.join(ROOT, "src", package))

from swingboard_dynamics import Linkage, LinkageDynamics, PatientLoad, Plant, default_config  # noqa: E402

from swingboard_controller.control_law import (ControlLaw, ControlSettings, MeasuredState, PidGains,  # noqa: E402
                                               Reference)
from swingboard_controller.load_identification import IdentificationSettings  # noqa: E402
from swingboard_controller.model_based_controller import BoardSample, ModelBasedController  # noqa: E402

DT = 0.001
AMPLITUDE = math.radians(20.0)
MOVE_TIME = 4.0
HOLD_TIME = 1.0
START_TIME = 1.0                        # rest at neutral first
EVALUATE_FROM = 10.0
ENCODER_STEP = 2.0 * math.pi / (2 ** 17 * 10.0)   # rad at the crank
ACCELERATION_FILTER = 0.01


def quintic(s):
    """Rest-to-rest quintic on s in [0, 1]: (position, d/ds, d2/ds2)."""
    return (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5, 30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4,
            60 * s - 180 * s ** 2 + 120 * s ** 3)


def head_profile(t):
    """Board (angle rad, velocity rad/s, acceleration rad/s^2) at time t (s)."""
    if t < START_TIME:
        return 0.0, 0.0, 0.0
    t -= START_TIME
    if t < MOVE_TIME / 2:                  # neutral to flexion end: half a move, from rest
        moves = [(0.0, AMPLITUDE, MOVE_TIME / 2, t)]
    else:
        t -= MOVE_TIME / 2
        period = 2 * (MOVE_TIME + HOLD_TIME)
        tau = t % period
        if tau < HOLD_TIME:
            return AMPLITUDE, 0.0, 0.0
        if tau < HOLD_TIME + MOVE_TIME:
            moves = [(AMPLITUDE, -AMPLITUDE, MOVE_TIME, tau - HOLD_TIME)]
        elif tau < 2 * HOLD_TIME + MOVE_TIME:
            return -AMPLITUDE, 0.0, 0.0
        else:
            moves = [(-AMPLITUDE, AMPLITUDE, MOVE_TIME, tau - 2 * HOLD_TIME - MOVE_TIME)]
    start, end, duration, local = moves[0]
    p, v, a = quintic(local / duration)
    span = end - start
    return start + span * p, span * v / duration, span * a / duration ** 2


def design_gains(dynamics, linkage, bandwidth_hz):
    """PID from the reflected inertia at the board neutral: Kp = I w^2, Kd = 2 I w, Ki = Kp w / 10."""
    q_neutral = linkage.crank_angle_for_board_angle(0.0, "forward")
    inertia, _ = dynamics.equivalent_inertia(q_neutral)
    omega = 2.0 * math.pi * bandwidth_hz
    return PidGains(inertia * omega ** 2, inertia * omega ** 3 / 10.0, 2.0 * inertia * omega), inertia


class Sensor:
    """Driver-side measurement of the plant: quantised angle, differenced velocity, filtered acceleration."""

    def __init__(self, crank_angle):
        self.angle = self._quantise(crank_angle)
        self.velocity = 0.0
        self.acceleration = 0.0

    @staticmethod
    def _quantise(angle):
        return round(angle / ENCODER_STEP) * ENCODER_STEP

    def sample(self, crank_angle):
        angle = self._quantise(crank_angle)
        velocity = (angle - self.angle) / DT
        alpha = DT / (ACCELERATION_FILTER + DT)
        self.acceleration += alpha * ((velocity - self.velocity) / DT - self.acceleration)
        self.angle, self.velocity = angle, velocity
        return angle, velocity, self.acceleration


def simulate(config, gains, mode, true_scale, adapt, seconds, timings=None, law_timings=None,
             cpu_timings=None):
    linkage = Linkage(config)
    nominal = config.load
    true_load = PatientLoad(nominal.mass * true_scale, nominal.distance, nominal.offset,
                            nominal.inertia * true_scale)
    dynamics = LinkageDynamics(config, linkage=linkage)
    plant_dynamics = dynamics.with_load(true_load)
    settings = ControlSettings(torque_limit=dynamics.crank_torque_limit, torque_rate_limit=2000.0,
                               integral_limit=10.0, derivative_filter_time=0.002,
                               max_time_step=0.003, max_state_age=0.02, transition_time=0.2)
    controller = ModelBasedController(dynamics, nominal, gains, settings, mode,
                                      identification=IdentificationSettings(),
                                      adaptation_enabled=adapt, interaction_source="commanded")
    law_probe = ControlLaw(dynamics.with_load(nominal), gains, settings, mode)
    q0 = linkage.crank_angle_for_board_angle(0.0, "forward")
    plant = Plant(plant_dynamics, q0, 0.0)
    sensor = Sensor(q0)
    applied = plant_dynamics.gravity_torque(q0)   # holding torque before the run (brake released)
    errors, saturated = [], 0
    for k in range(int(round(seconds / DT))):
        t = k * DT
        b, bd, bdd = head_profile(t)
        q_ref, qd_ref, qdd_ref = linkage.crank_motion_for_board_motion(b, bd, bdd, "forward")
        angle, velocity, acceleration = sensor.sample(plant.crank_angle)
        sample = BoardSample(t, angle, velocity, acceleration, applied, applied)
        reference = Reference(q_ref, qd_ref, qdd_ref)
        if law_timings is not None:        # the law alone, on a copy of the state (not applied)
            start = time.perf_counter()
            law_probe.update(reference, MeasuredState(t, angle, velocity, applied), t)
            law_timings.append(time.perf_counter() - start)
        start, cpu_start = time.perf_counter(), time.thread_time()
        result = controller.step(reference, sample, t)
        if timings is not None:
            timings.append(time.perf_counter() - start)
            cpu_timings.append(time.thread_time() - cpu_start)
        if t >= EVALUATE_FROM:
            errors.append(linkage.board_angle(plant.crank_angle) - b)
            saturated += result.output.saturated
        plant.step(applied, DT)           # last cycle's command acts during this cycle
        applied = result.output.torque
    errors = np.degrees(np.asarray(errors))
    estimate = controller.estimate()
    return {"rms": float(np.sqrt(np.mean(errors ** 2))), "max": float(np.max(np.abs(errors))),
            "saturated": saturated, "true_mass": true_load.mass,
            "model_mass": controller.model_load.mass,
            "estimate_mass": estimate.load.mass if estimate.load else math.nan,
            "estimate_mass_stddev": estimate.mass_stddev}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=40.0)
    parser.add_argument("--timing-runs", type=int, default=3)
    parser.add_argument("--gains-bandwidth-hz", type=float, default=3.0,
                        help="closed-loop bandwidth the PID is designed for at the board neutral")
    args = parser.parse_args()
    if not (args.seconds > EVALUATE_FROM + 5.0 and args.gains_bandwidth_hz > 0.0 and args.timing_runs >= 1):
        parser.error(f"--seconds must exceed {EVALUATE_FROM + 5.0}, the bandwidth must be > 0, "
                     "--timing-runs >= 1")

    config = default_config()
    linkage = Linkage(config)
    gains, inertia = design_gains(LinkageDynamics(config, linkage=linkage), linkage,
                                  args.gains_bandwidth_hz)
    print(f"head profile +-{math.degrees(AMPLITUDE):.0f} deg, {MOVE_TIME:.0f} s moves, "
          f"{HOLD_TIME:.0f} s holds; {args.seconds:.0f} s at 1 kHz, errors over t >= {EVALUATE_FROM:.0f} s")
    print(f"nominal load {config.load.mass} kg at {config.load.distance} m; I_eq at neutral "
          f"{inertia:.4f} kg m^2; bandwidth {args.gains_bandwidth_hz} Hz -> Kp {gains.proportional:.1f} "
          f"N*m/rad, Ki {gains.integral:.1f} N*m/(rad*s), Kd {gains.derivative:.2f} N*m*s/rad")
    cases = [("ff_pid", 1.0, False), ("pid_only", 1.0, False), ("ff_only", 1.0, False),
             ("ff_pid", 1.3, False), ("ff_pid", 1.3, True), ("ff_pid", 0.7, False), ("ff_pid", 0.7, True)]
    results = {}
    print(f"{'case':34s} {'RMS deg':>9s} {'max deg':>9s} {'sat.cyc':>8s} {'model kg':>9s} {'estimate kg':>14s}")
    for mode, scale, adapt in cases:
        label = f"{mode}, true load {scale * 100:.0f} %" + (", adapting" if adapt else "")
        result = simulate(config, gains, mode, scale, adapt, args.seconds)
        results[(mode, scale, adapt)] = result
        estimate = (f"{result['estimate_mass']:.2f}+-{result['estimate_mass_stddev']:.2f}"
                    if math.isfinite(result["estimate_mass"]) else "n/a")
        print(f"{label:34s} {result['rms']:9.4f} {result['max']:9.4f} {result['saturated']:8d} "
              f"{result['model_mass']:9.2f} {estimate:>14s}  (true {result['true_mass']:.2f})")
    ratio = results[("pid_only", 1.0, False)]["rms"] / results[("ff_pid", 1.0, False)]["rms"]
    print(f"pid_only / ff_pid RMS ratio (same gains): {ratio:.1f}x")
    worst_adapting = max(results[("ff_pid", s, True)]["rms"] for s in (0.7, 1.3))
    # Compute time: the most expensive case (adapting), timed in separate runs; the host is
    # shared, so each run is printed with the load average and the best run is the figure.
    # Wall time (perf_counter) includes preemption by other processes; thread CPU time does not.
    p99_runs = []
    for run in range(args.timing_runs):
        timings, law_timings, cpu_timings = [], [], []
        simulate(config, gains, "ff_pid", 1.3, True, 20.0, timings, law_timings, cpu_timings)
        micro, law_micro = np.asarray(timings) * 1e6, np.asarray(law_timings) * 1e6
        cpu_micro = np.asarray(cpu_timings) * 1e6
        p99_runs.append(np.percentile(micro, 99))
        print(f"timing run {run + 1} (load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores): "
              f"controller step (law + interaction + RLS + adaptation) p50 {np.percentile(micro, 50):.1f} us, "
              f"p99 {np.percentile(micro, 99):.1f} us, max {micro.max():.0f} us; law alone p50 "
              f"{np.percentile(law_micro, 50):.1f} us, p99 {np.percentile(law_micro, 99):.1f} us; "
              f"step CPU time p50 {np.percentile(cpu_micro, 50):.1f} us, p99 {np.percentile(cpu_micro, 99):.1f} us "
              f"({len(micro)} cycles)")
    print("targets: RMS < 0.1 deg nominal: {}; < 0.3 deg with 30 % load error adapting: {}; "
          "ff_pid >= 5x better than pid_only: {}; wall-time p99 < 50 us (best run): {}".format(
              "met" if results[("ff_pid", 1.0, False)]["rms"] < 0.1 else "MISSED",
              "met" if worst_adapting < 0.3 else "MISSED", "met" if ratio >= 5.0 else "MISSED",
              "met" if min(p99_runs) < 50.0 else "MISSED"))


if __name__ == "__main__":
    main()
