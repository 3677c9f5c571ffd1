"""The bed live in Foxglove: a WebSocket client (Foxglove's protocol) against the running bed's
foxglove_bridge receives board state and TF, and the TF of point E is BoardState's E."""
from __future__ import annotations

import asyncio
import json
import pathlib
import socket
import struct
import sys

import pytest
from rclpy.serialization import deserialize_message

from swingboard_common import names
from std_msgs.msg import String
from swingboard_msgs.msg import BoardState
from swingboard_view.description import BOARD_POINT, Transform, frame_in
from tf2_msgs.msg import TFMessage

pytestmark = [pytest.mark.node, pytest.mark.slow]


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


async def _receive(port: int, topics: set[str], seconds: float, connect_timeout: float = 30.0):
    """``({topic: [(log_time_ns, payload bytes)]}, {topic: channel})`` over ``seconds`` of streaming."""
    import aiohttp

    received = {topic: [] for topic in topics}
    channels, subscriptions = {}, {}
    async with aiohttp.ClientSession() as session:
        deadline = asyncio.get_running_loop().time() + connect_timeout
        while True:
            try:
                ws = await session.ws_connect(f"ws://127.0.0.1:{port}", protocols=("foxglove.sdk.v1",))
                break
            except aiohttp.ClientError:
                if asyncio.get_running_loop().time() > deadline:
                    raise
                await asyncio.sleep(0.5)
        async with ws:
            stop_at = None
            while True:
                timeout = 30.0 if stop_at is None else max(0.0, stop_at - asyncio.get_running_loop().time())
                try:
                    message = await ws.receive(timeout=timeout)
                except asyncio.TimeoutError:
                    break
                if message.type == aiohttp.WSMsgType.TEXT:
                    data = json.loads(message.data)
                    if data["op"] == "advertise":
                        for channel in data["channels"]:
                            if channel["topic"] in topics and channel["topic"] not in channels:
                                channels[channel["topic"]] = channel
                                subscriptions[len(subscriptions) + 1] = channel["topic"]
                                await ws.send_str(json.dumps({"op": "subscribe", "subscriptions": [
                                    {"id": len(subscriptions), "channelId": channel["id"]}]}))
                        if set(channels) == topics and stop_at is None:
                            stop_at = asyncio.get_running_loop().time() + seconds
                elif message.type == aiohttp.WSMsgType.BINARY and message.data[0] == 1:
                    subscription, log_time = struct.unpack_from("<IQ", message.data, 1)
                    received[subscriptions[subscription]].append((log_time, message.data[13:]))
                else:
                    break
    return received, channels


def _stamp(message) -> int:
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def _plain(tf_message) -> list[Transform]:
    return [Transform(t.header.frame_id, t.child_frame_id,
                      (t.transform.translation.x, t.transform.translation.y, t.transform.translation.z),
                      (t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w))
            for t in tf_message.transforms]


def test_foxglove_client_gets_board_state_and_tf_and_e_agrees_to_1e_9_m_and_a_replay_gives_the_same_tf(
        bed, read_bag, processes, ros_nodes, spin):
    port = _free_port()
    session = bed("--live-view", "--set", f"foxglove_bridge:port:={port}",
                  "--set", "foxglove_bridge:max_rate:=0.0")
    session.command(names.SESSION_START, "live view test")
    topics = {names.BOARD_STATE, names.TF, names.ROBOT_DESCRIPTION}
    received, channels = asyncio.run(_receive(port, topics, seconds=4.0))
    assert channels[names.BOARD_STATE]["schemaName"] == "swingboard_msgs/msg/BoardState"
    assert channels[names.BOARD_STATE]["encoding"] == "cdr"
    assert channels[names.BOARD_STATE]["schemaEncoding"] == "ros2msg"
    assert "geometry_msgs/Point board_point_position" in channels[names.BOARD_STATE]["schema"]
    assert channels[names.TF]["schemaName"] == "tf2_msgs/msg/TFMessage"
    assert received[names.BOARD_STATE] and received[names.TF]
    # the latched URDF, published once before this client came, is sent again on subscription
    assert received[names.ROBOT_DESCRIPTION], "no robot_description"
    urdf = deserialize_message(received[names.ROBOT_DESCRIPTION][0][1], String).data
    assert '<robot name="swingboard">' in urdf and 'link name="board_point"' in urdf

    boards = {}
    for _, payload in received[names.BOARD_STATE]:
        board = deserialize_message(payload, BoardState)
        boards[_stamp(board)] = board
    matched = 0
    for _, payload in received[names.TF]:
        tf = deserialize_message(payload, TFMessage)
        board = boards.get(_stamp(tf.transforms[0]))
        if board is None:
            continue
        (x, y, z), _ = frame_in(_plain(tf), BOARD_POINT)
        expected = board.board_point_position
        assert abs(x - expected.x) <= 1e-9 and abs(y - expected.y) <= 1e-9 and abs(z - expected.z) <= 1e-9
        matched += 1
    assert matched >= 5, f"only {matched} TF messages had a board state of the same stamp"

    # The bag keeps /tf and /robot_description; replaying its joint states beside a
    # linkage_state_publisher gives the recorded TF again, stamp for stamp, value for value.
    session.close()
    recorded = read_bag(session.run_dir, topics=[names.TF, names.ROBOT_DESCRIPTION, names.JOINT_STATES])
    assert recorded.get(names.ROBOT_DESCRIPTION), "the URDF is not in the bag"
    recorded_tf = {_stamp(m.transforms[0]): m for _, m in recorded[names.TF]}
    assert len(recorded_tf) >= 10
    replayed = []
    listener = ros_nodes.node("tf_listener")
    listener.create_subscription(TFMessage, names.TF, replayed.append, 1000)
    executor = ros_nodes.executor(listener)
    bin_dir = pathlib.Path(sys.prefix) / "bin"
    processes.start([str(bin_dir / "linkage_state_publisher"), "--ros-args", "-p", "publish_rate:=0.0"],
                    name="linkage_state_publisher")
    assert spin(executor, lambda: listener.count_publishers(names.TF) > 0, 30.0)
    replay = processes.start([str(bin_dir / "swingboard-replay"), str(session.run_dir), "--rate", "1",
                              "--topics", names.JOINT_STATES, "--wait", "3"], name="replay")
    spin(executor, lambda: replay.poll() is not None, 240.0)
    spin(executor, lambda: False, 1.0)
    assert replay.returncode == 0, pathlib.Path(replay.log_path).read_text()[-2000:]
    same = 0
    for message in replayed:
        original = recorded_tf.get(_stamp(message.transforms[0]))
        if original is not None:
            assert _plain(message) == _plain(original)
            same += 1
    # every TF of a replayed joint state is the recorded one; a loaded host may drop a few in transit
    assert same >= 0.5 * len(recorded_tf), f"{same} of {len(recorded_tf)} recorded TF messages replayed"
