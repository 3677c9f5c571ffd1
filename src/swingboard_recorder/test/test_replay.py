"""swingboard-replay republishes a recorded bag with its timing, received by a real subscriber."""
from __future__ import annotations

import time

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from swingboard_msgs.msg import BoardState
from swingboard_recorder.replay import schedule, selected
from swingboard_recorder.bag_reader import Bag


def test_schedule_scales_and_offsets(session_bag):
    bag = Bag(session_bag["directory"])
    plan = list(schedule(bag.messages(["/swingboard/board_state"]), rate=2.0, start_offset=1.0))
    assert len(plan) == 1200 - 200               # 200 Hz: the first second is skipped
    assert plan[0][0] == 0.0
    assert plan[-1][0] == pytest.approx((5.995 - 1.0) / 2.0, abs=1e-6)
    assert all(b[0] >= a[0] for a, b in zip(plan, plan[1:]))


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
