"""Fixtures of the recorder tests: a synthetic session bag written with the real bag writer.

The messages are real swingboard_msgs serialized by rclpy (CDR), so readers see exactly what the
recorder stores; the motion is a plain sine swing (test data, not a physics model).
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

SESSION_RATE = 200.0   # Hz of the synthetic control topics (fast enough to see cycles, small bag)


def write_session_bag(directory, seconds=6.0, cycle_period=2.0, amplitude=0.4, stop_at=4.5,
                      rate=SESSION_RATE, max_file_duration=0.0, chunk_size=1 << 20):
    """Write a bag of ``seconds`` of swinging with a safety STOP at ``stop_at``; returns what was written.

    Returns
    -------
    dict
        ``{"messages": {topic: [msg, ...]}, "start_ns": int, "directory": path}``.
    """
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    from swingboard_msgs.msg import (BoardState, ControllerState, Fault, SafetyStatus, SessionStatus,
                                     TherapySetpoint, TorqueCommand)
    from swingboard_recorder.bag_writer import BagWriter
    from swingboard_recorder.rosbag2_format import qos_record

    writer = BagWriter(directory, directory.name, max_file_duration=max_file_duration, chunk_size=chunk_size,
                       custom_data={"swingboard.session_id": directory.name})
    writer.add_metadata("swingboard/session", {"session_id": directory.name, "started": "test"})
    writer.add_metadata("swingboard/parameters/safety_monitor",
                        {"max_board_point_speed": "0.8", "max_board_point_acceleration": "3.0",
                         "max_board_point_jerk": "60.0"})
    qos = [qos_record(SimpleNamespace(history="unknown", depth=0, reliability="reliable",
                                      durability="volatile", deadline=0, lifespan=0,
                                      liveliness="automatic", liveliness_lease_duration=0,
                                      avoid_ros_namespace_conventions=False))]
    topics = {"/swingboard/board_state": BoardState, "/swingboard/setpoint": TherapySetpoint,
              "/swingboard/torque_command": TorqueCommand,
              "/swingboard/controller_state": ControllerState,
              "/swingboard/safety_status": SafetyStatus, "/swingboard/session_status": SessionStatus,
              "/swingboard/events": String}
    for topic, msg_type in topics.items():
        writer.add_topic(topic, f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}", qos)
    written = {topic: [] for topic in topics}
    start_ns = 1_700_000_000_000_000_000
    omega = 2 * math.pi / cycle_period

    def put(topic, msg, t):
        log_time = start_ns + int(round(t * 1e9))
        writer.write(topic, serialize_message(msg), log_time)
        written[topic].append(msg)

    put("/swingboard/events", String(data="session started: head profile"), 0.0)
    steps = int(seconds * rate)
    for i in range(steps):
        t = i / rate
        stopped = t >= stop_at
        stamp_sec, stamp_nsec = divmod(start_ns + int(round(t * 1e9)), 1_000_000_000)
        angle = amplitude * math.sin(omega * t)
        rate_of_angle = amplitude * omega * math.cos(omega * t)
        reference = 1.05 * angle
        board = BoardState(board_angle=angle, crank_angle=2 * angle, crank_velocity=2 * rate_of_angle,
                           measured_torque=1.5 * math.cos(omega * t),
                           commanded_torque=0.0 if stopped else 1.6 * math.cos(omega * t),
                           drive_state=4)
        board.header.stamp.sec, board.header.stamp.nanosec = stamp_sec, stamp_nsec
        board.board_point_velocity.x = 0.5 * rate_of_angle
        board.board_point_acceleration.y = -0.5 * amplitude * omega ** 2 * math.sin(omega * t)
        put("/swingboard/board_state", board, t)
        cycle = int(t // cycle_period) + 1
        put("/swingboard/setpoint", TherapySetpoint(board_angle=reference, crank_angle=2 * reference,
                                                    cycle_index=cycle, profile="head", phase=2), t)
        put("/swingboard/torque_command", TorqueCommand(torque=board.commanded_torque,
                                                        feedforward_torque=1.2 * math.cos(omega * t),
                                                        feedback_torque=0.4 * math.cos(omega * t),
                                                        source="controller/ff_pid"), t)
        put("/swingboard/controller_state", ControllerState(
            mode="ff_pid", board_angle_error=reference - angle, crank_angle_error=2 * (reference - angle),
            inertial_torque=0.3 * math.cos(omega * t), gravity_torque=0.9 * math.sin(omega * t),
            zero_torque_reason="safety STOP" if stopped else ""), t)
        if i % int(rate / 50) == 0:
            status = SafetyStatus(level=2 if stopped else 0, stop_category=1 if stopped else 255,
                                  latched=stopped, sequence=i)
            if stopped:
                status.active_faults = [Fault(code=7, name="hand_switch", text="patient pressed STOP",
                                              level=2, stop_category=1)]
            put("/swingboard/safety_status", status, t)
        if i % int(rate / 10) == 0:
            put("/swingboard/session_status", SessionStatus(
                state=6 if stopped else 2, state_name="FAULTED" if stopped else "RUNNING",
                cycle=cycle, last_event="safety stop" if stopped else ""), t)
    writer.close()
    return {"messages": written, "start_ns": start_ns, "directory": directory}


@pytest.fixture
def session_bag(tmp_path):
    """A synthetic 6 s session bag directory (3 cycles, a hand-switch STOP at 4.5 s)."""
    return write_session_bag(tmp_path / "session-test")


@pytest.fixture
def make_session_bag(tmp_path):
    """``make_session_bag(name, **options)``: :func:`write_session_bag` into ``tmp_path/name``."""
    return lambda name, **options: write_session_bag(tmp_path / name, **options)


def _same_message(decoded, original, path="msg"):
    """Every field of the mcap_ros2-decoded ``decoded`` equals the rclpy message ``original``."""
    fields = getattr(original, "get_fields_and_field_types", None)
    if fields is None:
        if isinstance(original, (list, tuple)) or hasattr(original, "tolist"):
            original = list(original)
            assert len(list(decoded)) == len(original), path
            for i, (d, o) in enumerate(zip(decoded, original)):
                _same_message(d, o, f"{path}[{i}]")
        else:
            assert decoded == original, path
        return
    for name in fields():
        _same_message(getattr(decoded, name), getattr(original, name), f"{path}.{name}")


@pytest.fixture
def assert_same_message():
    """``assert_same_message(decoded, original, path)``: field-by-field equality, see _same_message."""
    return _same_message
