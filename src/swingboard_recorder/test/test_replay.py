"""swingboard-replay republishes a recorded bag with its timing, received by a real subscriber."""
from __future__ import annotations

import time

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock

from swingboard_msgs.msg import BoardState, TherapySetpoint
from swingboard_recorder.replay import in_simulated_order, schedule, selected
from swingboard_recorder.bag_reader import Bag, RawMessage


def test_schedule_scales_and_offsets(session_bag):
    bag = Bag(session_bag["directory"])
    plan = list(schedule(bag.messages(["/swingboard/board_state"]), rate=2.0, start_offset=1.0))
    assert len(plan) == 1200 - 200               # 200 Hz: the first second is skipped
    assert plan[0][0] == 0.0
    assert plan[-1][0] == pytest.approx((5.995 - 1.0) / 2.0, abs=1e-6)
    assert all(b[0] >= a[0] for a, b in zip(plan, plan[1:]))


def recorded(topic, message, log_time):
    return RawMessage(topic, type(message).__name__, log_time, log_time, serialize_message(message), None, None)


def stamped(kind, seconds):
    message = kind()
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(round(seconds * 1e9), 1_000_000_000)
    return message


def test_lockstep_replay_order_is_the_simulated_order():
    """As recorded by a session on this host: the setpoint answering t = 2.432 s reached the
    recorder after the board state of t = 2.436 s (a node replayed in that order waits for it)."""
    tick = Clock()
    tick.clock.nanosec = 436_000_000
    tick.clock.sec = 2
    arrivals = [("/swingboard/board_state", stamped(BoardState, 2.432)),
                ("/swingboard/setpoint", stamped(TherapySetpoint, 2.428)),
                ("/clock", tick),
                ("/swingboard/board_state", stamped(BoardState, 2.436)),
                ("/swingboard/setpoint", stamped(TherapySetpoint, 2.432)),
                ("/swingboard/setpoint", stamped(TherapySetpoint, 2.436))]
    plan = [(index * 0.001, recorded(topic, message, index)) for index, (topic, message) in enumerate(arrivals)]
    types = {"/swingboard/board_state": BoardState, "/swingboard/setpoint": TherapySetpoint, "/clock": Clock}
    for lookahead in (2, 1000):                    # the inversion is two messages deep
        ordered = list(in_simulated_order(plan, types, lookahead))
        assert [entry[1].log_time for entry in ordered] == [1, 0, 4, 2, 3, 5]
        assert [entry[0] for entry in ordered] == [0.001, 0.0, 0.004, 0.002, 0.003, 0.005]   # delays kept


def test_topic_selection():
    assert selected("/swingboard/board_state", None, [])
    assert not selected("/rosout", None, [])
    assert selected("/rosout", ["/rosout"], [])
    assert not selected("/swingboard/board_state", ["/swingboard/*"], ["*/board_state"])


@pytest.mark.node
def test_replay_keeps_order_bytes_and_timing(make_session_bag, ros_nodes, spin, processes):
    bag = make_session_bag("replayed", seconds=3.0)
    originals = bag["messages"]["/swingboard/board_state"]
    arrivals = []
    listener = ros_nodes.node("replay_listener")
    listener.create_subscription(
        BoardState, "/swingboard/board_state", lambda data: arrivals.append((time.monotonic(), data)),
        QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE), raw=True)
    executor = ros_nodes.executor(listener)
    rate = 2.0
    replay = processes.python(["-m", "swingboard_recorder.replay", str(bag["directory"]),
                               "--rate", str(rate), "--topics", "/swingboard/board_state",
                               "--wait", "3"], name="replay")
    assert spin(executor, lambda: len(arrivals) >= len(originals), 60.0), len(arrivals)
    assert replay.wait(timeout=30) == 0
    # compared decoded: CDR alignment padding bytes are not defined, so bytes may differ
    assert [deserialize_message(data, BoardState) for _, data in arrivals] == originals
    span = arrivals[-1][0] - arrivals[0][0]
    expected = (3.0 - 1 / 200) / rate
    assert 0.7 * expected < span < 1.5 * expected + 0.5, span   # generous: 2 shared cores


@pytest.mark.node
def test_replay_of_a_bad_bag_is_a_clear_error(tmp_path, processes):
    (tmp_path / "bad.mcap").write_bytes(b"garbage")
    replay = processes.python(["-m", "swingboard_recorder.replay", str(tmp_path / "bad.mcap")],
                              name="replay-bad")
    assert replay.wait(timeout=60) == 2
    log = open(replay.log_path).read()
    assert "swingboard-replay: error:" in log and "Traceback" not in log
