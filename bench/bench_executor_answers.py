"""How fast an rclpy node answers, spun by a SingleThreadedExecutor or a MultiThreadedExecutor.

The lockstep question of the driver (docs/driver.md, "Blocking requests"): a pinger process
publishes one message and waits until the answerer process has answered it on three topics (as a
lockstep step waits for its three answers); the answerer takes the ping in a callback (with
``mt``: in a MutuallyExclusiveCallbackGroup of its own on a MultiThreadedExecutor of 2 threads,
beside a 50 ms and a 1 s timer, as the driver's). Prints round trips, p50/p99 and the answerer's
CPU share per executor, with the load average. Run on a ROS domain of its own::

    ROS_DOMAIN_ID=187 .venv/bin/python bench/bench_executor_answers.py [--seconds 8] [--repeat 2]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

TOPICS = 3


def answer(mode: str, seconds: float) -> None:
    import rclpy
    from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int64

    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
    rclpy.init()
    node = Node("answerer")
    group = MutuallyExclusiveCallbackGroup() if mode == "mt" else None
    pongs = [node.create_publisher(Int64, f"pong{i}", qos) for i in range(TOPICS)]

    def on_ping(message):
        for publisher in pongs:
            publisher.publish(message)
    node.create_subscription(Int64, "ping", on_ping, qos, callback_group=group)
    node.create_timer(0.05, lambda: None)
    node.create_timer(1.0, lambda: None)
    executor = SingleThreadedExecutor() if mode == "st" else MultiThreadedExecutor(2)
    executor.add_node(node)
    start, cpu = time.monotonic(), time.process_time()
    while time.monotonic() < start + seconds:
        executor.spin_once(timeout_sec=0.1)
    print(f"answerer {mode}: cpu {100 * (time.process_time() - cpu) / (time.monotonic() - start):.1f} % of a core",
          flush=True)


def ping(mode: str, seconds: float) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int64

    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
    rclpy.init()
    node = Node("pinger")
    got: dict = {}
    publisher = node.create_publisher(Int64, "ping", qos)
    for i in range(TOPICS):
        node.create_subscription(Int64, f"pong{i}", lambda m, i=i: got.__setitem__(i, m.data), qos)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and not (node.count_subscribers("ping") and
                                                all(node.count_publishers(f"pong{i}") for i in range(TOPICS))):
        executor.spin_once(timeout_sec=0.05)
    time.sleep(0.5)
    k, start, latencies = 0, time.monotonic(), []
    while time.monotonic() - start < seconds:
        k += 1
        sent = time.monotonic()
        publisher.publish(Int64(data=k))
        while not all(got.get(i) == k for i in range(TOPICS)) and time.monotonic() - sent < 2.0:
            executor.spin_once(timeout_sec=0.5)
        latencies.append(time.monotonic() - sent)
    latencies.sort()
    print(f"pinger vs {mode}: {k} round trips in {seconds:g} s, p50 {latencies[len(latencies) // 2] * 1e3:.2f} ms, "
          f"p99 {latencies[int(len(latencies) * 0.99)] * 1e3:.2f} ms", flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--role", choices=["answer", "ping"], help=argparse.SUPPRESS)
    parser.add_argument("--mode", choices=["st", "mt"], help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role == "answer":
        answer(args.mode, args.seconds + 14.0)
        return 0
    if args.role == "ping":
        ping(args.mode, args.seconds)
        return 0
    print("load average (1/5/15) before: " + " ".join(f"{x:.2f}" for x in os.getloadavg()), flush=True)
    for _ in range(args.repeat):
        for mode in ("st", "mt"):
            answerer = subprocess.Popen([sys.executable, __file__, "--role", "answer", "--mode", mode,
                                         "--seconds", str(args.seconds)])
            try:
                subprocess.run([sys.executable, __file__, "--role", "ping", "--mode", mode,
                                "--seconds", str(args.seconds)], check=True, timeout=args.seconds + 60)
            finally:
                answerer.wait(timeout=args.seconds + 60)
    print("load average (1/5/15) after: " + " ".join(f"{x:.2f}" for x in os.getloadavg()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
