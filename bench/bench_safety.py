"""Safety monitor reaction time: from a violating board state to the STOP published.

In-process (one Python process, the real SafetyMonitorNode, its subscription callback called with
the message as rclpy would):
  * logic      SafetyMonitor.board_state() on a violating sample until it returns the STOP verdict;
  * callback   BoardState message -> conversion -> logic -> SafetyStatus published (the node
               publishes at once on a transition to STOP); baseline: the same callback on a good
               sample (no transition, no publish).
Across processes (the monitor runs as its own process from the source tree):
  a publisher process sends board state / setpoint / torque command at 1 kHz and, every
  ``--period`` s, one board state whose E speed is 1.5 m/s (limit 1.0 m/s) carrying its send time
  (CLOCK_MONOTONIC, system wide) in header.frame_id; this process subscribes SafetyStatus and
  measures send -> arrival of the STOP, then resets the monitor for the next trial. Baseline in the
  same run: the one-hop latency of that same violating BoardState from the publisher to here.

Targets (issue 7): in-process within 2 control periods (2 ms at 1 kHz), across processes p99 < 10 ms.
Usage: .venv/bin/python bench/bench_safety.py [--trials 200] [--period 0.1] [--in-process-trials 2000]
"""
from __future__ import annotations

import argparse
import os
import pathlib
import statistics
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
SOURCES = [ROOT / "src" / p for p in ("swingboard_controller", "swingboard_common", "swingboard_dynamics")]
DDS_PROFILE = ROOT / "config" / "dds" / "fastdds_loopback.xml"
CONTROL_PERIOD = 0.001  # s, the driver's 1 kHz cycle
# Jump tolerance at its hard ceiling so the step to 1.5 m/s trips the speed check (Category 1), the
# check under test, rather than the velocity-jump plausibility check; generous watchdogs so a host
# stall does not end a trial early.
MONITOR_ARGS = ["-p", "crank_velocity_jump_tolerance:=10.0", "-p", "board_state_timeout:=0.2",
                "-p", "setpoint_timeout:=0.5", "-p", "torque_command_timeout:=0.2"]


def _environment(domain_id: int) -> dict:
    env = dict(os.environ)
    env.update(FASTDDS_DEFAULT_PROFILES_FILE=str(DDS_PROFILE), FASTRTPS_DEFAULT_PROFILES_FILE=str(DDS_PROFILE),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", RMW_IMPLEMENTATION="rmw_fastrtps_cpp",
               ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED="1",
               PYTHONPATH=os.pathsep.join(map(str, SOURCES)))
    env.pop("ROS_STATIC_PEERS", None)
    return env


def percentiles(samples_s: list[float]) -> str:
    ordered = sorted(samples_s)
    p = lambda q: ordered[min(len(ordered) - 1, int(q * len(ordered)))] * 1e3  # noqa: E731
    return (f"n={len(ordered)} p50={p(0.50):.3f} ms p99={p(0.99):.3f} ms max={ordered[-1] * 1e3:.3f} ms "
            f"mean={statistics.fmean(ordered) * 1e3:.3f} ms")


def _rest_and_violation():
    from swingboard_dynamics import Linkage, default_config

    linkage = Linkage(default_config())
    rest = float(linkage.crank_angle_for_board_angle(0.0, "forward"))
    _, velocity, _ = linkage.board_point_motion(rest, 1.0, 0.0)
    return rest, 1.5 / float((velocity[0] ** 2 + velocity[1] ** 2) ** 0.5)


# --------------------------------------------------------------------------- in process
def bench_in_process(trials: int, domain_id: int) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.logging import LoggingSeverity
    from rclpy.parameter import Parameter

    from swingboard_controller.safety_checks import LEVEL_OK, LEVEL_STOP
    from swingboard_controller.safety_node import SafetyMonitorNode, board_sample
    from swingboard_msgs.msg import BoardState, TherapySetpoint, TorqueCommand

    rest, violating_velocity = _rest_and_violation()
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    overrides = [Parameter(a.split(":=")[0], value=float(a.split(":=")[1])) for a in MONITOR_ARGS[1::2]]
    node = SafetyMonitorNode(context=context, parameter_overrides=overrides)
    node.get_logger().set_level(LoggingSeverity.ERROR)  # events are logged after the publish; keep output short
    clock = node.get_clock()
    published = []
    publish = node._status_publisher.publish
    node._status_publisher.publish = lambda message: (publish(message), published.append(time.perf_counter()))

    def message(kind, **fields):
        msg = kind(**fields)
        msg.header.stamp = clock.now().to_msg()
        return msg

    def good_cycle():
        node._on_board_state(message(BoardState, crank_angle=rest))
        node._on_setpoint(message(TherapySetpoint, crank_angle=rest))
        node._on_torque_command(message(TorqueCommand))

    logic, callback, baseline, callback_cpu = [], [], [], []
    try:
        for _ in range(3):
            good_cycle()
        assert node.monitor.verdict.level == LEVEL_OK, node.monitor.verdict.describe()
        for _ in range(trials):
            # Logic only.
            sample = board_sample(message(BoardState, crank_angle=rest, crank_velocity=violating_velocity))
            start = time.perf_counter()
            verdict = node.monitor.board_state(sample, time.monotonic())
            logic.append(time.perf_counter() - start)
            assert verdict.level == LEVEL_STOP
            good_cycle()
            assert node.monitor.reset("bench", time.monotonic())[0]
            good_cycle()
            # Baseline: a good sample through the callback (no transition, no publish).
            good = message(BoardState, crank_angle=rest)
            start = time.perf_counter()
            node._on_board_state(good)
            baseline.append(time.perf_counter() - start)
            # Message -> STOP published.
            violating = message(BoardState, crank_angle=rest, crank_velocity=violating_velocity)
            published.clear()
            cpu_start = time.thread_time()
            start = time.perf_counter()
            node._on_board_state(violating)
            assert published and node.monitor.verdict.level == LEVEL_STOP
            callback.append(published[0] - start)
            callback_cpu.append(time.thread_time() - cpu_start)
            good_cycle()
            assert node.monitor.reset("bench", time.monotonic())[0]
            good_cycle()
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    print(f"in-process logic (violating sample -> STOP verdict):  {percentiles(logic)}")
    print(f"in-process callback (message -> STOP published):     {percentiles(callback)}")
    print(f"in-process baseline (good message, no transition):   {percentiles(baseline)}")
    print(f"in-process callback, its thread's CPU time (what the load cannot inflate; includes the "
          f"event logging after the publish): {percentiles(callback_cpu)}")
    p99 = sorted(callback)[int(0.99 * len(callback))]
    print(f"in-process callback p99 = {p99 / CONTROL_PERIOD:.2f} control periods (target <= 2); "
          f"p50 ratio to baseline {statistics.median(callback) / statistics.median(baseline):.2f}")


# ------------------------------------------------------------------------ across processes
def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process, s (Linux /proc)."""
    fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

PUBLISHER_MODE = "--publisher"
MARKER_TOPIC = "/bench_safety/violation"  # bench only: the violation's send time, for the 1-hop baseline


def publisher_main(duration: float, period: float) -> None:
    """The publisher process: a bed at rest at 1 kHz, one violating board state every ``period`` s."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from swingboard_common import names, qos
    from swingboard_msgs.msg import BoardState, TherapySetpoint, TorqueCommand

    rest, violating_velocity = _rest_and_violation()
    rclpy.init()
    node = rclpy.create_node("bench_safety_publisher")
    board = node.create_publisher(BoardState, names.BOARD_STATE, qos.CONTROL)
    setpoint = node.create_publisher(TherapySetpoint, names.SETPOINT, qos.CONTROL)
    torque = node.create_publisher(TorqueCommand, names.TORQUE_COMMAND, qos.CONTROL)
    marker = node.create_publisher(String, MARKER_TOPIC, qos.CONTROL)
    state = {"next_violation": time.monotonic() + 3.0}

    def tick():
        stamp = node.get_clock().now().to_msg()
        now = time.monotonic()
        violate = now >= state["next_violation"]
        message = BoardState(crank_angle=rest, crank_velocity=violating_velocity if violate else 0.0)
        message.header.stamp = stamp
        if violate:
            state["next_violation"] = now + period
            message.header.frame_id = f"violation:{time.monotonic_ns()}"
        board.publish(message)
        if violate:
            marker.publish(String(data=message.header.frame_id))
        for publisher, kind in ((setpoint, TherapySetpoint), (torque, TorqueCommand)):
            other = kind(crank_angle=rest) if kind is TherapySetpoint else kind()
            other.header.stamp = stamp
            publisher.publish(other)

    node.create_timer(CONTROL_PERIOD, tick)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + duration
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
    node.destroy_node()
    rclpy.shutdown()


def bench_across_processes(trials: int, period: float, domain_id: int, log_dir: pathlib.Path) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from swingboard_common import names, qos
    from swingboard_msgs.msg import SafetyStatus
    from swingboard_msgs.srv import Command

    env = _environment(domain_id)
    duration = 3.0 + trials * period + 5.0
    logs = [open(log_dir / name, "wb") for name in ("bench_safety_monitor.log", "bench_safety_publisher.log")]
    monitor = subprocess.Popen([sys.executable, "-m", "swingboard_controller.safety_node", "--ros-args",
                                *MONITOR_ARGS], env=env, stdout=logs[0], stderr=subprocess.STDOUT)
    publisher = subprocess.Popen([sys.executable, __file__, PUBLISHER_MODE, str(duration), str(period)],
                                 env=env, stdout=logs[1], stderr=subprocess.STDOUT)
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node("bench_safety_subscriber", context=context)
    sent = {"ns": None}
    hop, reaction = [], []
    previous_level = {"level": None}
    reset = node.create_client(Command, names.SAFETY_RESET)

    def on_marker(message):
        sent["ns"] = int(message.data.split(":")[1])
        hop.append((time.monotonic_ns() - sent["ns"]) * 1e-9)

    def on_status(message):
        arrival = time.monotonic_ns()
        was_ok = previous_level["level"] in (SafetyStatus.LEVEL_OK, SafetyStatus.LEVEL_WARN)
        previous_level["level"] = message.level
        if message.level != SafetyStatus.LEVEL_STOP:
            return
        if was_ok and 101 in {f.code for f in message.active_faults if "latched (" not in f.text}:
            # The violating message may reach us after the STOP does: take the publisher's send
            # time from the latest violation seen, or wait for it below.
            pending.append(arrival)
        reset.call_async(Command.Request(reason="bench"))

    pending = []
    node.create_subscription(String, MARKER_TOPIC, on_marker, qos.CONTROL)
    node.create_subscription(SafetyStatus, names.SAFETY_STATUS, on_status, qos.STATUS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    deadline = time.monotonic() + duration
    matched_violation = None
    cpu_start = None
    try:
        while time.monotonic() < deadline and len(reaction) < trials:
            executor.spin_once(timeout_sec=0.01)
            if cpu_start is None and hop:
                cpu_start = (_cpu_seconds(monitor.pid), time.monotonic())
            if pending and sent["ns"] is not None and sent["ns"] != matched_violation:
                arrival = pending.pop(0)
                if arrival >= sent["ns"]:
                    reaction.append((arrival - sent["ns"]) * 1e-9)
                matched_violation = sent["ns"]
                pending.clear()
        cpu = (_cpu_seconds(monitor.pid) - cpu_start[0]) / (time.monotonic() - cpu_start[1]) if cpu_start else None
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
        for process in (publisher, monitor):
            process.terminate()
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
        for log in logs:
            log.close()
    if not reaction:
        print(f"across processes: no STOP measured; see {log_dir}")
        return
    print(f"across processes (violating BoardState sent -> STOP arrives, 2 hops + monitor): "
          f"{percentiles(reaction)}")
    print(f"across processes baseline (the same BoardState, 1 hop publisher -> here):      {percentiles(hop)}")
    if cpu is not None:
        print(f"monitor process CPU at 3 x 1 kHz inputs: {cpu * 100:.0f} % of one core")
    over = sum(r > 0.010 for r in reaction)
    print(f"across processes: {over} of {len(reaction)} reactions above 10 ms")
    p99 = sorted(reaction)[int(0.99 * len(reaction))]
    print(f"across processes p99 = {p99 * 1e3:.3f} ms (target < 10 ms); p50 ratio to the 1-hop baseline "
          f"{statistics.median(reaction) / statistics.median(hop):.2f}")


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == PUBLISHER_MODE:
        publisher_main(float(sys.argv[2]), float(sys.argv[3]))
        return 0
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=200, help="cross-process trials")
    parser.add_argument("--period", type=float, default=0.1, help="s between cross-process violations")
    parser.add_argument("--in-process-trials", type=int, default=2000)
    args = parser.parse_args()
    sys.path[:0] = [str(ROOT)] + [str(path) for path in SOURCES]
    os.environ.update({k: v for k, v in _environment(0).items() if k != "ROS_DOMAIN_ID"})
    from conftest import reserve_domain_id  # the test harness's domain lock: no clash with tests

    log_dir = ROOT / "bench" / "results"
    log_dir.mkdir(parents=True, exist_ok=True)
    with reserve_domain_id() as domain_id:
        print(f"bench_safety: ROS domain {domain_id}, control period {CONTROL_PERIOD * 1e3:.0f} ms, "
              f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
        bench_in_process(args.in_process_trials, domain_id)
        bench_across_processes(args.trials, args.period, domain_id, log_dir)
        print(f"load average at the end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
