"""Which rclpy executor a swingboard node can spin in: SingleThreadedExecutor vs EventsExecutor.

Each executor runs in a child process of its own (killed after ``--timeout`` s if it hangs) that
does what a loop node needs: it spins in the main thread (as ``swingboard_common.entry.run_node``
does) a node with a 10 ms wall-clock timer and a subscription, and a node on simulated time with
a 10 ms timer, while a Python thread beside it (as the driver's cyclic thread or the safety
monitor's intake thread) runs 400 iterations of 5 ms, publishing ``/clock`` every 4 ms of
simulated time and a message every 10th iteration. It prints per executor: the iterations the
thread got through, the timers fired (wall, simulated), the messages taken, and the process CPU
(% of one core), with the load average. A benchmark only: nothing here is a test.

    .venv/bin/python bench/bench_executor.py [--timeout 20]
"""
from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import time

from session_runner import reexec_under_env_sh

ROOT = pathlib.Path(__file__).resolve().parents[1]
ENV_MARKER = "SWINGBOARD_BENCH_EXECUTOR_ENV"
DOMAIN_IDS = range(230, 233)
ITERATIONS = 400


def child(kind: str) -> int:
    import threading

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    rclpy.init()
    node = Node("bench_executor")
    sim = Node("bench_executor_sim", parameter_overrides=[Parameter("use_sim_time", value=True)])
    side = Node("bench_executor_side")                 # not in the executor: the thread publishes with it
    clock_publisher = side.create_publisher(Clock, "/clock", 10)
    publisher = side.create_publisher(String, "bench_executor", 10)
    wall, simulated, taken, done = [], [], [], [0]
    node.create_timer(0.01, lambda: wall.append(1))
    sim.create_timer(0.01, lambda: simulated.append(1))
    node.create_subscription(String, "bench_executor", taken.append, 10)

    def beside():
        time.sleep(0.5)
        cpu0, wall0 = time.process_time(), time.monotonic()
        for i in range(1, ITERATIONS + 1):
            done[0] = i
            if i % 4 == 0:
                clock = Clock()
                clock.clock.sec, clock.clock.nanosec = divmod(i * 1_000_000, 1_000_000_000)
                clock_publisher.publish(clock)
            if i % 10 == 0:
                publisher.publish(String(data=str(i)))
            time.sleep(0.005)
        cpu = (time.process_time() - cpu0) / (time.monotonic() - wall0)
        print(f"  {kind:6s}: thread beside it ran {done[0]}/{ITERATIONS} iterations; wall timer fired {len(wall)}, "
              f"sim-time timer {len(simulated)} (expected ~{ITERATIONS // 2} and {ITERATIONS // 10}); "
              f"messages taken {len(taken)}/{ITERATIONS // 10}; process CPU {cpu * 100:.0f} % of one core", flush=True)
        os._exit(0)

    threading.Thread(target=beside, daemon=True).start()
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor()
    else:
        executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(sim)
    executor.spin()
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--timeout", type=float, default=20.0, help="s before a hung child is killed")
    parser.add_argument("--child", choices=["single", "events"], help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        return child(args.child)
    reexec_under_env_sh(__file__, ENV_MARKER, argv)
    from swingboard_common.domains import reserve_domain_id

    with reserve_domain_id(DOMAIN_IDS) as domain_id:
        os.environ["ROS_DOMAIN_ID"] = str(domain_id)
        print(f"bench_executor: rclpy {_version()}, ROS_DOMAIN_ID={domain_id}, load average "
              f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}")
        for kind in ("single", "events"):
            process = subprocess.Popen([sys.executable, str(pathlib.Path(__file__).resolve()), "--child", kind],
                                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            try:
                output, _ = process.communicate(timeout=args.timeout)
                lines = [line for line in output.splitlines() if line.startswith("  ")]
                print("\n".join(lines) or f"  {kind:6s}: no figures (exit {process.returncode})")
            except subprocess.TimeoutExpired:
                process.kill()                            # only the child started here, by PID
                process.wait()
                print(f"  {kind:6s}: HUNG: the thread beside it did not get through {ITERATIONS} iterations of 5 ms "
                      f"within {args.timeout:g} s; killed")
            print(f"          load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


def _version() -> str:
    try:
        from importlib.metadata import version
        return version("ros-jazzy-rclpy")
    except Exception:      # the wheel's distribution name differs: not important for the figures
        return "?"


if __name__ == "__main__":
    sys.exit(main())
