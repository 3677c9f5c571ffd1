"""Trajectory generator: cost per setpoint and achieved setpoint rate against the configured one.

1. Cost per setpoint (no ROS): ``Session.sample`` at 1 kHz steps of simulated time, over whole
   sessions in oscillating mode (board-space inverse kinematics each sample) and in continuous
   crank rotation (forward kinematics each sample), including the cycle planning and limit checks
   at each cycle boundary. Baseline in the same run: one bare
   ``Linkage.crank_motion_for_board_motion`` call (the kinematics floor of a sample). Target < 50 us.
2. Achieved rate: the installed ``trajectory_generator`` executable runs as its own process with
   ``control_rate`` (default 1000 Hz) while this process feeds it board state and safety OK and
   counts the setpoints it receives over ``--duration`` s of a running session; it also reports the
   node's own /diagnostics timing (achieved rate, late ticks, longest gap, mean sample cost).

Usage: .venv/bin/python bench/bench_trajectory.py [--duration 10] [--rate 1000]
"""
from __future__ import annotations

import argparse
import os
import pathlib
import signal
import statistics
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
for package in ("swingboard_controller", "swingboard_common", "swingboard_dynamics"):
    sys.path.insert(0, str(ROOT / "src" / package))
os.environ.update(FASTDDS_DEFAULT_PROFILES_FILE=str(ROOT / "config/dds/fastdds_loopback.xml"),
                  FASTRTPS_DEFAULT_PROFILES_FILE=str(ROOT / "config/dds/fastdds_loopback.xml"),
                  ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", RMW_IMPLEMENTATION="rmw_fastrtps_cpp",
                  ROS_DOMAIN_ID=os.environ.get("BENCH_ROS_DOMAIN_ID", "96"), PYTHONUNBUFFERED="1")
os.environ.pop("ROS_STATIC_PEERS", None)


def percentile(values, fraction):
    ordered = sorted(values)
    return ordered[min(int(fraction * len(ordered)), len(ordered) - 1)]


def sample_cost() -> None:
    from swingboard_dynamics import Linkage, default_config

    from swingboard_controller.session import IDLE, Session
    from swingboard_controller.therapy_profiles import TherapySettings

    linkage = Linkage(default_config())
    baseline = []
    for _ in range(20000):
        start = time.perf_counter()
        linkage.crank_motion_for_board_motion(0.1, 0.05, 0.01, "forward")
        baseline.append(time.perf_counter() - start)
    print(f"baseline crank_motion_for_board_motion: p50 {percentile(baseline, .5) * 1e6:.1f} us")
    cases = {
        "oscillating (board-space IK)": TherapySettings(flexion_deg=20.0, extension_deg=22.0, cycles=4,
                                                        board_speed_deg_s=4.0, hold_flexion=1.0,
                                                        hold_extension=1.0),
        "continuous (crank rotation)": TherapySettings(flexion_deg=40.0, extension_deg=40.0, cycles=4,
                                                       range_limit_policy="clamp", hold_flexion=0.0,
                                                       hold_extension=0.0, warmup_start_fraction=1.0,
                                                       board_speed_deg_s=4.0),
    }
    for label, settings in cases.items():
        session = Session(linkage, settings)
        session.observe_board(1.5)
        session.observe_safety(False)
        assert session.start(0.0).success
        costs, cpu_costs, boundary_costs = [], [], []
        t, cycle = 0.0, 0
        while session.state != IDLE or t == 0.0:
            start, cpu_start = time.perf_counter(), time.thread_time()
            point = session.sample(t)
            cpu_costs.append(time.thread_time() - cpu_start)
            costs.append(time.perf_counter() - start)
            if point.cycle != cycle:
                boundary_costs.append(cpu_costs[-1])
                cycle = point.cycle
            t += 1e-3
        print(f"{label}: {len(costs)} setpoints; wall per setpoint p50 {percentile(costs, .5) * 1e6:.1f} us, "
              f"p99 {percentile(costs, .99) * 1e6:.1f} us (p50/baseline "
              f"{percentile(costs, .5) / percentile(baseline, .5):.1f}x); CPU per setpoint mean "
              f"{statistics.fmean(cpu_costs) * 1e6:.1f} us, p99 {percentile(cpu_costs, .99) * 1e6:.1f} us, "
              f"p99.9 {percentile(cpu_costs, .999) * 1e6:.0f} us, max {max(cpu_costs) * 1e3:.2f} ms; "
              f"at a cycle boundary (planning + limit check) mean "
              f"{statistics.fmean(boundary_costs) * 1e3:.2f} ms over {len(boundary_costs)} cycles")


def achieved_rate(duration: float, rate: float) -> None:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    from swingboard_common import names, qos
    from swingboard_msgs.msg import BoardState, SafetyStatus, SessionStatus, TherapySetpoint
    from swingboard_msgs.srv import Command

    executable = pathlib.Path(sys.executable).with_name("trajectory_generator")
    if not executable.exists():
        print(f"achieved rate: skipped, {executable} missing (run ./scripts/setup.sh)")
        return
    log = open(ROOT / "bench" / "results" / "bench_trajectory_node.log", "wb") \
        if (ROOT / "bench" / "results").is_dir() else subprocess.DEVNULL
    generator = subprocess.Popen([str(executable), "--ros-args", "--params-file",
                                  str(ROOT / "config" / "trajectory_generator.yaml"),
                                  "-p", f"control_rate:={rate}", "-p", "cycles:=0",
                                  "-p", "safety_timeout:=5.0"],  # a loaded host must not fault it
                                 env=dict(os.environ), stdout=log, stderr=subprocess.STDOUT,
                                 start_new_session=True)
    rclpy.init()
    node = rclpy.create_node("bench_trajectory")
    stamps, statuses, diagnostics = [], [], []
    node.create_subscription(TherapySetpoint, names.SETPOINT,
                             lambda m: stamps.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9),
                             qos.CONTROL)
    node.create_subscription(SessionStatus, names.SESSION_STATUS, statuses.append, qos.LATCHED)
    node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, diagnostics.append, 10)
    board = node.create_publisher(BoardState, names.BOARD_STATE, qos.CONTROL)
    safety = node.create_publisher(SafetyStatus, names.SAFETY_STATUS, qos.STATUS)
    sequence = [0]

    def feed():
        sequence[0] += 1
        safety.publish(SafetyStatus(level=SafetyStatus.LEVEL_OK, sequence=sequence[0]))
        board.publish(BoardState(crank_angle=1.5))

    node.create_timer(0.02, feed)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        client = node.create_client(Command, names.SESSION_START)
        deadline = time.monotonic() + 60.0
        while not (client.service_is_ready() and stamps) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        future = client.call_async(Command.Request(reason="bench"))
        while not future.done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        if not (future.done() and future.result().success):
            print(f"achieved rate: session did not start: {future.result() if future.done() else 'timeout'}")
            return
        end = time.monotonic() + 1.0
        while time.monotonic() < end:  # settle
            executor.spin_once(timeout_sec=0.01)
        stamps.clear()
        diagnostics.clear()
        end = time.monotonic() + duration
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        received = len(stamps)
        gaps = [b - a for a, b in zip(stamps, stamps[1:])]
        span = stamps[-1] - stamps[0]
        print(f"achieved rate (configured {rate:g} Hz, session {statuses[-1].state_name}): received "
              f"{received} setpoints in {duration:g} s = {received / duration:.0f} Hz; by publisher stamps "
              f"{(received - 1) / span:.0f} Hz, period p50 {percentile(gaps, .5) * 1e3:.3f} ms, "
              f"p99 {percentile(gaps, .99) * 1e3:.3f} ms, max {max(gaps) * 1e3:.1f} ms")
        for array in diagnostics[-1:]:
            for status in array.status:
                if status.name.endswith("setpoint timing"):
                    values = {kv.key: kv.value for kv in status.values}
                    print(f"node diagnostics (last 1 s): achieved_rate {values['achieved_rate']} Hz, "
                          f"late_ticks (total) {values['late_ticks']}, longest_gap {values['longest_gap_s']} s, "
                          f"mean_sample_cost {values['mean_sample_cost_us']} us")
    finally:
        os.kill(generator.pid, signal.SIGINT)
        try:
            generator.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.kill(generator.pid, signal.SIGKILL)
            generator.wait()
        node.destroy_node()
        rclpy.shutdown()


def main() -> int:
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="s of rate measurement")
    parser.add_argument("--rate", type=float, default=1000.0, help="Hz, control_rate to configure")
    arguments = parser.parse_args()
    sample_cost()
    achieved_rate(arguments.duration, arguments.rate)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
