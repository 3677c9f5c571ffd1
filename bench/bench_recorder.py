"""Recorder throughput, drops and CPU at the full rate of the bed.

Three publisher processes (like driver, controller and trajectory generator) send what the running
system sends - setpoint, torque command, board state and controller state at 1 kHz each, safety
status at 100 Hz, session status at 10 Hz, one event a second - for ``--duration`` seconds (the issue's figure is 10 minutes: ``--duration 600``). The
recorder node runs as its own process (from the source tree); after it is stopped with SIGINT the
bag is read back with mcap's reader and every topic's message count is compared with what was
published. CPU is the recorder process's user+system time over 95 % of the publishing window, as a
share of one core. Baseline in the same run: a bare rclpy process subscribing raw to the same
topics and discarding the bytes (what receiving alone costs).

Usage: .venv/bin/python bench/bench_recorder.py [--duration 60] [--baseline-duration 20]
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
SOURCES = [ROOT / "src" / p for p in ("swingboard_recorder", "swingboard_common")]

PUBLISHER = r'''
import json, sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from swingboard_msgs.msg import (BoardState, ControllerState, SafetyStatus, SessionStatus,
                                 TherapySetpoint, TorqueCommand)
from std_msgs.msg import String
from swingboard_common import names
from swingboard_common.qos import CONTROL, LATCHED, STATUS
duration, out, group, depth = float(sys.argv[1]), sys.argv[2], sys.argv[3], int(sys.argv[4])
if depth:   # --publisher-depth: the project's profiles with a deeper writer history
    from copy import copy
    CONTROL, STATUS = copy(CONTROL), copy(STATUS)
    CONTROL.depth = STATUS.depth = depth
# (type, topic, qos, every n-th 1 kHz tick) per process, as the nodes of the bed publish them
GROUPS = {
    "driver": [(BoardState, names.BOARD_STATE, CONTROL, 1)],
    "controller": [(TorqueCommand, names.TORQUE_COMMAND, CONTROL, 1),
                   (ControllerState, names.CONTROLLER_STATE, CONTROL, 1),
                   (SafetyStatus, names.SAFETY_STATUS, STATUS, 10)],
    "generator": [(TherapySetpoint, names.SETPOINT, CONTROL, 1),
                  (SessionStatus, names.SESSION_STATUS, LATCHED, 100),
                  (String, names.EVENTS, STATUS, 1000)],
}
rclpy.init()
node = rclpy.create_node("bench_" + group)
publishers = [(node.create_publisher(t, topic, qos), t, every) for t, topic, qos, every in GROUPS[group]]
executor = SingleThreadedExecutor(); executor.add_node(node)
deadline = time.monotonic() + 30
while time.monotonic() < deadline and min(p.get_subscription_count() for p, _, _ in publishers) < 1:
    executor.spin_once(timeout_sec=0.05)
time.sleep(1.0)   # let the recorder finish matching (reliable, volatile: nothing sent before is kept)
counts = {p.topic_name: 0 for p, _, _ in publishers}
state = {"tick": 0}
def tick():
    i = state["tick"] = state["tick"] + 1
    stamp = node.get_clock().now().to_msg()
    for publisher, msg_type, every in publishers:
        if i % every:
            continue
        msg = msg_type()
        if hasattr(msg, "header"):
            msg.header.stamp = stamp
        else:
            msg.data = f"bench event {i}"
        publisher.publish(msg)
        counts[publisher.topic_name] += 1
node.create_timer(0.001, tick)
start = time.monotonic()
print("PUBLISHING", flush=True)
while time.monotonic() - start < duration:
    executor.spin_once(timeout_sec=0.01)
elapsed = time.monotonic() - start
print("DONE", flush=True)
time.sleep(2.0)  # reliable delivery of the tail
json.dump({"counts": counts, "elapsed": elapsed}, open(out, "w"))
node.destroy_node(); rclpy.shutdown()
'''

NULL_SUBSCRIBER = r'''
import rclpy, time
from rclpy.executors import SingleThreadedExecutor
from swingboard_common.qos import RECORDER
import importlib
rclpy.init()
node = rclpy.create_node("bench_null_subscriber")
subscriptions, counts = {}, {"n": 0}
def count(_data): counts["n"] += 1
def discover():
    for topic, types in node.get_topic_names_and_types():
        if topic.startswith("/swingboard/") and topic not in subscriptions:
            pkg, ns, name = types[0].split("/")
            msg_type = getattr(importlib.import_module(f"{pkg}.{ns}"), name)
            subscriptions[topic] = node.create_subscription(msg_type, topic, count, RECORDER, raw=True)
node.create_timer(0.5, discover)
import os
if os.environ.get("BENCH_EXECUTOR") == "events":
    from rclpy.experimental import EventsExecutor as SingleThreadedExecutor
executor = SingleThreadedExecutor(); executor.add_node(node)
try:
    executor.spin()
except BaseException:
    pass
'''


def cpu_seconds(pid: int) -> float:
    fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def environment() -> dict:
    env = dict(os.environ)
    env.update(FASTDDS_DEFAULT_PROFILES_FILE=str(ROOT / "config/dds/fastdds_loopback.xml"),
               FASTRTPS_DEFAULT_PROFILES_FILE=str(ROOT / "config/dds/fastdds_loopback.xml"),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", RMW_IMPLEMENTATION="rmw_fastrtps_cpp",
               ROS_DOMAIN_ID=env.get("BENCH_ROS_DOMAIN_ID", "97"), PYTHONUNBUFFERED="1",
               PYTHONPATH=os.pathsep.join(map(str, SOURCES)))
    env.pop("ROS_STATIC_PEERS", None)
    venv = ROOT / ".venv"
    env["AMENT_PREFIX_PATH"] = str(venv) + (os.pathsep + env["AMENT_PREFIX_PATH"]
                                            if env.get("AMENT_PREFIX_PATH") else "")
    return env


def measure(subscriber_argv: list[str], duration: float, work: pathlib.Path, label: str,
            publisher_depth: int = 0) -> dict:
    """Run the three publishers against one subscriber process; returns counts and its CPU share."""
    env = environment()
    log = open(work / f"{label}.log", "wb")
    subscriber = subprocess.Popen(subscriber_argv, env=env, stdout=log, stderr=subprocess.STDOUT,
                                  start_new_session=True)
    publishers = []
    try:
        for group in ("driver", "controller", "generator"):
            counts_file = work / f"{label}-{group}.json"
            publishers.append((subprocess.Popen(
                [sys.executable, "-c", PUBLISHER, str(duration), str(counts_file), group,
                 str(publisher_depth)], env=env,
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True, text=True),
                counts_file))
        for publisher, _ in publishers:
            for line in publisher.stdout:
                if line.startswith("PUBLISHING"):
                    break
        cpu_start, wall_start = cpu_seconds(subscriber.pid), time.monotonic()
        time.sleep(0.95 * duration)
        cpu_end, wall_end = cpu_seconds(subscriber.pid), time.monotonic()
        for publisher, _ in publishers:
            publisher.wait(timeout=duration + 60)
    finally:
        subscriber.send_signal(signal.SIGINT)
        try:
            subscriber.wait(timeout=60)
        except subprocess.TimeoutExpired:
            subscriber.kill()
            subscriber.wait()
        for publisher, _ in publishers:
            if publisher.poll() is None:
                publisher.kill()
        log.close()
    counts, elapsed = {}, 0.0
    for _, counts_file in publishers:
        published = json.loads(counts_file.read_text())
        counts.update(published["counts"])
        elapsed = max(elapsed, published["elapsed"])
    return {"published": counts, "elapsed": elapsed,
            "cpu_share": (cpu_end - cpu_start) / (wall_end - wall_start),
            "exit_code": subscriber.returncode}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="s of publishing (default 60)")
    parser.add_argument("--baseline-duration", type=float, default=20.0,
                        help="s for the bare-subscriber baseline (0 = skip)")
    parser.add_argument("--compression", default="zstd", choices=("zstd", "lz4", "none"))
    parser.add_argument("--publisher-depth", type=int, default=0,
                        help="writer history depth of the publishers (0 = the project's QoS, depth 10)")
    args = parser.parse_args()
    sys.path[:0] = [str(p) for p in SOURCES]
    from swingboard_recorder.bag_reader import Bag

    with tempfile.TemporaryDirectory(prefix="bench-recorder-") as tmp:
        work = pathlib.Path(tmp)
        recorder = [sys.executable, "-m", "swingboard_recorder.recorder_node", "--ros-args",
                    "-p", f"output_directory:={work}", "-p", "session_id:=bench",
                    "-p", f"compression:={args.compression}", "-p", "topics:=['/swingboard/*']"]
        result = measure(recorder, args.duration, work, "recorder", args.publisher_depth)
        recorded: dict[str, int] = {}
        bag = Bag(work / "bench")
        for message in bag.messages():
            recorded[message.topic] = recorded.get(message.topic, 0) + 1
        size = sum(p.stat().st_size for p in (work / "bench").glob("*.mcap"))
        total_published = sum(result["published"].values())
        total_recorded = sum(recorded.get(t, 0) for t in result["published"])
        print(f"recorder bench: {args.duration:.0f} s of simulated session, compression {args.compression}, "
              f"publisher depth {args.publisher_depth or 'project QoS (10)'}")
        print(f"{'topic':34s} {'published':>10s} {'recorded':>10s} {'dropped':>8s}")
        for topic, n in sorted(result["published"].items()):
            print(f"{topic:34s} {n:10d} {recorded.get(topic, 0):10d} {n - recorded.get(topic, 0):8d}")
        print(f"total: {total_published} published, {total_recorded} recorded, "
              f"{total_published - total_recorded} dropped")
        print(f"throughput: {total_recorded / result['elapsed']:.0f} messages/s over {result['elapsed']:.1f} s")
        print(f"recorder CPU: {100 * result['cpu_share']:.1f} % of one core; bag {size / 2**20:.1f} MiB; "
              f"recorder exit code {result['exit_code']}; problems: {bag.problems or 'none'}")
        closing = [line for line in (work / "recorder.log").read_text().splitlines() if "queue overflows" in line]
        print(f"recorder's own count: {closing[-1].split(']: ', 1)[-1] if closing else 'no closing line'}")
        if args.baseline_duration > 0:
            baseline = measure([sys.executable, "-c", NULL_SUBSCRIBER], args.baseline_duration, work,
                               "baseline", args.publisher_depth)
            print(f"baseline (bare raw rclpy subscriber, {args.baseline_duration:.0f} s): "
                  f"{100 * baseline['cpu_share']:.1f} % of one core; recorder/baseline CPU ratio "
                  f"{result['cpu_share'] / max(baseline['cpu_share'], 1e-9):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
