"""End to end: a whole head session on the simulated bed (real processes, real topics, a real bag)."""
import math

import pytest
from swingboard_common import names
from swingboard_msgs.msg import SafetyStatus

pytestmark = [pytest.mark.node, pytest.mark.slow]


def test_full_head_session_reaches_its_range_tracks_well_and_records_everything(bed, read_bag, session_safety_levels):
    session = bed("--cycles", "2")
    outcome = session.run_session(timeout_sec=120.0)
    codes = session.close()
    assert outcome == "completed"
    assert all(code == 0 for code in codes.values()), codes

    bag = read_bag(session.run_dir)
    for topic in (names.SETPOINT, names.TORQUE_COMMAND, names.BOARD_STATE, names.SAFETY_STATUS,
                  names.SESSION_STATUS, names.CONTROLLER_STATE):
        assert bag.get(topic), f"{topic} missing from the bag"

    board_angles = [math.degrees(m.board_angle) for _, m in bag[names.BOARD_STATE]]
    assert max(board_angles) > 9.5 and min(board_angles) < -9.5      # the 10/10 deg range reached

    statuses = [m for _, m in bag[names.SESSION_STATUS]]
    assert max(m.cycle for m in statuses) == 2 and statuses[-1].state_name == "IDLE"

    # Tracking while torque was given, during the motion.
    errors = [m.board_angle_error for _, m in bag[names.CONTROLLER_STATE] if not m.zero_torque_reason]
    rms_deg = math.degrees(math.sqrt(sum(e * e for e in errors) / len(errors)))
    assert len(errors) > 1000 and rms_deg < 1.0, rms_deg     # end to end on this shared host: ~0.5 deg

    # No safety event during the therapy once the monitor was armed: never a STOP after the first OK.
    assert SafetyStatus.LEVEL_STOP not in session_safety_levels(bag)
