"""Safety reaction at the drive: from a STOP SafetyStatus to the first SYNC cycle that withholds torque.

In-process (no ROS): the driver's CommandGate and the 1 kHz CyclicRunner as in the driver node; a
second thread hands the gate a STOP at a random instant (as the node's subscription callback
does) and the cycle notes the first cycle whose gate evaluation withholds torque. Baseline in the
same run: the cycle's own start lateness (the bare loop's timing), p50/p99.

Across processes: the driver node as its own process (backend sim_can, wall time, autostart,
``control_period`` 1 ms so that every SYNC cycle publishes its BoardState), this process publishing
TorqueCommand (250 Hz) and an OK SafetyStatus (100 Hz), then every ``--period`` s one STOP stamped
with its send time (system clock). The reaction is the stamp of the first BoardState whose
``inhibit_flags`` carry INHIBIT_SAFETY_NOT_OK minus that send time: the cycle at the drive that
gave no torque. Baseline in the same run: the one-hop latency of those BoardStates from the
driver to here (arrival - stamp). Goals (issue 13): in-process within 2 host periods, across
processes p99 < 10 ms on a quiet machine. Prints the load average with every figure.

    .venv/bin/python bench/bench_reaction.py [--trials 100] [--period 0.1]
A benchmark only: nothing here is a test; the figures depend on the host's load.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import random
import subprocess
import sys
import threading
import time

import numpy as np

from session_runner import reexec_under_env_sh

ROOT = pathlib.Path(__file__).resolve().parents[1]
ENV_MARKER = "SWINGBOARD_BENCH_REACTION_ENV"
DOMAIN_IDS = range(230, 233)
INHIBIT_SAFETY_NOT_OK = 2


def host_period() -> float:
    """The driver's host control period (config/driver.yaml ``control_period``), s."""
    import yaml

    return float(yaml.safe_load((ROOT / "config" / "driver.yaml").read_text())["driver"]["ros__parameters"]
                 ["control_period"])


def load() -> str:
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def figures_ms(values) -> str:
    values = np.asarray(values, dtype=float) * 1e3
    if not len(values):
        return "no samples"
    p50, p99 = np.percentile(values, [50, 99])
    return f"p50 {p50:6.3f} ms  p99 {p99:6.3f} ms  max {values.max():6.3f} ms  (n={len(values)})"


def in_process(trials: int) -> None:
    from swingboard_driver.command_gate import CommandGate, GateSettings
    from swingboard_driver.cyclic import CyclicRunner

    gate = CommandGate(GateSettings())
    sequence = [0]
    cycles = [0]
    stop_at = [None]                      # monotonic s of the STOP not yet acted on
    reactions = []

    def step(now):
        cycles[0] += 1
        gate.update_command(1.0, now, time.time())                 # a fresh command every cycle
        if stop_at[0] is None and cycles[0] % 10 == 0:              # the 100 Hz OK heartbeat
            sequence[0] += 1
            gate.update_safety(0, 0, sequence[0], now, time.time())
        if stop_at[0] is not None and not gate.evaluate(now, time.time()).torque_allowed:
            reactions.append(time.monotonic() - stop_at[0])
            stop_at[0] = None

    runner = CyclicRunner(step, 0.001, name="bench-reaction")
    runner.start()
    time.sleep(0.2)
    for _ in range(trials):
        time.sleep(random.uniform(0.02, 0.03))
        stop_at[0] = time.monotonic()
        sequence[0] += 1
        gate.update_safety(2, 1, sequence[0], time.monotonic(), time.time())    # the callback's STOP
        deadline = time.monotonic() + 0.5
        while stop_at[0] is not None and time.monotonic() < deadline:
            time.sleep(0.001)
    runner.stop()
    lateness = list(runner.stats.lateness)
    period = host_period()
    within = np.mean(np.asarray(reactions) <= 2 * period) * 100 if reactions else 0.0
    print(f"  in-process  STOP -> torque withheld: {figures_ms(reactions)}; {within:.1f} % within 2 host periods "
          f"(goal: all within {2 * period * 1e3:g} ms); {trials - len(reactions)} trials without one within 0.5 s; "
          f"load average {load()}")
    print(f"              baseline, the cycle's own start lateness: {figures_ms(lateness)}")


def across_processes(trials: int, period: float) -> None:
    import rclpy
    from rclpy.node import Node

    from swingboard_common import names, qos
    from swingboard_msgs.msg import BoardState, SafetyStatus, TorqueCommand

    driver = subprocess.Popen([str(pathlib.Path(sys.prefix) / "bin" / "driver"), "--ros-args", "--params-file",
                               str(ROOT / "config" / "driver.yaml"), "-p", "backend:=sim_can", "-p", "autostart:=true",
                               "-p", "control_period:=0.001", "-p", "realtime_priority:=0", "-p", "use_sim_time:=false"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    from swingboard_common.lean_executor import LeanExecutor

    rclpy.init()
    node = Node("bench_reaction")
    executor = LeanExecutor()
    executor.add_node(node)
    safety_pub = node.create_publisher(SafetyStatus, names.SAFETY_STATUS, qos.STATUS)
    torque_pub = node.create_publisher(TorqueCommand, names.TORQUE_COMMAND, qos.CONTROL)
    lock = threading.Lock()
    state = {"stop_ns": None, "sequence": 0, "clear": False}
    reactions, hops = [], []

    def on_board(message):
        arrival = time.time_ns()
        stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
        with lock:
            stop_ns = state["stop_ns"]
            if stop_ns is None:               # between trials: the driver takes the OK statuses again
                state["clear"] = not message.inhibit_flags & INHIBIT_SAFETY_NOT_OK
            elif stamp >= stop_ns and message.inhibit_flags & INHIBIT_SAFETY_NOT_OK:
                reactions.append((stamp - stop_ns) * 1e-9)
                hops.append((arrival - stamp) * 1e-9)
                state["stop_ns"] = None

    node.create_subscription(BoardState, names.BOARD_STATE, on_board, qos.CONTROL)

    def publish_safety(level):
        with lock:
            state["sequence"] += 1
            message = SafetyStatus(level=level, stop_category=1 if level == 2 else 0, sequence=state["sequence"])
            now = time.time_ns()
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(now, 1_000_000_000)
            if level == 2:
                state["stop_ns"] = now
        safety_pub.publish(message)

    def publish_torque():
        message = TorqueCommand(torque=0.0, torque_off=False, source="bench_reaction")
        message.header.stamp = node.get_clock().now().to_msg()
        torque_pub.publish(message)

    node.create_timer(0.004, publish_torque)
    ok_timer = node.create_timer(0.01, lambda: publish_safety(0) if state["stop_ns"] is None else None)
    not_clear = 0

    def spin_for(seconds, until=lambda: False):
        end = time.monotonic() + seconds
        while time.monotonic() < end and not until():
            executor.spin_once(timeout_sec=0.005)

    try:
        deadline = time.monotonic() + 20.0                     # the driver configures and comes up
        while time.monotonic() < deadline and node.count_publishers(names.BOARD_STATE) == 0:
            executor.spin_once(timeout_sec=0.05)
        spin_for(2.0)
        for _ in range(trials):
            spin_for(period)
            spin_for(2.0, lambda: state["clear"])              # a STOP counts only from a board state without it
            if not state["clear"]:
                not_clear += 1
                continue
            publish_safety(2)
            spin_for(0.5, lambda: state["stop_ns"] is None)
            with lock:
                state["stop_ns"], state["clear"] = None, False
    finally:
        node.destroy_timer(ok_timer)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.shutdown()
        driver.terminate()                                     # only the process started here, by PID
        try:
            driver.wait(timeout=10)
        except subprocess.TimeoutExpired:
            driver.kill()
            driver.wait()
    print(f"  across processes STOP sent -> the first cycle at the drive without torque: {figures_ms(reactions)} "
          f"(goal p99 < 10 ms); {trials - not_clear - len(reactions)} trials without one within 0.5 s, {not_clear} "
          f"not tried (the driver still showed the previous STOP after 2 s); load average {load()}")
    print(f"              baseline, that BoardState's one hop driver -> here: {figures_ms(hops)}")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--period", type=float, default=0.1, help="s between two STOPs")
    args = parser.parse_args(argv)
    reexec_under_env_sh(__file__, ENV_MARKER, argv)
    from swingboard_common.domains import reserve_domain_id

    with reserve_domain_id(DOMAIN_IDS) as domain_id:
        os.environ["ROS_DOMAIN_ID"] = str(domain_id)
        print(f"bench_reaction: ROS_DOMAIN_ID={domain_id}, {os.cpu_count()} CPUs, load average {load()}")
        in_process(args.trials)
        across_processes(args.trials, args.period)
    return 0


if __name__ == "__main__":
    sys.exit(main())
