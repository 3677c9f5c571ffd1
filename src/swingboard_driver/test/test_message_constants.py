"""The logic's enums carry exactly the BoardState message constants (no rclpy in the logic)."""
from swingboard_msgs.msg import BoardState

from swingboard_driver import master
from swingboard_driver.cia402 import DriveState
from swingboard_driver.faults import Fault


def test_fault_bits_match_board_state():
    for fault in Fault:
        assert getattr(BoardState, f"FAULT_{fault.name}") == fault.value
    declared = {name for name in dir(BoardState) if name.startswith("FAULT_") and name.isupper()}
    assert declared == {f"FAULT_{fault.name}" for fault in Fault}


def test_drive_states_and_inhibit_flags_match_board_state():
    for state in DriveState:
        assert getattr(BoardState, f"DRIVE_{state.name}") == state.value
    for name in ("COMMAND_STALE", "SAFETY_NOT_OK", "NOT_ENABLED", "TORQUE_OFF"):
        assert getattr(BoardState, f"INHIBIT_{name}") == getattr(master, f"INHIBIT_{name}")
