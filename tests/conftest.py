"""System-test fixtures: the whole bed as real node processes on the test's own domain.

``bed(...)`` brings the bed up the way ``swingboard-session`` does (every node its own process with
its config/<node>.yaml, driver configured and activated, safety OK) and always shuts it down in
order at teardown, ending every process by PID. ``read_bag`` (:func:`decode_bag`) decodes a recorded bag with the
independent mcap + mcap_ros2 reader (no rclpy, no project code).
"""
from __future__ import annotations

import collections
import pathlib

import pytest

from swingboard_bringup import bringup

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]

# A short therapy session that still exercises every phase: about 7 s per cycle at 6 deg/s
# (CPM speed 360 deg/min, 1.5x the fastest commercial device).
FAST_SESSION = [
    "--set", "trajectory_generator:board_speed_deg_s:=6.0",
    "--set", "trajectory_generator:flexion_deg:=10.0",
    "--set", "trajectory_generator:extension_deg:=10.0",
    "--set", "trajectory_generator:hold_flexion:=0.3",
    "--set", "trajectory_generator:hold_extension:=0.3",
    "--set", "trajectory_generator:warmup_start_fraction:=0.8",
]


@pytest.fixture
def bed(tmp_path, ros_domain_id, monkeypatch):
    """``bed(*swingboard_session_args)`` -> a brought-up :class:`bringup.Session`; closed at teardown."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain_id))
    sessions = []

    def start(*cli_args):
        args = bringup.parse_args(["--runs-dir", str(tmp_path), *FAST_SESSION, *cli_args])
        run_dir = tmp_path / f"run{len(sessions)}"
        run_dir.mkdir()
        session = bringup.Session(args, run_dir)
        sessions.append(session)
        session.bring_up(REPO_ROOT / "config")
        return session

    yield start
    for session in sessions:
        session.close()


@pytest.fixture
def read_bag():
    """The bag decoder below, as a fixture (test modules do not import conftest)."""
    return decode_bag


@pytest.fixture
def session_safety_levels():
    """The SafetyStatus levels (:func:`safety_levels_of_session`), as a fixture."""
    return safety_levels_of_session


def safety_levels_of_session(bag: dict) -> list[int]:
    """SafetyStatus levels of a decoded bag from the first OK to the end of the record.

    The whole record counts, the ordered shutdown included: the driver's deactivate (a quick
    stop) no longer lets the lockstep step on without the other nodes' answers (its inputs are
    taken on their own executor thread), so no watchdog may trip after the session is IDLE.
    """
    from swingboard_common import names
    from swingboard_msgs.msg import SafetyStatus

    levels = [status.level for _, status in bag[names.SAFETY_STATUS]]
    return levels[levels.index(SafetyStatus.LEVEL_OK):]


def decode_bag(run_dir: pathlib.Path, topics=None) -> dict[str, list[tuple[float, object]]]:
    """``{topic: [(log time s, decoded message), ...]}`` from every .mcap file of the bag."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    messages = collections.defaultdict(list)
    for path in sorted(run_dir.glob("*.mcap")):
        with open(path, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for _, channel, message, decoded in reader.iter_decoded_messages(topics=topics, log_time_order=True):
                messages[channel.topic].append((message.log_time * 1e-9, decoded))
    return dict(messages)
