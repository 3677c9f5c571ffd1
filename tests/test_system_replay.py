"""Replay on the bag's clock: a recorded session replayed into a fresh controller (use_sim_time)
reproduces the torque commands the session's controller gave."""
import pathlib

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from swingboard_bringup import bringup
from swingboard_common import names
from swingboard_msgs.msg import TorqueCommand
from swingboard_recorder.bag_reader import Bag
from swingboard_recorder.replay import replay

pytestmark = [pytest.mark.node, pytest.mark.slow]

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
SHORT = ["--cycles", "1", "--start-at", "0.5", "--realtime-factor", "0",
         "--set", "trajectory_generator:flexion_deg:=6.0", "--set", "trajectory_generator:extension_deg:=6.0",
         "--set", "trajectory_generator:board_speed_deg_s:=8.0"]


def ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def command_record(message) -> tuple:
    return (message.torque, message.feedforward_torque, message.feedback_torque, message.saturated,
            message.torque_off, message.source)


def test_a_replayed_session_reproduces_the_controllers_torque_commands(bed, read_bag, ros_nodes, processes, spin):
    session = bed(*SHORT)
    outcome = session.run_session(timeout_sec=240.0)
    session.close()
    assert outcome == "completed"
    bag = read_bag(session.run_dir, topics=[names.TORQUE_COMMAND, names.SESSION_STATUS, "/clock"])
    assert bag.get("/clock"), "the bag holds the simulated clock"
    ended = min(ns(m.header.stamp) for _, m in bag[names.SESSION_STATUS] if m.state_name == "IDLE" and m.cycle == 1)
    recorded = {ns(m.header.stamp): command_record(m) for _, m in bag[names.TORQUE_COMMAND]
                if ns(m.header.stamp) <= ended}

    processes.start(bringup.node_argv(names.CONTROLLER, REPO_ROOT / "config", [], ["use_sim_time:=true"]),
                    name="fresh_controller")
    node = ros_nodes.node("replay_into_controller")
    executor = ros_nodes.executor(node)
    reproduced = {}
    node.create_subscription(TorqueCommand, names.TORQUE_COMMAND,
                             lambda m: reproduced.setdefault(ns(m.header.stamp), command_record(m)),
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    assert spin(executor, lambda: node.count_publishers(names.TORQUE_COMMAND) > 0
                and node.count_subscribers(names.BOARD_STATE) > 0, 30.0), "the fresh controller did not come up"

    result = replay(node, Bag(session.run_dir), rate=100.0, start_offset=0.0,
                    topics=["/clock", names.BOARD_STATE, names.SETPOINT, names.SAFETY_STATUS], exclude=[],
                    loop=False, wait=1.0, lockstep=(names.BOARD_STATE, names.TORQUE_COMMAND), executor=executor)
    spin(executor, lambda: max(reproduced, default=-1) >= max(recorded), 5.0)

    assert result["published"] > 0
    assert sorted(stamp for stamp in reproduced if stamp <= ended) == sorted(recorded)
    assert {stamp: reproduced[stamp] for stamp in recorded} == recorded
    assert any(record[0] != 0.0 for record in recorded.values())       # torque was given
