"""CiA 402 conformance of the master against a scripted drive (no threads, exact times): fault
reset only from Fault, the post-reset check by time, recover judged over a window, EMCY classes,
bus state. Each case failed on the master before issue 14 (names new since are imported in the
tests, so they fail one by one there)."""
import pytest

from swingboard_driver import pdo
from swingboard_driver.can_link import Feedback
from swingboard_driver.cia402 import CW_FAULT_RESET, DriveState, statusword_for
from swingboard_driver.faults import Fault
from swingboard_driver.master import CycleInput, DriveMaster, Supervision
from swingboard_driver.units import DriveScaling

SCALING = DriveScaling(131072, 10.0, 1.27)
PERIOD = 0.001
GO = CycleInput(torque=5.0, torque_allowed=True, inhibit_flags=0, stop_category=None)


class ScriptedDrive:
    """A link whose drive leaves Fault reaction active after ``reaction_time`` s and Fault
    ``reset_delay`` s after a rising edge of bit 7 (received in Fault only)."""

    drive_nmt_state = pdo.NMT_OPERATIONAL
    heartbeat_enabled = True

    def __init__(self, reaction_time=0.0, reset_delay=0.0):
        self.state = DriveState.OPERATION_ENABLED
        self.reaction_time, self.reset_delay = reaction_time, reset_delay
        self.answer, self.events, self.sent = True, [], []
        self.warning = False
        self._fault_at = self._leave_at = None
        self._previous = 0
        self.edges_outside_fault = 0

    def fault(self, now):
        self.state, self._fault_at = DriveState.FAULT_REACTION_ACTIVE, now

    def exchange(self, controlword, torque, now):
        self.sent.append((controlword, torque))
        if self.state == DriveState.FAULT_REACTION_ACTIVE and now - self._fault_at >= self.reaction_time:
            self.state = DriveState.FAULT
        rising = controlword & CW_FAULT_RESET and not self._previous & CW_FAULT_RESET
        if rising:
            if self.state == DriveState.FAULT:
                self._leave_at = now + self.reset_delay
            else:
                self.edges_outside_fault += 1                 # CiA 402 ignores these
        if self._leave_at is not None and now >= self._leave_at and self.state == DriveState.FAULT:
            self.state, self._leave_at = DriveState.SWITCH_ON_DISABLED, None
        self._previous = controlword

    def take_feedback(self):
        if not self.answer:
            return None
        statusword = statusword_for(self.state) | (0x80 if self.warning else 0)     # bit 7: warning
        return Feedback(pdo.Tpdo1(statusword, 0, 0), pdo.Tpdo2(0, 0x2310 if self.state >= 6 else 0, 10), 0.0)

    def take_events(self):
        events, self.events = self.events, []
        return events

    def drive_heartbeat_age(self, now):
        return 0.0


class Bed:
    def __init__(self, drive, **limits):
        self.drive = drive
        self.master = DriveMaster(drive, SCALING, Supervision(**limits), PERIOD)
        self.now = 0.0
        self.master.request("enable")

    def run(self, seconds, inputs=GO):
        outputs = []
        for _ in range(round(seconds / PERIOD)):
            self.now += PERIOD
            outputs.append(self.master.cycle(self.now, inputs))
        return outputs

    def fault(self, code=0x2310, register=0x03):
        self.drive.fault(self.now)
        self.drive.events.append(("emcy", code, register))


def test_fault_reset_waits_for_fault_and_recovers_a_drive_with_a_slow_fault_reaction():
    """Before: the reset pulse went out in Fault reaction active (ignored), "recover" answered
    cleared, and the fault latched again."""
    bed = Bed(ScriptedDrive(reaction_time=0.3))   # fault_reaction_timeout 1 s
    bed.run(0.01)
    bed.fault()
    bed.run(0.005)
    assert bed.master.faults and bed.drive.state == DriveState.FAULT_REACTION_ACTIVE
    future = bed.master.request("recover")
    bed.run(0.5)
    ok, message = future.result(0)
    assert ok, message
    assert bed.drive.edges_outside_fault == 0
    assert bed.drive.state == DriveState.SWITCH_ON_DISABLED and not bed.master.faults


def test_fault_reset_gives_up_after_fault_reaction_timeout():
    bed = Bed(ScriptedDrive(reaction_time=10.0), fault_reaction_timeout=0.2)
    bed.run(0.01)
    bed.fault()
    bed.run(0.005)
    future = bed.master.request("recover")
    bed.run(0.4)
    ok, message = future.result(0)
    assert not ok and "fault_reaction_timeout" in message and bed.master.faults.active.get(Fault.DRIVE_FAULT)


def test_post_reset_check_is_by_time_not_cycles():
    """A drive that takes 40 ms to leave Fault after the reset edge: before, the master judged it
    after 10 cycles (10 ms) and latched the fault again."""
    bed = Bed(ScriptedDrive(reset_delay=0.04))   # reset_check_time 0.1 s
    bed.run(0.01)
    bed.fault()
    bed.run(0.01)
    future = bed.master.request("recover")
    bed.run(0.2)
    ok, message = future.result(0)
    assert ok, message
    assert not bed.master.faults and bed.drive.state == DriveState.SWITCH_ON_DISABLED


def test_recover_is_judged_over_a_window():
    """One late TPDO pair at the moment of the recover no longer refuses it."""
    bed = Bed(ScriptedDrive(), stale_fault_cycles=5)   # recover_window 0.1 s
    bed.run(0.01)
    bed.drive.answer = False
    bed.run(0.01)
    assert bed.master.faults.active.get(Fault.STALE_FEEDBACK)
    bed.drive.answer = True
    bed.run(0.01)
    bed.drive.answer = False                                  # one late pair: stale this cycle
    future = bed.master.request("recover")
    bed.run(0.001)
    bed.drive.answer = True
    bed.run(0.05)
    ok, message = future.result(0)
    assert ok, message


def test_a_warning_emcy_is_reported_not_latched():
    """Before: every non-zero EMCY latched a fault with immediate power-off."""
    bed = Bed(ScriptedDrive())
    bed.run(0.01)
    bed.drive.warning = True
    bed.drive.events.append(("emcy", 0x4310, 0x09))           # temperature warning, drive keeps operating
    outputs = bed.run(0.05)
    assert not bed.master.faults
    assert outputs[-1].commanded_torque == pytest.approx(5.0, abs=0.02)
    assert outputs[-1].last_emcy_code == 0x4310
    assert any("0x4310" in text for _, text in bed.master.warnings)
    bed.drive.events.append(("emcy", 0x4310, 0x00))           # register 0: no error present
    bed.run(0.01)
    assert not bed.master.faults


def test_an_emcy_with_a_faulted_statusword_latches():
    bed = Bed(ScriptedDrive())
    bed.run(0.01)
    bed.fault(0x2310, 0x03)
    outputs = bed.run(0.003)
    assert bed.master.faults.active.get(Fault.EMCY) and all(o.commanded_torque == 0.0 for o in outputs)


def test_an_undecided_emcy_latches_after_the_decision_time():
    bed = Bed(ScriptedDrive())   # emcy_decision_time 0.01 s
    bed.run(0.01)
    bed.drive.events.append(("emcy", 0x2310, 0x03))           # register set, statusword says nothing
    outputs = bed.run(0.005)
    assert not bed.master.faults and all(o.commanded_torque == 0.0 for o in outputs)
    bed.run(0.01)
    assert bed.master.faults.active.get(Fault.EMCY)


def test_bus_state_is_reported_and_bus_off_latches():
    from swingboard_driver.can_link import decode_error_frame     # new in issue 14: imported here
    bed = Bed(ScriptedDrive())
    bed.run(0.01)
    bed.drive.events.append(("bus",) + decode_error_frame(0x04, bytes([0, 0x20, 0, 0, 0, 0, 0, 0])))
    bed.run(0.002)
    assert not bed.master.faults and bed.master.bus_state == "error_passive"
    assert any("error passive" in text for _, text in bed.master.warnings)
    bed.drive.events.append(("bus",) + decode_error_frame(0x40, bytes(8)))
    bed.run(0.002)
    assert bed.master.faults.active.get(Fault.BUS_ERROR) and bed.master.bus_state == "bus_off"
