"""Every driver fault over sim_can: inject it, check the torque goes to zero (at the master and
at the emulated drive) within a liveness bound, that the fault is reported with its code and
text and stays latched after the cause is gone, and that only an explicit recover clears it."""
from __future__ import annotations

import time
from dataclasses import replace


from swingboard_driver import pdo
from swingboard_driver.cia402 import DriveState
from swingboard_driver.faults import Fault

BOUND = 3.0      # s, generous liveness bound (the deadlines in conftest's TEST_LINK are 0.5 s)
# The product's stale-feedback limit: with zero torque the board must not fall for long.
STALE_LIMITS = dict(stale_fault_cycles=20)


def assert_torque_off(bed, fault):
    assert bed.wait_for(lambda: bed.master.faults.flags & fault, BOUND), f"{fault!r} not latched: {bed.master.faults.texts()}"
    assert bed.wait_for(lambda: bed.output.commanded_torque == 0.0 and bed.drive.applied_torque == 0.0, BOUND), bed.describe()
    assert bed.output.fault_flags & fault
    assert bed.master.faults.active[fault].text            # reported with its text
    assert bed.wait_for(lambda: bed.drive.state not in (DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE), 3.0)
    assert bed.drive.brake_engaged


def assert_recovers(bed):
    """Recover succeeds once the cause is gone (the cycle needs a few periods to see that)."""
    result = []
    assert bed.wait_for(lambda: result.append(bed.recover()) or result[-1][0], BOUND, step=0.02), result[-1]
    assert bed.wait_for(lambda: bed.drive.state == DriveState.SWITCH_ON_DISABLED and not bed.master.faults), bed.describe()
    assert bed.output.fault_flags == 0
    # Recover never re-enables by itself: enabling again is explicit.
    time.sleep(0.05)
    assert bed.drive.state == DriveState.SWITCH_ON_DISABLED
    bed.enable()


def test_drive_heartbeat_lost(sim_bed):
    bed = sim_bed()
    bed.enable()
    bed.emulator.heartbeat_enabled = False
    assert_torque_off(bed, Fault.DRIVE_HEARTBEAT_LOST)
    assert "heartbeat" in bed.master.faults.active[Fault.DRIVE_HEARTBEAT_LOST].text
    ok, message = bed.recover()
    assert not ok and "heartbeat" in message               # refused while the cause is present
    bed.emulator.heartbeat_enabled = True
    time.sleep(0.2)
    assert bed.master.faults.flags & Fault.DRIVE_HEARTBEAT_LOST   # still latched
    assert_recovers(bed)


def test_drive_loses_master_heartbeat(sim_bed):
    bed = sim_bed()
    bed.enable()
    bed.stack.link.heartbeat_enabled = False
    assert_torque_off(bed, Fault.MASTER_HEARTBEAT_LOST)
    # The drive passes through Fault reaction active on its own clock: wait for Fault.
    assert bed.wait_for(lambda: bed.drive.state == DriveState.FAULT, BOUND), bed.describe()
    assert bed.drive.error_code == 0x8130
    assert bed.output.last_emcy_code == 0x8130 and bed.output.fault_flags & Fault.EMCY
    assert not bed.recover()[0]
    bed.stack.link.heartbeat_enabled = True
    assert_recovers(bed)


def test_master_process_death_stops_the_drive(sim_bed):
    """The host dies (cycle stops: no RPDO, SYNC, heartbeat): the drive faults by itself."""
    bed = sim_bed()
    bed.enable()
    bed.runner.stop()
    assert bed.wait_for(lambda: bed.drive.state == DriveState.FAULT, BOUND)
    assert bed.drive.applied_torque == 0.0 and bed.drive.brake_engaged
    assert bed.drive.error_code in (0x8130, 0x8250, 0x8700)


def test_rpdo_deadline(sim_bed):
    bed = sim_bed()
    bed.enable()
    bed.emulator.drop_rx.add(pdo.RPDO1_BASE + bed.settings.drive_node_id)
    assert_torque_off(bed, Fault.SYNC_LOST)
    assert bed.drive.error_code == 0x8250 and bed.output.last_emcy_code == 0x8250
    bed.emulator.drop_rx.clear()
    assert_recovers(bed)


def test_sync_loss(sim_bed):
    bed = sim_bed(limits=STALE_LIMITS)
    bed.enable()
    bed.emulator.drop_rx.add(pdo.SYNC_COB_ID)
    assert_torque_off(bed, Fault.STALE_FEEDBACK)            # no SYNC -> no TPDOs at once
    assert bed.wait_for(lambda: bed.master.faults.flags & Fault.SYNC_LOST, BOUND)   # then the drive's EMCY 0x8700
    bed.emulator.drop_rx.clear()
    assert_recovers(bed)


def test_emcy_latches_and_recovers(sim_bed):
    bed = sim_bed()
    bed.enable()
    bed.emulator.inject_emcy(0x4310)
    assert_torque_off(bed, Fault.EMCY)
    assert "0x4310" in bed.master.faults.active[Fault.EMCY].text
    assert bed.output.fault_flags & Fault.DRIVE_FAULT
    assert_recovers(bed)


def test_persistent_drive_fault_refuses_reset(sim_bed):
    bed = sim_bed()
    bed.enable()
    bed.emulator.inject_emcy(0x2310, persistent=True)
    assert_torque_off(bed, Fault.EMCY)
    bed.recover()                                           # master causes gone, the drive's is not
    assert bed.wait_for(lambda: bed.master.faults.flags & Fault.DRIVE_FAULT, BOUND)
    assert bed.wait_for(lambda: bed.drive.state == DriveState.FAULT, BOUND), bed.describe()
    bed.emulator.clear_fault_cause()
    assert_recovers(bed)


def test_bus_error(sim_bed):
    bed = sim_bed()
    bed.enable()
    bed.stack.bus.fail_sends = True
    assert_torque_off(bed, Fault.BUS_ERROR)                 # the drive also stops: RPDO deadline
    assert "send failed" in bed.master.faults.active[Fault.BUS_ERROR].text
    assert not bed.recover()[0]
    bed.stack.bus.fail_sends = False
    time.sleep(0.05)
    assert_recovers(bed)


def test_stale_tpdos(sim_bed):
    bed = sim_bed(limits=STALE_LIMITS)
    bed.enable()
    node = bed.settings.drive_node_id
    bed.emulator.drop_tx.update({pdo.TPDO1_BASE + node, pdo.TPDO2_BASE + node})
    assert_torque_off(bed, Fault.STALE_FEEDBACK)
    bed.emulator.drop_tx.clear()
    assert_recovers(bed)


def test_delayed_tpdos_are_stale(sim_bed):
    bed = sim_bed(limits=STALE_LIMITS)
    bed.enable()
    node = bed.settings.drive_node_id
    bed.emulator.delay_tx.update({pdo.TPDO1_BASE + node: 0.2, pdo.TPDO2_BASE + node: 0.2})
    assert_torque_off(bed, Fault.STALE_FEEDBACK)
    bed.emulator.delay_tx.clear()
    assert_recovers(bed)


def test_malformed_tpdo(sim_bed):
    bed = sim_bed()
    bed.enable()
    bed.emulator.send_raw(pdo.TPDO1_BASE + bed.settings.drive_node_id, b"\x27\x02\x00\x00\x00")
    assert_torque_off(bed, Fault.BUS_ERROR)
    assert "malformed TPDO1" in bed.master.faults.active[Fault.BUS_ERROR].text
    assert_recovers(bed)


def test_over_speed_quick_stops(sim_bed):
    bed = sim_bed(limits=dict(over_speed=0.5))
    bed.enable()
    bed.command(bed.hold_torque() + 3.0)
    assert bed.wait_for(lambda: bed.drive.state == DriveState.QUICK_STOP_ACTIVE or bed.master.faults, BOUND)
    assert bed.master.faults.flags == Fault.OVER_SPEED
    assert bed.output.commanded_torque == 0.0
    # The drive ramps the crank to standstill (0x6085), then switches off with the brake on.
    assert bed.wait_for(lambda: bed.drive.state == DriveState.SWITCH_ON_DISABLED, 3.0)
    assert bed.drive.crank_velocity == 0.0 and bed.drive.brake_engaged
    bed.command(bed.hold_torque())
    assert_recovers(bed)


def test_over_torque(sim_bed):
    bed = sim_bed()
    bed.enable()
    bed.drive.torque_actual_offset = 45.0                  # torque actual reads beyond 40 N*m
    assert_torque_off(bed, Fault.OVER_TORQUE)
    assert not bed.recover()[0]
    bed.drive.torque_actual_offset = 0.0
    assert_recovers(bed)


def test_following_window(sim_bed):
    bed = sim_bed(limits=dict(following_window=0.1, following_time=0.05))
    bed.enable()
    bed.inputs = replace(bed.inputs, setpoint_crank_angle=bed.output.crank_angle + 0.5)
    assert_torque_off(bed, Fault.FOLLOWING_ERROR)
    assert "following error" in bed.master.faults.active[Fault.FOLLOWING_ERROR].text
    bed.inputs = replace(bed.inputs, setpoint_crank_angle=None)
    assert_recovers(bed)


def test_enable_timeout(sim_bed):
    bed = sim_bed(limits=dict(enable_timeout=0.2))
    bed.drive.safe_torque_off = True
    ok, _ = bed.master.request("enable").result(1.0)
    assert ok
    bed.command(5.0)
    assert bed.wait_for(lambda: bed.master.faults.flags & Fault.ENABLE_TIMEOUT, BOUND)
    assert bed.output.commanded_torque == 0.0 and bed.drive.applied_torque == 0.0
    assert "SWITCHED_ON" in bed.master.faults.active[Fault.ENABLE_TIMEOUT].text
    ok, message = bed.master.request("enable").result(1.0)
    assert not ok and "recover first" in message
    bed.drive.safe_torque_off = False
    assert_recovers(bed)


def test_drive_reset_while_operational_is_a_fault(sim_bed):
    bed = sim_bed()
    bed.enable()
    bed.stack.link.network.send_message(0, bytes([0x81, bed.settings.drive_node_id]))   # a stray NMT reset
    assert_torque_off(bed, Fault.DRIVE_HEARTBEAT_LOST)


def test_safety_stop_category_0_disables_at_once(sim_bed):
    bed = sim_bed()
    bed.enable(torque=bed.hold_torque() + 1.0)
    assert bed.wait_for(lambda: abs(bed.drive.crank_velocity) > 0.1)
    bed.inputs = replace(bed.inputs, torque_allowed=False, inhibit_flags=2, stop_category=0)
    assert bed.wait_for(lambda: bed.drive.state == DriveState.SWITCHED_ON and bed.drive.applied_torque == 0.0, BOUND)
    assert bed.drive.brake_engaged and not bed.master.faults     # a safety stop is not a driver fault
    assert DriveState.QUICK_STOP_ACTIVE not in [o.drive_state for o in bed.outputs[-3000:]]
    assert bed.wait_for(lambda: bed.drive.crank_velocity == 0.0)    # the brake stops and holds the crank
    bed.inputs = replace(bed.inputs, torque_allowed=True, inhibit_flags=0, stop_category=None)
    bed.command(bed.hold_torque())
    assert bed.wait_for(lambda: bed.drive.state == DriveState.OPERATION_ENABLED, BOUND)


def test_safety_stop_category_1_quick_stops(sim_bed):
    bed = sim_bed()
    bed.enable(torque=bed.hold_torque() + 1.0)
    assert bed.wait_for(lambda: abs(bed.drive.crank_velocity) > 0.3)
    bed.inputs = replace(bed.inputs, torque_allowed=False, inhibit_flags=2, stop_category=1)
    assert bed.wait_for(lambda: bed.drive.state == DriveState.QUICK_STOP_ACTIVE, BOUND)
    assert bed.output.commanded_torque == 0.0
    # Ramp to standstill, then switch-on disabled; while the STOP lasts the brake holds.
    assert bed.wait_for(lambda: bed.drive.state == DriveState.SWITCHED_ON, 3.0)
    assert bed.drive.crank_velocity == 0.0 and bed.drive.brake_engaged and not bed.master.faults


def test_halt_is_a_quick_stop_then_disabled(sim_bed):
    bed = sim_bed()
    bed.enable(torque=bed.hold_torque() + 1.0)
    assert bed.wait_for(lambda: abs(bed.drive.crank_velocity) > 0.3), bed.drive.crank_velocity
    ok, _ = bed.master.request("halt").result(1.0)
    assert ok
    assert bed.wait_for(lambda: bed.drive.state == DriveState.SWITCH_ON_DISABLED, 3.0)
    assert bed.drive.crank_velocity == 0.0 and not bed.master.faults
    states = [o.drive_state for o in bed.outputs[-3000:]]
    assert DriveState.QUICK_STOP_ACTIVE in states


def test_patient_resistance_trips_the_following_window(sim_bed):
    bed = sim_bed(limits=dict(following_window=0.1, following_time=0.05))
    bed.enable()
    start = bed.output.crank_angle
    bed.inputs = replace(bed.inputs, setpoint_crank_angle=start)
    bed.emulator.set_patient_torque(-3.0)                   # the patient pushes against the board
    assert_torque_off(bed, Fault.FOLLOWING_ERROR)
    assert bed.output.crank_angle < start - 0.1             # it did push the crank back
    bed.emulator.set_patient_torque(0.0)


def test_never_enabled_before_the_mode_is_cst_and_never_halted(sim_bed):
    bed = sim_bed(limits=dict(enable_timeout=0.3))
    bed.drive.config.mode_of_operation = 9                  # the drive still reports CSV
    bed.master.request("enable").result(1.0)
    bed.command(5.0)
    assert bed.wait_for(lambda: bed.master.faults.flags & Fault.ENABLE_TIMEOUT, BOUND)
    words = [o.controlword for o in bed.outputs]
    assert 0x0F not in words and not any(word & 0x100 for word in words)
    assert bed.drive.applied_torque == 0.0


def test_malformed_rpdo_faults_the_drive(sim_bed):
    bed = sim_bed()
    bed.enable()
    bed.stack.link.network.send_message(pdo.RPDO1_BASE + bed.settings.drive_node_id, b"\x0f\x00\x00")
    assert_torque_off(bed, Fault.EMCY)
    assert bed.output.last_emcy_code == 0x8210
    assert_recovers(bed)


def test_candump_log_of_every_frame(tmp_path):
    """The optional candump log, read back with python-can's own candump reader."""
    import can

    from swingboard_driver.backends import BackendOptions, dynamics_plant_factory, open_stack
    from swingboard_driver.can_link import LinkSettings
    from swingboard_driver.units import DriveScaling

    import pathlib
    eds = str(pathlib.Path(__file__).resolve().parents[3] / "config" / "eds" / "swingboard_drive.eds")
    path = tmp_path / "driver.log"
    stack = open_stack(BackendOptions(backend="sim_can", eds_path=eds, candump_log=str(path)),
                       LinkSettings(), DriveScaling(131072, 10.0, 1.27), dynamics_plant_factory("", -1.0, 0.0))
    stack.link.configure()
    for _ in range(5):
        stack.link.exchange(0x06, 0, time.monotonic())
        time.sleep(0.005)
    stack.close()
    frames = list(can.CanutilsLogReader(str(path)))
    ids = [frame.arbitration_id for frame in frames]
    assert 0x000 in ids and 0x702 in ids                    # NMT reset and the boot-up
    assert 0x602 in ids and 0x582 in ids                    # SDO configuration both ways
    assert ids.count(0x080) == 5 and ids.count(0x202) == 5  # SYNC and RPDO1 per exchange
    assert ids.count(0x302) == 5                            # and RPDO2
    assert ids.count(0x182) >= 4 and ids.count(0x282) >= 4  # TPDOs answering them
    rpdo = [frame for frame in frames if frame.arbitration_id == 0x202][0]
    assert bytes(rpdo.data) == pdo.pack_rpdo1(0x06, 0, 0)   # an int command: CST target torque
    rpdo2 = [frame for frame in frames if frame.arbitration_id == 0x302][0]
    assert bytes(rpdo2.data) == pdo.pack_rpdo2(0, 0)
