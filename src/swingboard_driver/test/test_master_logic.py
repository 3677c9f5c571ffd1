"""The master's cycle logic against a scripted link (exact cycle counts, no threads): stale
feedback hold/zero/fault, torque gating and clamping, requests, the command gate."""
from dataclasses import replace

import can
import pytest

from swingboard_driver import pdo
from swingboard_driver.can_link import Feedback
from swingboard_driver.cia402 import DriveState, statusword_for
from swingboard_driver.command_gate import CommandGate, GateSettings
from swingboard_driver.faults import Fault
from swingboard_driver.master import (INHIBIT_COMMAND_STALE, INHIBIT_NOT_ENABLED, INHIBIT_SAFETY_NOT_OK,
                                      INHIBIT_TORQUE_OFF,
                                      CycleInput, DriveMaster, Supervision)
from swingboard_driver.units import DriveScaling

SCALING = DriveScaling(131072, 10.0, 1.27)
PERIOD = 0.001
GO = CycleInput(torque=5.0, torque_allowed=True, inhibit_flags=0, stop_category=None)


class ScriptedLink:
    """A drive that is operation enabled and answers every SYNC unless told otherwise."""

    drive_nmt_state = pdo.NMT_OPERATIONAL
    heartbeat_enabled = True

    def __init__(self):
        self.state = DriveState.OPERATION_ENABLED
        self.answer = True
        self.sent = []
        self.commands = []                 # the RxCommand of every cycle
        self.fail = False
        self.events = []

    def exchange(self, controlword, torque, now):
        if self.fail:
            raise can.CanOperationError("bus off")
        self.sent.append((controlword, torque.target_torque))
        self.commands.append(torque)

    def take_feedback(self):
        if not self.answer:
            return None
        return Feedback(pdo.Tpdo1(statusword_for(self.state), 0, 0), pdo.Tpdo2(0, 0, 10), 0.0)

    def take_events(self):
        events, self.events = self.events, []
        return events

    def drive_heartbeat_age(self, now):
        return 0.0


def make(**limits):
    link = ScriptedLink()
    master = DriveMaster(link, SCALING, Supervision(**limits), PERIOD)
    master.request("enable")
    return link, master


def run(master, cycles, inputs=GO, start=[0.0]):
    outputs = []
    for _ in range(cycles):
        start[0] += PERIOD
        outputs.append(master.cycle(start[0], inputs))
    return outputs


def test_stale_feedback_holds_two_cycles_then_zero_then_fault():
    link, master = make(stale_hold_cycles=2, stale_fault_cycles=6)
    assert run(master, 3)[-1].commanded_torque == pytest.approx(5.0, abs=0.02)
    link.answer = False
    outputs = run(master, 7)
    torques = [o.commanded_torque for o in outputs]
    assert torques[0] != 0.0 and torques[1] != 0.0            # held for 2 cycles
    assert torques[2:] == [0.0] * 5                            # then zero
    faulted = [bool(o.fault_flags & Fault.STALE_FEEDBACK) for o in outputs]
    assert faulted == [False] * 5 + [True] * 2                 # then the fault, at the 6th stale cycle
    link.answer = True
    assert run(master, 5)[-1].fault_flags & Fault.STALE_FEEDBACK
    assert all(o.commanded_torque == 0.0 for o in run(master, 5))


def test_torque_only_when_allowed_and_enabled_and_clamped():
    link, master = make(max_torque=10.0, over_torque=12.0)
    assert run(master, 2, replace(GO, torque=50.0))[-1].commanded_torque == pytest.approx(10.0, abs=0.02)
    out = run(master, 1, replace(GO, torque_allowed=False, inhibit_flags=INHIBIT_COMMAND_STALE))[-1]
    assert out.commanded_torque == 0.0 and out.inhibit_flags & INHIBIT_COMMAND_STALE
    link.state = DriveState.SWITCHED_ON
    out = run(master, 1)[-1]
    assert out.commanded_torque == 0.0 and out.inhibit_flags & INHIBIT_NOT_ENABLED
    assert link.sent[-1] == (0x0F, 0)                          # enable operation, zero torque until confirmed


@pytest.mark.parametrize("inhibit", [INHIBIT_COMMAND_STALE, INHIBIT_TORQUE_OFF])
def test_no_command_to_apply_halts_without_a_power_stage_cycle(inhibit):
    """Before: disable operation (0x07), i.e. the power stage and brake cycled at every stale
    command. Now the drive halts (bit 8) and holds with the power stage on, or quick-stops."""
    link, master = make()
    run(master, 2)
    run(master, 1, replace(GO, torque_allowed=False, inhibit_flags=inhibit))
    assert link.sent[-1] == (0x10F, 0)                         # enable operation + halt, zero torque
    run(master, 1)
    assert link.sent[-1][0] == 0x0F                            # fresh again: the halt bit clears
    link, master = make(stale_reaction="quick_stop")
    run(master, 2)
    run(master, 1, replace(GO, torque_allowed=False, inhibit_flags=inhibit))
    assert link.sent[-1] == (0x02, 0)
    link.state = DriveState.SWITCHED_ON                        # not powered: stays off, the brake holds
    run(master, 1, replace(GO, torque_allowed=False, inhibit_flags=inhibit))
    assert link.sent[-1] == (0x07, 0)


def test_safety_stop_categories_select_the_controlword():
    link, master = make()
    run(master, 2)
    run(master, 1, replace(GO, torque_allowed=False, inhibit_flags=INHIBIT_SAFETY_NOT_OK, stop_category=0))
    assert link.sent[-1] == (0x07, 0)                          # disable operation: torque off now
    run(master, 1, replace(GO, torque_allowed=False, inhibit_flags=INHIBIT_SAFETY_NOT_OK, stop_category=1))
    assert link.sent[-1] == (0x02, 0)                          # quick stop


def test_send_error_latches_bus_fault_and_recover_waits_for_the_bus():
    link, master = make()
    run(master, 2)
    link.fail = True
    out = run(master, 1)[-1]
    assert out.fault_flags & Fault.BUS_ERROR and out.commanded_torque == 0.0
    future = master.request("recover")
    run(master, 1)
    assert not future.done()                                   # judged over the recover window
    run(master, 100)
    assert future.result(0)[0] is False                        # still failing all that time
    link.fail = False
    run(master, 12)
    future = master.request("recover")
    run(master, 1)
    ok, message = future.result(0)
    assert ok, message
    assert master.intent.value == "disabled"                   # recover never re-enables
    assert link.sent[-1][0] == 0x00


def test_emcy_and_malformed_frames_latch():
    link, master = make()
    run(master, 2)
    link.events = [("emcy", 0x8130, 0x11), ("malformed", "malformed TPDO1: 5 bytes, expected 8")]
    assert run(master, 1)[-1].commanded_torque == 0.0          # undecided EMCY: no torque meanwhile
    link.state = DriveState.FAULT_REACTION_ACTIVE              # the drive's statusword says fault
    out = run(master, 1)[-1]
    assert out.fault_flags & (Fault.EMCY | Fault.MASTER_HEARTBEAT_LOST | Fault.BUS_ERROR) == \
        Fault.EMCY | Fault.MASTER_HEARTBEAT_LOST | Fault.BUS_ERROR
    assert out.last_emcy_code == 0x8130 and out.commanded_torque == 0.0


def test_enable_refused_while_faulted():
    link, master = make()
    link.fail = True
    run(master, 1)
    future = master.request("enable")
    run(master, 1)
    ok, message = future.result(0)
    assert not ok and "recover first" in message


class TestCommandGate:
    settings = GateSettings(command_timeout=0.02, safety_timeout=0.1, setpoint_timeout=0.05)

    def gate(self, sequence=1, level=0, category=255):
        gate = CommandGate(self.settings)
        gate.update_safety(level, category, sequence, received=10.0, stamp=1000.0)
        gate.update_command(3.0, received=10.0, stamp=1000.0)
        return gate

    def test_fresh_ok_and_fresh_command_give_torque(self):
        result = self.gate().evaluate(10.01, 1000.01)
        assert result.torque_allowed and result.torque == 3.0 and result.stop_category is None

    def test_stale_command(self):
        result = self.gate().evaluate(10.05, 1000.05)
        assert not result.torque_allowed and result.inhibit_flags == INHIBIT_COMMAND_STALE

    def test_torque_off_command_gives_no_torque(self):
        gate = self.gate()
        gate.update_command(3.0, received=10.0, stamp=1000.0, torque_off=True)
        result = gate.evaluate(10.01, 1000.01)
        assert not result.torque_allowed and result.torque == 0.0 and result.inhibit_flags == INHIBIT_TORQUE_OFF

    def test_dead_safety_monitor_is_a_category_0_stop(self):
        gate = self.gate()
        gate.update_command(3.0, received=10.15, stamp=1000.15)
        result = gate.evaluate(10.16, 1000.16)
        assert not result.torque_allowed and result.stop_category == 0
        assert result.inhibit_flags == INHIBIT_SAFETY_NOT_OK

    def test_repeating_sequence_is_not_fresh(self):
        gate = self.gate(sequence=7)
        for received in (10.05, 10.09, 10.12):
            gate.update_safety(0, 255, 7, received=received, stamp=1000.0 + received - 10.0)
        gate.update_command(3.0, received=10.12, stamp=1000.12)
        assert gate.evaluate(10.125, 1000.125).stop_category == 0     # same sequence for > timeout

    def test_stop_categories_and_stamp_age(self):
        assert self.gate(level=2, category=1).evaluate(10.01, 1000.01).stop_category == 1
        assert self.gate(level=2, category=0).evaluate(10.01, 1000.01).stop_category == 0
        assert self.gate(level=1).evaluate(10.01, 1000.01).torque_allowed          # WARN still gives torque
        assert self.gate().evaluate(10.01, 1005.0).stop_category == 0              # old stamp
