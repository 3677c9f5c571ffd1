"""The recorder node with real rclpy publishers; bags read back with mcap + mcap_ros2."""
from __future__ import annotations

import os
import signal
import sys
import time

import pytest
import yaml
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message

from swingboard_common.qos import CONTROL, LATCHED, STATUS
from std_msgs.msg import Bool
from swingboard_msgs.msg import (BoardState, Fault, SafetyStatus, SessionStatus, TherapySetpoint,
                                 TorqueCommand)
from swingboard_recorder import definitions
from swingboard_recorder.recorder_node import RecorderNode

pytestmark = pytest.mark.node


def _wait_matched(executor, spin, publishers, timeout=15.0):
    assert spin(executor, lambda: all(p.get_subscription_count() >= 1 for p in publishers), timeout), \
        "recorder did not subscribe"


def test_records_real_messages_field_by_field(ros_nodes, spin, tmp_path, assert_same_message):
    source = ros_nodes.node("controller")
    source.declare_parameter("feedback_gain", 12.5)
    board_pub = source.create_publisher(BoardState, "/swingboard/board_state", CONTROL)
    setpoint_pub = source.create_publisher(TherapySetpoint, "/swingboard/setpoint", CONTROL)
    safety_pub = source.create_publisher(SafetyStatus, "/swingboard/safety_status", STATUS)
    session_pub = source.create_publisher(SessionStatus, "/swingboard/session_status", LATCHED)
    latched = SessionStatus(state=2, state_name="RUNNING", profile="head", cycle=3, last_event="start")
    session_pub.publish(latched)   # before the recorder exists: transient-local must bring it
    recorder = ros_nodes.node(RecorderNode, parameter_overrides=[
        Parameter("output_directory", value=str(tmp_path)), Parameter("session_id", value="rec"),
        Parameter("topics", value=["/swingboard/*"]), Parameter("compression", value="lz4")])
    executor = ros_nodes.executor(source, recorder)
    _wait_matched(executor, spin, [board_pub, setpoint_pub, safety_pub, session_pub])
    sent = {"/swingboard/board_state": [], "/swingboard/setpoint": [], "/swingboard/safety_status": []}
    for i in range(300):
        board = BoardState(crank_angle=0.01 * i, board_angle=-0.002 * i, drive_state=4,
                           fault_flags=i % 7, simulated=True)
        board.header.stamp.sec, board.header.frame_id = i, "A"
        board.board_point_velocity.x = 0.1 * i
        setpoint = TherapySetpoint(board_angle=0.5, cycle_index=i // 100, profile="head", phase=2)
        board_pub.publish(board)
        setpoint_pub.publish(setpoint)
        sent["/swingboard/board_state"].append(board)
        sent["/swingboard/setpoint"].append(setpoint)
        if i % 30 == 0:
            status = SafetyStatus(level=i % 3, stop_category=1, sequence=i, active_faults=[
                Fault(code=i, name="board_speed", text=f"speed {i}", level=2, stop_category=1)] * (i % 3))
            safety_pub.publish(status)
            sent["/swingboard/safety_status"].append(status)
        executor.spin_once(timeout_sec=0)
    expected = sum(len(v) for v in sent.values()) + 1
    assert spin(executor, lambda: recorder.received >= expected, 20.0), recorder.received
    assert spin(executor, lambda: "/controller" in recorder.parameters_stored, 20.0)
    recorder.destroy_node()

    path = tmp_path / "rec" / "rec_0.mcap"
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        got = {}
        for _, channel, _, decoded in reader.iter_decoded_messages(log_time_order=False):
            got.setdefault(channel.topic, []).append(decoded)
        stream.seek(0)
        summary = make_reader(stream).get_summary()
        stream.seek(0)
        records = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    for topic, messages in sent.items():
        assert len(got[topic]) == len(messages), topic
        for decoded, original in zip(got[topic], messages):
            assert_same_message(decoded, original, topic)
    assert len(got["/swingboard/session_status"]) == 1
    assert_same_message(got["/swingboard/session_status"][0], latched)
    assert all(c.compression == "lz4" for c in summary.chunk_indexes)
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        # the hash the publishers announce on the graph equals the installed .json's
        assert channel.metadata["topic_type_hash"] == definitions.type_description_hash(schema.name)
    qos = yaml.safe_load(next(c for c in summary.channels.values()
                              if c.topic == "/swingboard/session_status").metadata["offered_qos_profiles"])
    assert qos[0]["durability"] == "transient_local" and qos[0]["reliability"] == "reliable"
    assert records["swingboard/parameters/controller"]["feedback_gain"] == "12.5"
    assert records["swingboard/session"]["session_id"] == "rec"
    info = yaml.safe_load((tmp_path / "rec" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    # every topic of the bed was subscribed from the start: declared, also those without messages
    assert counts == {channel.topic: summary.statistics.channel_message_counts.get(i, 0)
                      for i, channel in summary.channels.items()}
    assert counts["/swingboard/hand_switch"] == 0
    assert info["message_count"] == summary.statistics.message_count


def test_bad_parameters_are_refused(ros_nodes, tmp_path):
    with pytest.raises(ValueError, match="compression"):
        ros_nodes.node(RecorderNode, parameter_overrides=[
            Parameter("output_directory", value=str(tmp_path)), Parameter("compression", value="gzip")])
    with pytest.raises(ValueError, match="session_id"):
        ros_nodes.node(RecorderNode, parameter_overrides=[
            Parameter("output_directory", value=str(tmp_path)), Parameter("session_id", value="../x")])
    assert not any(tmp_path.iterdir())


def _read_until_damage(path):
    """Messages of a possibly cut-off file with mcap's sequential reader, up to the damage."""
    out = []
    with open(path, "rb") as stream:
        try:
            for record in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record, Message):
                    out.append(record)
        except Exception as error:   # the reader stops where the file was cut
            return out, error
    return out, None


@pytest.mark.damaged_bags
def test_sigkill_loses_at_most_the_chunk_in_progress(ros_nodes, spin, processes, tmp_path):
    recorder = processes.python(["-m", "swingboard_recorder.recorder_node", "--ros-args",
                                 "-p", f"output_directory:={tmp_path}", "-p", "session_id:=killed",
                                 "-p", "topics:=['/swingboard/board_state']",
                                 "-p", "chunk_interval:=0.2"], name="recorder")
    source = ros_nodes.node("board_source")
    publisher = source.create_publisher(BoardState, "/swingboard/board_state", CONTROL)
    executor = ros_nodes.executor(source)
    _wait_matched(executor, spin, [publisher], timeout=30.0)
    spin(executor, lambda: False, 0.5)
    for i in range(400):                      # batch A: must all survive the kill
        publisher.publish(BoardState(crank_angle=float(i)))
        time.sleep(0.002)
    spin(executor, lambda: False, 3.0)        # chunk closed after 0.2 s; generous on a busy machine
    for i in range(400, 450):                 # batch B: in the chunk being filled, may be lost
        publisher.publish(BoardState(crank_angle=float(i)))
    os.kill(recorder.pid, signal.SIGKILL)
    recorder.wait(timeout=10)

    path = tmp_path / "killed" / "killed_0.mcap"
    messages, error = _read_until_damage(path)
    assert error is not None, "a killed recording has no footer"
    values = [deserialize_message(m.data, BoardState).crank_angle for m in messages]
    assert values == [float(i) for i in range(len(values))], "a gap inside the recording"
    assert len(values) >= 400, f"only {len(values)} of batch A survived"
    info = yaml.safe_load((tmp_path / "killed" / "metadata.yaml").read_text())
    assert info["rosbag2_bagfile_information"]["relative_file_paths"] == ["killed_0.mcap"]

    from swingboard_recorder.bag_reader import Bag
    bag = Bag(tmp_path / "killed")
    assert len([m for m in bag.messages() if m.topic == "/swingboard/board_state"]) == len(values)
    assert any("cut off" in p for p in bag.problems)


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM])
def test_a_stopped_recorder_closes_a_complete_bag(ros_nodes, spin, processes, tmp_path, stop_signal):
    recorder = processes.python(["-m", "swingboard_recorder.recorder_node", "--ros-args",
                                 "-p", f"output_directory:={tmp_path}", "-p", "session_id:=stopped",
                                 "-p", "topics:=['/swingboard/board_state']"], name="recorder")
    source = ros_nodes.node("board_source")
    publisher = source.create_publisher(BoardState, "/swingboard/board_state", CONTROL)
    executor = ros_nodes.executor(source)
    _wait_matched(executor, spin, [publisher], timeout=30.0)
    spin(executor, lambda: False, 0.5)
    for i in range(100):
        publisher.publish(BoardState(crank_angle=float(i)))
    spin(executor, lambda: False, 1.0)
    os.kill(recorder.pid, stop_signal)
    assert recorder.wait(timeout=30) == 0, open(recorder.log_path).read()
    with open(tmp_path / "stopped" / "stopped_0.mcap", "rb") as stream:
        summary = make_reader(stream).get_summary()   # needs the footer and summary section
    topic_ids = {c.topic: i for i, c in summary.channels.items()}
    assert summary.statistics.channel_message_counts[topic_ids["/swingboard/board_state"]] == 100
    log = open(recorder.log_path).read()
    assert "Traceback" not in log and "bag " in log


_ONE_PRESS = """
import sys, time
import rclpy
from std_msgs.msg import Bool
from swingboard_common import names, qos
rclpy.init()
node = rclpy.create_node("hand_switch_once")
publisher = node.create_publisher(Bool, names.HAND_SWITCH, qos.STATUS)
deadline = time.monotonic() + 20.0           # like `ros2 topic pub --once`: wait for a subscriber (discovery is slow on a busy host)
while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
    time.sleep(0.01)
print("matched", publisher.get_subscription_count(), flush=True)
publisher.publish(Bool(data=True))
time.sleep(0.3)                              # and stay a moment, then exit at once
node.destroy_node()
rclpy.shutdown()
"""


def test_a_short_lived_publishers_hand_switch_press_is_in_the_bag(ros_nodes, spin, processes, tmp_path):
    # Discovery slowed down on purpose: the bed's topics must be subscribed without it.
    recorder = processes.python(["-m", "swingboard_recorder.recorder_node", "--ros-args",
                                 "-p", f"output_directory:={tmp_path}", "-p", "session_id:=press",
                                 "-p", "discovery_period:=30.0"], name="recorder")
    watcher = ros_nodes.node("watcher")
    executor = ros_nodes.executor(watcher)
    assert spin(executor, lambda: ("recorder", "/") in watcher.get_node_names_and_namespaces(), 30.0)
    spin(executor, lambda: False, 0.5)
    press = processes.python(_ONE_PRESS, name="press")
    assert press.wait(timeout=30) == 0, open(press.log_path).read()
    spin(executor, lambda: False, 0.5)
    os.kill(recorder.pid, signal.SIGINT)
    assert recorder.wait(timeout=30) == 0, open(recorder.log_path).read()

    from swingboard_recorder.bag_reader import Bag
    bag = Bag(tmp_path / "press")
    presses = [deserialize_message(m.data, Bool).data for m in bag.messages(["/swingboard/hand_switch"])]
    assert presses == [True], open(press.log_path).read()
    assert bag.problems == []


def test_messages_of_all_topics_are_written_in_log_time_order(ros_nodes, spin, tmp_path):
    sources = [ros_nodes.node(f"source_{i}") for i in range(3)]
    publishers = [node.create_publisher(kind, topic, CONTROL) for node, (kind, topic) in zip(sources, (
        (BoardState, "/swingboard/board_state"), (TherapySetpoint, "/swingboard/setpoint"),
        (TorqueCommand, "/swingboard/torque_command")))]
    recorder = ros_nodes.node(RecorderNode, parameter_overrides=[
        Parameter("output_directory", value=str(tmp_path)), Parameter("session_id", value="ordered"),
        Parameter("topics", value=["/swingboard/*"]), Parameter("intake_period", value=0.05)])
    executor = ros_nodes.executor(*sources, recorder)
    _wait_matched(executor, spin, publishers)
    for i in range(600):   # interleaved, faster than one intake period: each take holds all three
        for publisher in publishers:
            publisher.publish(publisher.msg_type())
        if i % 50 == 0:
            time.sleep(0.01)
    assert spin(executor, lambda: recorder.received >= 1800, 20.0), recorder.received
    recorder.destroy_node()

    with open(tmp_path / "ordered" / "ordered_0.mcap", "rb") as stream:
        records = [(m.log_time, c.topic) for _, c, m in make_reader(stream).iter_messages(log_time_order=False)]
    assert len(records) == 1800
    times = [t for t, _ in records]
    assert times == sorted(times), "file order is not log-time order"
    assert len({topic for _, topic in records[:300]}) == 3, "per-topic batches"
