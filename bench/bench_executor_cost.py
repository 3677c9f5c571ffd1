"""CPU per received message of a node process, by how it takes its messages (issue 13, host side).

One process publishes a small message (std_msgs/Header, reliable, depth 1) at ``--rate`` (250 Hz,
the host control rate); a second process takes it for ``--seconds`` in one of these ways and
measures its own CPU (user + sys, ``resource.getrusage``, every thread of the process, DDS's
too):

  * ``stock``: rclpy's SingleThreadedExecutor (``spin_once``), one subscription callback;
  * ``lean``: :class:`swingboard_common.lean_executor.LeanExecutor`, the same node;
  * ``wait_set``: a bare rclpy wait set on the one subscription, take, call (the floor for a
    Python process that wakes per message);
  * ``dds_only``: the subscription exists (a TakenByThread group nobody takes from): only what DDS
    itself spends receiving;
  * ``stock_timer`` / ``lean_timer``: the executor with a 100 Hz timer beside the subscription
    (as the controller's watchdog).

The subscriber is a plain rclpy node (7 parameter services, 2 QoS event waitables per
publisher/subscription, as every node of the bed). Prints CPU % of one core and microseconds per
message, with the load average (1/5/15 min). A benchmark only: nothing here is a test.

    .venv/bin/python bench/bench_executor_cost.py [--rate 250] [--seconds 10] [--ways stock lean ...]
"""
from __future__ import annotations

import argparse
import os
import pathlib
import resource
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from session_runner import load, reexec_under_env_sh  # noqa: E402

ENV_MARKER = "SWINGBOARD_BENCH_EXECUTOR_COST_ENV"
DOMAIN_IDS = range(226, 230)
WAYS = ("stock", "lean", "wait_set", "dds_only", "stock_timer", "lean_timer")
TOPIC = "/bench_executor_cost"


def _qos():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE)


def publish(rate: float, seconds: float) -> int:
    import rclpy
    from std_msgs.msg import Header

    rclpy.init()
    node = rclpy.create_node("bench_executor_cost_pub")
    publisher = node.create_publisher(Header, TOPIC, _qos())
    time.sleep(2.0)                                   # discovery, and the subscriber's settling
    start, k = time.monotonic(), 0
    while time.monotonic() - start < seconds + 2.0:
        k += 1
        publisher.publish(Header(frame_id=str(k)))
        time.sleep(max(0.0, start + k / rate - time.monotonic()))
    node.destroy_node()
    rclpy.shutdown()
    return 0


def take(way: str, seconds: float) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from std_msgs.msg import Header

    from swingboard_common.intake import TakenByThread, taken_by_thread
    from swingboard_common.lean_executor import LeanExecutor

    rclpy.init()
    node = rclpy.create_node("bench_executor_cost_sub")
    count = [0]

    def callback(_message):
        count[0] += 1

    if way == "dds_only":
        subscription = node.create_subscription(Header, TOPIC, taken_by_thread, _qos(), callback_group=TakenByThread())
    else:
        subscription = node.create_subscription(Header, TOPIC, callback, _qos())
    if way.endswith("_timer"):
        node.create_timer(0.01, lambda: None)
    time.sleep(1.5)
    usage0, start = resource.getrusage(resource.RUSAGE_SELF), time.monotonic()
    if way == "dds_only":
        time.sleep(seconds)
    elif way == "wait_set":
        while time.monotonic() - start < seconds:
            wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, node.context.handle)
            wait_set.clear_entities()
            wait_set.add_subscription(subscription.handle)
            wait_set.wait(100_000_000)
            while (taken := subscription.handle.take_message(Header, False)) is not None:
                callback(taken[0])
    else:
        executor = LeanExecutor() if way.startswith("lean") else SingleThreadedExecutor()
        executor.add_node(node)
        while time.monotonic() - start < seconds:
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown(timeout_sec=1.0)
    usage1, elapsed = resource.getrusage(resource.RUSAGE_SELF), time.monotonic() - start
    cpu = usage1.ru_utime - usage0.ru_utime + usage1.ru_stime - usage0.ru_stime
    per = f"{cpu / count[0] * 1e6:5.0f} us per message" if count[0] else "    - (no callback by design)"
    print(f"  {way:12s} {count[0]:6d} messages in {elapsed:4.1f} s: CPU {cpu / elapsed * 100:5.1f} % of one core, "
          f"{per}; load average {load()}", flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rate", type=float, default=250.0)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--ways", nargs="+", default=list(WAYS), choices=WAYS)
    parser.add_argument("--role", choices=["publish", "take"], help=argparse.SUPPRESS)
    parser.add_argument("--way", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role == "publish":
        return publish(args.rate, args.seconds)
    if args.role == "take":
        return take(args.way, args.seconds)
    reexec_under_env_sh(__file__, ENV_MARKER, argv)
    from swingboard_common.domains import reserve_domain_id

    with reserve_domain_id(DOMAIN_IDS) as domain_id:
        os.environ["ROS_DOMAIN_ID"] = str(domain_id)
        print(f"bench_executor_cost: ROS_DOMAIN_ID={domain_id}, {os.cpu_count()} CPUs, {args.rate:g} Hz for "
              f"{args.seconds:g} s per way, load average {load()}")
        script = str(pathlib.Path(__file__).resolve())
        common = ["--rate", str(args.rate), "--seconds", str(args.seconds)]
        for way in args.ways:                  # one pair of processes at a time, each ended here by PID
            publisher = subprocess.Popen([sys.executable, script, "--role", "publish", *common])
            taker = subprocess.Popen([sys.executable, script, "--role", "take", "--way", way, *common])
            for process in (taker, publisher):
                try:
                    process.wait(timeout=args.seconds + 30.0)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main())
