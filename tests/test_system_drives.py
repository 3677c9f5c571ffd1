"""The whole bed on the emulated drive configured from the second drive description (other
units, PDO layout, polarity and zero): a session completes as on the default drive."""
import math

import pytest
from swingboard_common import names
from swingboard_msgs.msg import SafetyStatus

pytestmark = [pytest.mark.node, pytest.mark.slow]


def test_a_session_on_the_vendor_style_drive_description(bed, read_bag, session_safety_levels):
    # The vendor-style description maps the CST objects only (no 0x607A): the bed runs it in CST.
    session = bed("--cycles", "1", "--set", "driver:drive_description:=vendor_mrpm.yaml",
                  "--set", "driver:drive_mode:=cst")
    outcome = session.run_session(timeout_sec=120.0)
    codes = session.close()
    assert outcome == "completed"
    assert all(code == 0 for code in codes.values()), codes
    log = (session.run_dir / "logs" / "driver.log").read_text()
    assert "vendor_mrpm.yaml" in log and "polarity reversed" in log, log[-2000:]

    bag = read_bag(session.run_dir)
    board_angles = [math.degrees(m.board_angle) for _, m in bag[names.BOARD_STATE]]
    assert max(board_angles) > 7.5 and min(board_angles) < -7.5      # cycle 1's 8/8 deg reached, in the right sense
    assert SafetyStatus.LEVEL_STOP not in session_safety_levels(bag)
    assert not any(m.fault_flags for _, m in bag[names.BOARD_STATE])
