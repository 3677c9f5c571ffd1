"""CiA 402 state machine (both sides) and PDO packing."""
import struct

import pytest
from canopen.profiles.p402 import State402

from swingboard_driver import pdo
from swingboard_driver.cia402 import (CW_FAULT_RESET, CW_HALT, DriveState, PowerStateMachine, Target,
                                      drive_transition, state_from_statusword, statusword_for)

STATES = [s for s in DriveState if s != DriveState.UNKNOWN]


@pytest.mark.parametrize("state", STATES)
def test_statusword_round_trip_with_canopen_masks(state):
    statusword = statusword_for(state, follows_command=True)
    assert state_from_statusword(statusword) == state
    name = state.name.replace("_", " ")
    mask, value = State402.SW_MASK[name]
    assert statusword & mask == value


def test_unknown_statusword():
    assert state_from_statusword(0x0001) == DriveState.UNKNOWN     # ready bit alone: no state


def run(state, target, cycles=10, psm=None, cause=False):
    """Master and drive side in a closed loop; returns the visited states and controlwords."""
    psm = psm or PowerStateMachine()
    previous, visited, words = 0, [state], []
    for _ in range(cycles):
        controlword = psm.step(state, target)
        words.append(controlword)
        state = drive_transition(state, controlword, previous, cause)
        previous = controlword
        visited.append(state)
    return visited, words


def test_walk_to_operation_enabled_in_three_steps_without_halt():
    visited, words = run(DriveState.SWITCH_ON_DISABLED, Target.OPERATION_ENABLED)
    assert visited[:4] == [DriveState.SWITCH_ON_DISABLED, DriveState.READY_TO_SWITCH_ON,
                           DriveState.SWITCHED_ON, DriveState.OPERATION_ENABLED]
    assert visited[-1] == DriveState.OPERATION_ENABLED
    assert words[:3] == [0x06, 0x07, 0x0F]
    assert not any(word & CW_HALT for word in words)


def test_disable_operation_and_quick_stop():
    visited, words = run(DriveState.OPERATION_ENABLED, Target.SWITCHED_ON, cycles=2)
    assert visited[1] == DriveState.SWITCHED_ON and words[0] == 0x07
    visited, words = run(DriveState.OPERATION_ENABLED, Target.QUICK_STOP, cycles=2)
    assert visited[1:] == [DriveState.QUICK_STOP_ACTIVE] * 2 and words[0] == 0x02
    visited, _ = run(DriveState.QUICK_STOP_ACTIVE, Target.SWITCH_ON_DISABLED, cycles=1)
    assert visited[1] == DriveState.SWITCH_ON_DISABLED
    # A quick stop is not a way to enable: from a disabled drive it ends switch-on disabled.
    visited, _ = run(DriveState.SWITCHED_ON, Target.QUICK_STOP, cycles=2)
    assert visited[-1] == DriveState.SWITCH_ON_DISABLED


def test_fault_reset_is_a_rising_edge_of_bit_7():
    psm = PowerStateMachine(reset_pulse_time=0.003)
    visited, words = run(DriveState.FAULT, Target.SWITCH_ON_DISABLED, cycles=3, psm=psm)
    assert visited == [DriveState.FAULT] * 4                    # no reset requested: stays
    assert not any(word & CW_FAULT_RESET for word in words)
    psm.request_fault_reset()
    visited, words = run(DriveState.FAULT, Target.SWITCH_ON_DISABLED, cycles=6, psm=psm)
    assert words[0] == 0x00 and words[1] == CW_FAULT_RESET       # low, then the rising edge
    assert visited[2] == DriveState.SWITCH_ON_DISABLED
    # Holding bit 7 high is no new edge; a drive whose cause persists stays in Fault.
    assert drive_transition(DriveState.FAULT, 0x80, 0x80) == DriveState.FAULT
    assert drive_transition(DriveState.FAULT, 0x80, 0x00, fault_cause_present=True) == DriveState.FAULT


def test_fault_reset_not_sent_when_not_in_fault():
    psm = PowerStateMachine()
    psm.request_fault_reset()
    assert psm.step(DriveState.SWITCH_ON_DISABLED, Target.OPERATION_ENABLED) == 0x06
    assert not psm.fault_reset_pending


def test_rpdo_and_tpdo_round_trips():
    assert pdo.unpack_rpdo1(pdo.pack_rpdo1(0x0F, -(1 << 31), -1234)) == (0x0F, -(1 << 31), -1234)
    assert pdo.unpack_rpdo2(pdo.pack_rpdo2(-436906, 1234)) == (-436906, 1234)
    tpdo1 = pdo.Tpdo1(0x1237, -(1 << 31), 32767)
    assert pdo.unpack_tpdo1(pdo.pack_tpdo1(tpdo1)) == tpdo1
    tpdo2 = pdo.Tpdo2(-436906, 0x8130, 10)
    assert pdo.unpack_tpdo2(pdo.pack_tpdo2(tpdo2)) == tpdo2
    assert pdo.pack_rpdo1(0x0F, 1, 1000) == b"\x0f\x00\x01\x00\x00\x00\xe8\x03"   # little-endian as CANopen
    assert pdo.unpack_emcy(pdo.pack_emcy(0x8130, 0x11)) == (0x8130, 0x11)


@pytest.mark.parametrize("unpack, length", [(pdo.unpack_rpdo1, 8), (pdo.unpack_rpdo2, 6), (pdo.unpack_tpdo1, 8),
                                            (pdo.unpack_tpdo2, 7), (pdo.unpack_emcy, 8)])
def test_wrong_length_frames_are_rejected(unpack, length):
    for wrong in (0, length - 1, length + 1):
        if wrong > 8:
            continue
        with pytest.raises(pdo.FrameError, match="malformed"):
            unpack(bytes(wrong))


def test_out_of_range_values_are_never_wrapped():
    with pytest.raises(struct.error):
        pdo.pack_rpdo1(0x0F, 0, 40000)
    with pytest.raises(struct.error):
        pdo.pack_rpdo1(0x0F, 1 << 31, 0)


def test_layout_fits_and_bus_load():
    assert pdo.mapping_entry(0x6064, 0, 32) == 0x60640020
    for layout, size in ((pdo.RPDO1_MAP, 8), (pdo.RPDO2_MAP, 6), (pdo.TPDO1_MAP, 8), (pdo.TPDO2_MAP, 7)):
        assert sum(bits for _, _, bits in layout) == 8 * size
    bits = sum(pdo.frame_bits(n) for n in (8, 6, 0, 8, 7))
    assert 0.5 < bits * 1000 / 1e6 < 0.6                        # ~57 % of 1 Mbit/s at 1 kHz (CSP maps)
