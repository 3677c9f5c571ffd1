"""fault_injection commands act on the real emulated drive and bus; bad commands change nothing."""
import time

import pytest

from swingboard_driver import fault_injection, pdo
from swingboard_driver.faults import Fault

BOUND = 3.0     # s, liveness bound


def _eventually(predicate):
    deadline = time.monotonic() + BOUND
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.002)
    return bool(predicate())


@pytest.fixture
def bed(sim_bed):
    bed = sim_bed()
    bed.enable()
    return bed


def _apply(bed, command):
    return fault_injection.apply(command, bed.emulator, bed.stack.bus, bed.settings.drive_node_id)


def test_emcy_command_faults_the_drive_and_the_master_latches_it(bed):
    assert "0x8611" in _apply(bed, "emcy 0x8611")
    assert _eventually(lambda: bed.master.faults.flags & Fault.EMCY), bed.master.faults.texts()
    assert _eventually(lambda: bed.output.commanded_torque == 0.0)


def test_drop_and_heartbeat_and_send_error_set_the_emulator_hooks_and_clear_resets_them(bed):
    _apply(bed, "drop all")
    node = bed.settings.drive_node_id
    assert {pdo.RPDO1_BASE + node, pdo.SYNC_COB_ID} <= bed.emulator.drop_rx
    assert {pdo.TPDO1_BASE + node, pdo.TPDO2_BASE + node} <= bed.emulator.drop_tx
    _apply(bed, "stop_heartbeat")
    _apply(bed, "send_error")
    _apply(bed, "patient_torque -2.5")
    assert not bed.emulator.heartbeat_enabled and bed.stack.bus.fail_sends
    assert bed.emulator.model.external_torque == -2.5
    _apply(bed, "clear")
    assert bed.emulator.heartbeat_enabled and not bed.stack.bus.fail_sends
    assert not bed.emulator.drop_rx and not bed.emulator.drop_tx
    assert bed.emulator.model.external_torque == 0.0


@pytest.mark.parametrize("command", ["", "explode", "emcy", "emcy banana", "emcy 0x10000", "drop wheels",
                                     "patient_torque nan", "stop_heartbeat now"])
def test_bad_commands_are_refused_with_a_reason_and_change_nothing(bed, command):
    with pytest.raises(fault_injection.InjectionError) as error:
        _apply(bed, command)
    assert str(error.value)
    assert bed.emulator.heartbeat_enabled and not bed.emulator.drop_rx and not bed.stack.bus.fail_sends
    assert not bed.master.faults


def test_without_an_emulated_drive_injection_is_refused():
    with pytest.raises(fault_injection.InjectionError, match="sim_can"):
        fault_injection.apply("stop_heartbeat", None, None, 2)


def test_the_service_request_names_the_fault_by_its_enum():
    from swingboard_msgs.srv import InjectFault

    Request = InjectFault.Request
    assert fault_injection.request_command(Request.FAULT_EMCY, emcy_code=0x8611) == "emcy 0x8611"
    assert fault_injection.request_command(Request.FAULT_STOP_HEARTBEAT) == "stop_heartbeat"
    assert fault_injection.request_command(Request.FAULT_DROP_FRAMES, frames=Request.FRAMES_TPDO) == "drop tpdo"
    assert fault_injection.request_command(Request.FAULT_DROP_FRAMES, frames=Request.FRAMES_ALL) == "drop all"
    assert fault_injection.request_command(Request.FAULT_SEND_ERROR) == "send_error"
    assert fault_injection.request_command(Request.FAULT_PATIENT_TORQUE, patient_torque=-2.5) == "patient_torque -2.5"
    assert fault_injection.request_command(Request.FAULT_CLEAR) == "clear"
    for message, request in (("unknown fault 0", Request()),
                             ("needs emcy_code", Request(fault=Request.FAULT_EMCY)),
                             ("needs frames", Request(fault=Request.FAULT_DROP_FRAMES, frames=9)),
                             ("finite patient_torque", Request(fault=Request.FAULT_PATIENT_TORQUE,
                                                              patient_torque=float("nan")))):
        with pytest.raises(fault_injection.InjectionError, match=message):
            fault_injection.request_command(request.fault, request.emcy_code, request.frames, request.patient_torque)

