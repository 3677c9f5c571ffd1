"""``swingboard-replay BAG``: republish a recorded session on its topics with the original timing.

Messages are published as the recorded CDR bytes (no decoding), in recorded order, each at its
recorded receive time scaled by ``--rate``, so a session can be fed to the safety monitor or the
controller offline. ``/rosout`` and ``/parameter_events`` are not replayed unless named in
``--topics`` (every node publishes its own). Publishers offer the QoS the original publishers
offered (reliability, durability).

Usage::

    swingboard-replay BAG [--rate 1.0] [--start-offset S] [--topics T ...] [--exclude T ...]
                          [--loop] [--wait S] [--ros-args ...]
"""
from __future__ import annotations

import argparse
import fnmatch
import sys
import time
from typing import Iterable, Iterator

from .bag_reader import Bag, BagReadError, RawMessage, bag_topics

NOT_REPLAYED_BY_DEFAULT = ("/rosout", "/parameter_events")


def selected(topic: str, topics: list[str] | None, exclude: list[str]) -> bool:
    """Whether ``topic`` is replayed: in ``topics`` (patterns; None = all but the defaults) and not excluded."""
    if any(fnmatch.fnmatchcase(topic, pattern) for pattern in exclude):
        return False
    if topics:
        return any(fnmatch.fnmatchcase(topic, pattern) for pattern in topics)
    return topic not in NOT_REPLAYED_BY_DEFAULT


def schedule(messages: Iterable[RawMessage], rate: float, start_offset: float) -> Iterator[tuple[float, RawMessage]]:
    """``(delay, message)``: seconds after the replay start at which each message is due.

    The first message at or after ``start_offset`` s into the recording is due at 0; later ones at
    their recorded time difference divided by ``rate``.
    """
    first_ns = origin_ns = None
    for message in messages:
        if first_ns is None:
            first_ns = message.log_time
        if message.log_time - first_ns < start_offset * 1e9:
            continue
        if origin_ns is None:
            origin_ns = message.log_time
        yield max(0.0, (message.log_time - origin_ns) * 1e-9 / rate), message


def _qos(profiles: list[dict]):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = all(p.get("reliability") != "best_effort" for p in profiles)
    latched = bool(profiles) and all(p.get("durability") == "transient_local" for p in profiles)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1 if latched else 100,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def replay(node, bag: Bag, rate: float, start_offset: float, topics, exclude, loop: bool,
           wait: float) -> dict:
    """Publish the bag on ``node``; returns counts and the worst lateness (s)."""
    from .recorder_node import message_class

    publishers = {}
    for topic, info in sorted(bag_topics(bag).items()):
        if selected(topic, topics, exclude):
            publishers[topic] = node.create_publisher(message_class(info["type"]), topic,
                                                      _qos(info["offered_qos_profiles"]))
    if not publishers:
        raise BagReadError("no recorded topic matches the topic selection")
    time.sleep(wait)   # discovery: let subscribers match before the first message
    published, worst_late = 0, 0.0
    while True:
        start = time.monotonic()
        for delay, message in schedule(bag.messages(publishers), rate, start_offset):
            late = time.monotonic() - start - delay
            if late < 0:
                time.sleep(-late)
            else:
                worst_late = max(worst_late, late)
            publishers[message.topic].publish(message.data)
            published += 1
        if not loop:
            break
    return {"published": published, "topics": len(publishers), "worst_late": worst_late}


def main(argv=None) -> int:
    import rclpy
    from rclpy.utilities import remove_ros_args

    argv = sys.argv if argv is None else argv
    parser = argparse.ArgumentParser(prog="swingboard-replay", description=__doc__.splitlines()[0])
    parser.add_argument("bag", help="bag directory or .mcap file")
    parser.add_argument("--rate", type=float, default=1.0, help="time scale: 2 = twice as fast")
    parser.add_argument("--start-offset", type=float, default=0.0, help="s into the recording to start at")
    parser.add_argument("--topics", nargs="+", help="topics (glob patterns) to replay; default all")
    parser.add_argument("--exclude", nargs="+", default=[], help="topics (glob patterns) not to replay")
    parser.add_argument("--loop", action="store_true", help="start over at the end, until Ctrl-C")
    parser.add_argument("--wait", type=float, default=1.0, help="s to wait for subscribers to match")
    args = parser.parse_args(remove_ros_args(argv)[1:])
    if not args.rate > 0 or args.start_offset < 0 or args.wait < 0:
        print("swingboard-replay: error: --rate must be > 0, --start-offset and --wait >= 0", file=sys.stderr)
        return 2
    try:
        bag = Bag(args.bag)
    except BagReadError as error:
        print(f"swingboard-replay: error: {error}", file=sys.stderr)
        return 2
    rclpy.init(args=argv)
    node = rclpy.create_node("swingboard_replay")
    code = 0
    try:
        result = replay(node, bag, args.rate, args.start_offset, args.topics, args.exclude,
                        args.loop, args.wait)
        print(f"swingboard-replay: published {result['published']} messages on {result['topics']} "
              f"topics; worst lateness {1000 * result['worst_late']:.1f} ms")
    except BagReadError as error:
        print(f"swingboard-replay: error: {error}", file=sys.stderr)
        code = 2
    except KeyboardInterrupt:
        pass
    except (ImportError, AttributeError, ValueError) as error:
        print(f"swingboard-replay: error: cannot publish the recorded types ({error})", file=sys.stderr)
        code = 2
    finally:
        for problem in bag.problems:
            print(f"swingboard-replay: warning: {problem}", file=sys.stderr)
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
