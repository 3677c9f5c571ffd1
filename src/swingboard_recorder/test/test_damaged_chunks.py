"""A damaged chunk in the middle of a bag costs that chunk only: report, replay and reindex keep
every message before and after it.

The bag is written by the real bag writer (rclpy-serialized swingboard messages, zstd chunks of
16 KiB), then one chunk in its middle is damaged on disk. What survives is judged against the
independent ``mcap`` library reading the *undamaged* file: its chunk index says which messages
the damaged chunk held, every other message must come back, in order, byte for byte.
"""
from __future__ import annotations

import io
import shutil
import time

import pytest
from mcap.reader import make_reader
from mcap.data_stream import ReadDataStream
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from swingboard_msgs.msg import BoardState
from swingboard_recorder import report
from swingboard_recorder.bag_reader import Bag
from swingboard_recorder.reindex import main as bag_main

pytestmark = pytest.mark.damaged_bags
BOARD_STATE = "/swingboard/board_state"


def _indexed(path):
    """``[(topic, log_time, data)]`` of a whole file and its chunk indexes, by the mcap library."""
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        messages = [(channel.topic, message.log_time, message.data)
                    for _, channel, message in reader.iter_messages(log_time_order=False)]
        chunks = sorted(reader.get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    return messages, chunks


def _chunk_messages(data: bytes, chunk_index) -> set[tuple[int, bytes]]:
    """``{(log_time, data)}`` of the messages of one chunk of the undamaged file (mcap library)."""
    start = chunk_index.chunk_start_offset + 9          # past the record's opcode and length
    chunk = Chunk.read(ReadDataStream(io.BytesIO(data[start:chunk_index.chunk_start_offset
                                                      + chunk_index.chunk_length])))
    records = breakup_chunk(chunk, validate_crc=True)
    return {(r.log_time, bytes(r.data)) for r in records if isinstance(r, Message)}


def _damaged_bag(make_session_bag, how):
    """A 6 s session bag with its middle chunk damaged ``how``; what must survive and what was lost."""
    bag = make_session_bag(f"damaged-{how}", seconds=6.0, chunk_size=16384)
    path = next(bag["directory"].glob("*.mcap"))
    original = path.read_bytes()
    messages, chunks = _indexed(path)
    assert len(chunks) >= 5, "the test needs a bag of several chunks"
    middle = chunks[len(chunks) // 2]
    lost = _chunk_messages(original, middle)
    assert lost
    damaged = bytearray(original)
    if how == "content":     # zeros inside the compressed records: the chunk's CRC/zstd fails
        at = middle.chunk_start_offset + middle.chunk_length // 2
        damaged[at:at + 64] = bytes(64)
    else:                    # the chunk's length field: the record framing is lost
        at = middle.chunk_start_offset + 1
        damaged[at:at + 8] = b"\xff\x00\x13\x37\xff\x00\x13\x37"
    path.write_bytes(bytes(damaged))
    kept = [m for m in messages if (m[1], bytes(m[2])) not in lost]
    after = [m for m in kept if m[1] > middle.message_end_time]
    assert after, "messages after the damaged chunk"
    return bag, kept, middle, len(messages)


@pytest.mark.parametrize("how", ["content", "length"])
def test_reader_skips_the_damaged_chunk_and_keeps_the_rest(make_session_bag, how):
    bag, kept, middle, total = _damaged_bag(make_session_bag, how)
    read = Bag(bag["directory"])
    got = [(m.topic, m.log_time, m.data) for m in read.messages()]
    assert got == kept                       # every other message, in file order, byte for byte
    assert len(kept) < total
    assert any(f"byte {middle.chunk_start_offset}" in p for p in read.problems), read.problems


def test_report_counts_the_messages_after_the_damage(make_session_bag, tmp_path, capsys):
    bag, kept, middle, _ = _damaged_bag(make_session_bag, "content")
    assert report.main([str(bag["directory"]), "--out", str(tmp_path / "report"), "--json"]) == 0
    captured = capsys.readouterr()
    import json
    summary = json.loads(captured.out)
    expected = {}
    for topic, _, _ in kept:
        expected[topic] = expected.get(topic, 0) + 1
    assert {t: n for t, n in summary["topic_counts"].items() if n} == expected
    # The hand-switch STOP at 4.5 s lies after the damaged chunk: the report still finds it.
    assert middle.message_end_time < bag["start_ns"] + 4.5e9
    assert summary["outcome"]["status"] == "stopped", summary["outcome"]
    assert any("damaged chunk" in p for p in summary["problems"])
    assert "damaged chunk" in captured.err


def test_reindex_of_a_damaged_bag_keeps_the_rest_for_indexed_readers(make_session_bag):
    bag, kept, _, _ = _damaged_bag(make_session_bag, "content")
    assert bag_main(["reindex", str(bag["directory"])]) == 0
    path = next(bag["directory"].glob("*.mcap"))
    messages, _ = _indexed(path)
    assert sorted(messages, key=lambda m: m[1]) == sorted(kept, key=lambda m: m[1])


@pytest.mark.node
def test_replay_of_a_damaged_bag_publishes_what_follows_the_damage(make_session_bag, ros_nodes, spin,
                                                                   processes):
    bag, kept, middle, _ = _damaged_bag(make_session_bag, "content")
    expected = [data for topic, _, data in kept if topic == BOARD_STATE]
    arrivals = []
    listener = ros_nodes.node("replay_listener")
    listener.create_subscription(BoardState, BOARD_STATE, arrivals.append,
                                 QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE), raw=True)
    executor = ros_nodes.executor(listener)
    replay = processes.python(["-m", "swingboard_recorder.replay", str(bag["directory"]), "--rate", "4",
                               "--topics", BOARD_STATE, "--wait", "3"], name="replay-damaged")
    assert spin(executor, lambda: len(arrivals) >= len(expected), 60.0), (len(arrivals), len(expected))
    assert replay.wait(timeout=30) == 0
    time.sleep(0.2)
    assert [deserialize_message(d, BoardState) for d in arrivals] == \
        [deserialize_message(d, BoardState) for d in expected]
    last = deserialize_message(arrivals[-1], BoardState).header.stamp
    assert last.sec * 1_000_000_000 + last.nanosec > middle.message_end_time   # past the damage
    assert "damaged chunk" in open(replay.log_path).read()
