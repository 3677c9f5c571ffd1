"""Bag files written by BagWriter, read back with independent readers (mcap + mcap_ros2, PyYAML)."""
from __future__ import annotations

import pathlib

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from swingboard_recorder import definitions
from swingboard_recorder.bag_writer import BagError, BagWriter


def read_all(path: pathlib.Path):
    """All ``(topic, decoded message)`` of one complete .mcap, with the seeking reader."""
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [(channel.topic, decoded) for _, channel, _, decoded in
                reader.iter_decoded_messages(log_time_order=False)]


def test_definition_has_every_nested_type_once_in_rosbag2_layout():
    text = definitions.full_definition("swingboard_msgs/msg/SafetyStatus")
    sections = text.split(definitions.SEPARATOR)
    names = [s.split("\n", 1)[0] for s in sections[1:]]
    assert names == ["MSG: std_msgs/Header", "MSG: builtin_interfaces/Time", "MSG: swingboard_msgs/Fault"]
    root = pathlib.Path(definitions.interface_file("swingboard_msgs/msg/SafetyStatus", ".msg"))
    assert sections[0] == root.read_text() + "\n"
    assert definitions.type_description_hash("swingboard_msgs/msg/SafetyStatus").startswith("RIHS01_")


def test_unknown_type_is_a_clear_error(tmp_path):
    with pytest.raises(definitions.DefinitionError, match="NoSuchType"):
        definitions.full_definition("swingboard_msgs/msg/NoSuchType")
    writer = BagWriter(tmp_path / "bag", "bag")
    with pytest.raises(definitions.DefinitionError):
        writer.add_topic("/x", "swingboard_msgs/msg/NoSuchType")
    with pytest.raises(BagError, match="undeclared"):
        writer.write("/x", b"\0\1\0\0", 1)
    writer.close()


def test_every_message_reads_back_equal_field_by_field(session_bag, assert_same_message):
    directory = session_bag["directory"]
    files = sorted(directory.glob("*.mcap"))
    assert [f.name for f in files] == [f"{directory.name}_0.mcap"]
    read = read_all(files[0])
    by_topic = {}
    for topic, decoded in read:
        by_topic.setdefault(topic, []).append(decoded)
    for topic, originals in session_bag["messages"].items():
        assert len(by_topic[topic]) == len(originals), topic
        for decoded, original in zip(by_topic[topic], originals):
            assert_same_message(decoded, original, topic)


def test_file_layout_is_what_rosbag2_writes(session_bag):
    path = next(session_bag["directory"].glob("*.mcap"))
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
        records = {m.name: m.metadata for m in reader.iter_metadata()}
    assert header.profile == "ros2"
    assert summary.chunk_indexes and all(c.compression == "zstd" for c in summary.chunk_indexes)
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
        assert schema.data.decode() == definitions.full_definition(schema.name)
        profiles = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert profiles[0]["reliability"] == "reliable"
        assert channel.metadata["topic_type_hash"] == definitions.type_description_hash(schema.name)
    serialized = yaml.safe_load(records["rosbag2"]["serialized_metadata"])
    assert serialized["version"] == 9 and serialized["storage_identifier"] == "mcap"
    assert records["rosbag2"]["ROS_DISTRO"]
    assert records["swingboard/parameters/safety_monitor"]["max_board_point_speed"] == "0.8"


def test_metadata_yaml_parses_and_matches_the_file(session_bag):
    directory = session_bag["directory"]
    info = yaml.safe_load((directory / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    path = directory / info["relative_file_paths"][0]
    with open(path, "rb") as stream:
        statistics = make_reader(stream).get_summary().statistics
        stream.seek(0)
        channels = make_reader(stream).get_summary().channels
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["message_count"] == statistics.message_count == sum(
        len(m) for m in session_bag["messages"].values())
    assert info["starting_time"]["nanoseconds_since_epoch"] == statistics.message_start_time
    assert info["duration"]["nanoseconds"] == statistics.message_end_time - statistics.message_start_time
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts == {channels[i].topic: n for i, n in statistics.channel_message_counts.items()}
    for entry in info["topics_with_message_count"]:
        meta = entry["topic_metadata"]
        assert set(meta) == {"name", "type", "serialization_format", "offered_qos_profiles",
                             "type_description_hash"}
        assert meta["serialization_format"] == "cdr" and isinstance(meta["offered_qos_profiles"], list)
    assert info["files"][0]["path"] == path.name
    assert info["files"][0]["message_count"] == statistics.message_count
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["custom_data"]["swingboard.session_id"] == directory.name
    assert info["ros_distro"]


def test_split_by_duration_gives_readable_files_listed_in_metadata(tmp_path, make_session_bag):
    written = make_session_bag("split", seconds=3.0, max_file_duration=1.0)
    info = yaml.safe_load((tmp_path / "split" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert len(info["relative_file_paths"]) == 3
    total = 0
    for entry in info["files"]:
        read = read_all(tmp_path / "split" / entry["path"])
        assert len(read) == entry["message_count"] > 0
        assert entry["duration"]["nanoseconds"] < 1_000_000_000
        total += len(read)
    assert total == info["message_count"] == sum(len(m) for m in written["messages"].values())


def test_an_existing_bag_is_never_overwritten(session_bag):
    before = {p: p.stat().st_size for p in session_bag["directory"].iterdir()}
    with pytest.raises(BagError, match="already holds a bag"):
        BagWriter(session_bag["directory"], session_bag["directory"].name)
    assert {p: p.stat().st_size for p in session_bag["directory"].iterdir()} == before


def test_a_message_older_than_one_written_keeps_the_file_in_log_time_order(tmp_path):
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import String
    from swingboard_recorder.bag_reader import Bag

    writer = BagWriter(tmp_path / "late", "late")
    writer.add_topic("/a", "std_msgs/msg/String")
    for log_time, text in ((100, "first"), (300, "newest"), (200, "late"), (400, "last")):
        writer.write("/a", serialize_message(String(data=text)), log_time)
    writer.close()
    assert writer.late_messages == 1
    with open(tmp_path / "late" / "late_0.mcap", "rb") as stream:
        times = [(m.log_time, deserialize_message(m.data, String).data)
                 for _, _, m in make_reader(stream).iter_messages(log_time_order=False)]
    assert times == [(100, "first"), (300, "newest"), (300, "late"), (400, "last")]
    assert Bag(tmp_path / "late").problems == []


@pytest.mark.damaged_bags
def test_the_reader_names_a_file_out_of_log_time_order(tmp_path):
    from mcap.writer import Writer
    from swingboard_recorder.bag_reader import Bag

    path = tmp_path / "disordered.mcap"
    with open(path, "wb") as stream:   # what per-topic batches wrote: mcap doctor --strict-message-order fails
        writer = Writer(stream)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        channel = writer.register_channel("/chatter", "cdr", schema)
        for log_time in (10, 30, 20, 40, 5):
            writer.add_message(channel, log_time=log_time, data=b"\0\1\0\0\1\0\0\0\0\0\0\0", publish_time=log_time)
        writer.finish()
    bag = Bag(path)
    assert len(list(bag.messages())) == 5
    assert bag.problems == ["disordered.mcap: 2 messages out of log-time order (the first, message 3, "
                            "is 0.000 ms older than one before it)"]
