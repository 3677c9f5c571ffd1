"""``swingboard-replay BAG``: republish a recorded session on its topics with the original timing.

Messages are published as the recorded CDR bytes (no decoding), in recorded order, each at its
recorded receive time scaled by ``--rate``, so a session can be fed to the safety monitor or the
controller offline. ``/rosout`` and ``/parameter_events`` are not replayed unless named in
``--topics`` (every node publishes its own). Publishers offer the QoS the original publishers
offered (reliability, durability).

The bag's clock: a bag of the simulated bed holds ``/clock`` (the driver's simulated time), which
is replayed like any topic, so nodes run with ``use_sim_time:=true`` on the recorded time and
their freshness checks accept the recorded stamps. A bag without ``/clock`` gets one from the
recorded receive times with ``--clock`` (as ``ros2 bag play --clock``). ``--lockstep
TRIGGER:ANSWER`` replays in lockstep with a node under test: before each message on TRIGGER
(e.g. the board state) the replay waits, at most ``--stall-limit`` s, until the node answered the
previous one with a message on ANSWER stamped at least as late (e.g. its torque command). In
lockstep the messages go out in the order of their simulated instants (header stamps, /clock's
time), not of their arrival at the recorder: an answer to one step can reach the recorder after
the next step's trigger.

Usage::

    swingboard-replay BAG [--rate 1.0] [--start-offset S] [--topics T ...] [--exclude T ...]
                          [--loop] [--wait S] [--clock] [--lockstep TRIGGER:ANSWER]
                          [--stall-limit S] [--ros-args ...]
"""
from __future__ import annotations

import argparse
import fnmatch
import heapq
import sys
import time
from typing import Iterable, Iterator

from .bag_reader import Bag, BagReadError, RawMessage, bag_topics

NOT_REPLAYED_BY_DEFAULT = ("/rosout", "/parameter_events")
CLOCK = "/clock"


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


# How far the simulated-time order reaches: the recorder logs a message when it takes it, and the
# inversions seen were two messages deep (a few ms); 1000 messages are about a second of a bag.
SIM_ORDER_LOOKAHEAD = 1000


def in_simulated_order(plan: Iterable[tuple[float, RawMessage]], types: dict,
                       lookahead: int = SIM_ORDER_LOOKAHEAD) -> Iterator[tuple[float, RawMessage]]:
    """The ``(delay, message)`` entries of ``plan`` (in recorded order, see :func:`schedule`) in the
    order of their messages' simulated instants.

    The instant of a message is its header stamp, of a /clock message its time; a message with
    neither keeps the instant of the message before it. Equal instants keep their recorded order
    (the board state of step k before the answers to it). ``types``: topic -> message class.
    A message is moved at most ``lookahead`` messages later or earlier.
    """
    from rclpy.serialization import deserialize_message

    pending: list = []
    instant = -1
    for index, (delay, message) in enumerate(plan):
        decoded = deserialize_message(message.data, types[message.topic])
        if hasattr(decoded, "header"):
            instant = _stamp_ns(decoded)
        elif message.topic == CLOCK:
            instant = decoded.clock.sec * 1_000_000_000 + decoded.clock.nanosec
        heapq.heappush(pending, (instant, index, delay, message))
        if len(pending) > lookahead:
            yield heapq.heappop(pending)[2:]
    while pending:
        yield heapq.heappop(pending)[2:]


def _qos(profiles: list[dict]):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = all(p.get("reliability") != "best_effort" for p in profiles)
    latched = bool(profiles) and all(p.get("durability") == "transient_local" for p in profiles)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1 if latched else 100,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class Lockstep:
    """Waits, before each TRIGGER message, for the node's ANSWER to the previous one."""

    def __init__(self, node, trigger: str, trigger_type, answer: str, answer_type, stall_limit: float):
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.trigger, self.trigger_type, self.stall_limit = trigger, trigger_type, stall_limit
        self.stalls = 0
        self._newest = -1
        self._pending: int | None = None    # stamp (ns) of the last trigger published
        node.create_subscription(answer_type, answer, self._on_answer,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))

    def _on_answer(self, message) -> None:
        self._newest = max(self._newest, _stamp_ns(message))

    def before(self, message: RawMessage, spin) -> None:
        """Called before publishing ``message``: if it is a trigger, wait for the previous answer."""
        if message.topic != self.trigger:
            return
        if self._pending is not None:
            deadline = time.monotonic() + self.stall_limit
            while self._newest < self._pending and time.monotonic() < deadline:
                spin(0.002)
            self.stalls += self._newest < self._pending
        from rclpy.serialization import deserialize_message

        self._pending = _stamp_ns(deserialize_message(message.data, self.trigger_type))


def _stamp_ns(message) -> int:
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def replay(node, bag: Bag, rate: float, start_offset: float, topics, exclude, loop: bool,
           wait: float, clock: bool = False, lockstep: tuple[str, str] | None = None,
           stall_limit: float = 2.0, executor=None) -> dict:
    """Publish the bag on ``node``; returns counts, the worst lateness (s) and lockstep stalls.

    ``clock``: publish ``/clock`` from the receive times when the bag holds none. ``lockstep``:
    ``(trigger, answer)`` topics (see the module docstring); ``executor`` spins ``node`` to take
    the answers (one is made when None).
    """
    from .recorder_node import message_class

    recorded = bag_topics(bag)
    publishers = {}
    for topic, info in sorted(recorded.items()):
        if selected(topic, topics, exclude):
            publishers[topic] = node.create_publisher(message_class(info["type"]), topic,
                                                      _qos(info["offered_qos_profiles"]))
    if not publishers:
        raise BagReadError("no recorded topic matches the topic selection")
    clock_publisher = None
    if clock and CLOCK not in recorded:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        clock_publisher = node.create_publisher(Clock, CLOCK, QoSProfile(depth=1,
                                                                         reliability=ReliabilityPolicy.RELIABLE))
    step, spin = None, time.sleep
    if lockstep is not None:
        trigger, answer = lockstep
        if trigger not in publishers:
            raise BagReadError(f"--lockstep: {trigger} is not replayed")
        if answer not in recorded:
            raise BagReadError(f"--lockstep: the bag does not hold {answer}, so its type is unknown")
        step = Lockstep(node, trigger, message_class(recorded[trigger]["type"]), answer,
                        message_class(recorded[answer]["type"]), stall_limit)
        if executor is None:
            from rclpy.executors import SingleThreadedExecutor

            executor = SingleThreadedExecutor(context=node.context)
            executor.add_node(node)
        spin = lambda seconds: executor.spin_once(timeout_sec=seconds)  # noqa: E731
    time.sleep(wait)   # discovery: let subscribers match before the first message
    published, worst_late = 0, 0.0
    types = {topic: message_class(recorded[topic]["type"]) for topic in publishers}
    while True:
        start = time.monotonic()
        plan = schedule(bag.messages(publishers), rate, start_offset)
        if step is not None:
            plan = in_simulated_order(plan, types)
        for delay, message in plan:
            if step is not None:
                waited = time.monotonic()
                step.before(message, spin)
                start += time.monotonic() - waited          # waiting for the node is not lateness
            late = time.monotonic() - start - delay
            if late < 0:
                time.sleep(-late)
            else:
                worst_late = max(worst_late, late)
            if clock_publisher is not None:
                from rosgraph_msgs.msg import Clock

                tick = Clock()
                tick.clock.sec, tick.clock.nanosec = divmod(message.log_time, 1_000_000_000)
                clock_publisher.publish(tick)
            publishers[message.topic].publish(message.data)
            published += 1
        if not loop:
            break
    return {"published": published, "topics": len(publishers), "worst_late": worst_late,
            "stalls": step.stalls if step is not None else 0}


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
    parser.add_argument("--clock", action="store_true",
                        help="publish /clock from the receive times if the bag holds none (a bag of the "
                             "simulated bed holds the driver's /clock, replayed as recorded)")
    parser.add_argument("--lockstep", metavar="TRIGGER:ANSWER",
                        help="before each TRIGGER message wait for the node's ANSWER to the previous one, e.g. "
                             "/swingboard/board_state:/swingboard/torque_command")
    parser.add_argument("--stall-limit", type=float, default=2.0, help="s a lockstep wait lasts at most")
    args = parser.parse_args(remove_ros_args(argv)[1:])
    lockstep = None
    if args.lockstep:
        trigger, sep, answer = args.lockstep.partition(":")
        if not sep or not trigger or not answer:
            print("swingboard-replay: error: --lockstep wants TRIGGER:ANSWER", file=sys.stderr)
            return 2
        lockstep = (trigger, answer)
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
                        args.loop, args.wait, args.clock, lockstep, args.stall_limit)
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
