"""Header frame_ids of a running bed name frames: the linkage's ground frame at A (base_link)."""
from __future__ import annotations

import pytest

from swingboard_common import names, qos

pytestmark = [pytest.mark.node, pytest.mark.slow]


def test_every_stamped_message_of_the_bed_names_its_frame(bed):
    from sensor_msgs.msg import JointState
    from swingboard_msgs.msg import (BoardState, ControllerState, SafetyStatus, SessionStatus, TherapySetpoint,
                                     TorqueCommand)
    from swingboard_view.description import BASE

    assert names.FRAME_GROUND == BASE   # the frame of the URDF/TF the panel publishes
    session = bed()
    expected = {names.BOARD_STATE: (BoardState, names.FRAME_GROUND), names.JOINT_STATES: (JointState, names.FRAME_GROUND),
                names.SETPOINT: (TherapySetpoint, names.FRAME_GROUND),
                names.TORQUE_COMMAND: (TorqueCommand, names.FRAME_GROUND),
                names.CONTROLLER_STATE: (ControllerState, names.FRAME_GROUND),
                names.SAFETY_STATUS: (SafetyStatus, ""), names.SESSION_STATUS: (SessionStatus, "")}
    seen: dict[str, set[str]] = {topic: set() for topic in expected}
    for topic, (kind, _) in expected.items():
        profile = qos.LATCHED if topic == names.SESSION_STATUS else qos.STATUS
        session.client.node.create_subscription(
            kind, topic, lambda message, topic=topic: seen[topic].add(message.header.frame_id), profile)
    for _ in range(100):
        session.client.spin_for(0.1)
        if all(seen.values()):
            break
    assert {topic: frames for topic, frames in seen.items()} == {topic: {frame} for topic, (_, frame) in expected.items()}
