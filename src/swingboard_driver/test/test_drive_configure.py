"""The real master against the emulated drive over sim_can, configured from each shipped drive
description; and configures that must fail with one error naming the object (the drive then
stays pre-operational and disabled). Real CiA 402 protocol on a python-can virtual bus."""
import copy
import dataclasses
import pathlib

import pytest
import yaml

from swingboard_driver.cia402 import DriveState
from swingboard_driver.master import INHIBIT_SAFETY_NOT_OK

DRIVES = pathlib.Path(__file__).resolve().parents[3] / "config" / "drives"
SHIPPED = sorted(DRIVES.glob("*.yaml"))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_master_runs_the_emulated_drive_configured_from_each_description(sim_bed, path):
    from swingboard_driver.drive_description import load_description     # new in issue 14: imported here
    description = load_description(str(path))
    bed = sim_bed(description=description, initial_crank_angle=0.3)
    bed.enable()
    assert bed.wait_for(lambda: bed.output.has_feedback and abs(bed.output.crank_angle - bed.drive.crank_angle) < 2e-3)
    # Units, polarity and zero: the master reads the crank's own angle, whatever the drive's units.
    assert bed.output.crank_angle == pytest.approx(0.3, abs=0.02)
    bed.command(bed.hold_torque() + 2.0)                     # counter-clockwise push
    assert bed.wait_for(lambda: bed.drive.crank_velocity > 0.05, timeout=3.0), bed.describe()
    assert bed.wait_for(lambda: abs(bed.output.crank_velocity - bed.drive.crank_velocity) < 0.05)
    assert bed.output.crank_velocity > 0.0                   # the sign of the crank, not of the motor
    assert bed.drive.applied_torque > 0.0                    # torque sign through a reversed motor
    bed.command(bed.hold_torque())
    assert not bed.master.faults, bed.master.faults.texts()
    # Unused PDOs are disabled on the drive; the read-back maps are the described ones.
    sdo = bed.emulator.node.sdo
    for config in description.tpdo:
        cob = sdo[0x1800 + config.number - 1][1].raw
        assert bool(cob & 0x80000000) == (not config.enabled)
        if config.enabled:
            assert cob & 0x7FF == config.cob_id
    assert [layout.cob_id for layout in bed.emulator._tpdo_layouts] == [p.cob_id for p in description.enabled_tpdos()]


DEFAULT = DRIVES / "swingboard_emulated.yaml"
VENDOR = DRIVES / "vendor_mrpm.yaml"


def described(path, edit=None):
    """A description parsed from ``path`` after ``edit(drive_section)``."""
    from swingboard_driver.drive_description import parse_description
    doc = copy.deepcopy(yaml.safe_load(pathlib.Path(path).read_text()))
    if edit:
        edit(doc["drive"])
    return parse_description(doc, str(path))


def emulate(**emulation):
    """An edit giving the emulated drive other facts (``emulation`` section)."""
    def edit(drive):
        drive.setdefault("emulation", {}).update(emulation)
    return edit


def test_a_drive_lacking_a_required_object_fails_the_configure_naming_it(sim_stack):
    error, _ = sim_stack(described(DEFAULT), described(DEFAULT, emulate(lacks=[0x6085])))
    assert error and "lacks 0x6085" in error and "disabled" in error, error


def test_a_drive_lacking_an_optional_object_is_configured_with_a_warning(sim_stack):
    error, stack = sim_stack(described(DEFAULT), described(DEFAULT, emulate(lacks=[0x605E])))
    assert error is None, error
    assert any("0x605E" in text for text in stack.link.configure_warnings), stack.link.configure_warnings


def test_a_refused_write_fails_the_configure_naming_the_object(sim_stack):
    def quick_stop_option_7(drive):
        next(w for w in drive["sdo"] if w["index"] == 0x605A)["value"] = 7
    error, _ = sim_stack(described(DEFAULT, quick_stop_option_7), described(DEFAULT))
    assert error and "refused 0x605A" in error and "0x06090030" in error, error


def test_a_mode_the_drive_does_not_support_fails_the_configure_naming_0x6502(sim_stack):
    error, _ = sim_stack(described(DEFAULT), described(DEFAULT, emulate(objects={"0x6502": 0x80})))   # CSP only
    assert error and "0x6502" in error and "cyclic synchronous torque" in error, error


def test_other_units_fail_the_configure_naming_the_object(sim_stack):
    error, _ = sim_stack(described(DEFAULT), described(DEFAULT, emulate(objects={"0x608F:1": 4096})))
    assert error and "0x608F" in error and "4096" in error, error
    error, _ = sim_stack(described(VENDOR), described(VENDOR, emulate(objects={"0x60A9": 0x00B44700})))   # rpm, not 0.001 rpm
    assert error and "0x60A9 (SI unit velocity) reports 0x00B44700" in error, error
    error, _ = sim_stack(described(VENDOR), described(VENDOR, emulate(objects={"0x6076": 1270})))
    assert error and "0x6076" in error, error


def test_the_emulated_drive_refuses_an_unsupported_mode_with_an_sdo_abort(sim_stack):
    from canopen.sdo.exceptions import SdoAbortedError
    error, stack = sim_stack(described(DEFAULT), described(DEFAULT))
    assert error is None, error
    with pytest.raises(SdoAbortedError) as abort:
        stack.link.node.sdo[0x6060].raw = 1                    # profile position: not in 0x6502
    assert abort.value.code == 0x06090030
    stack.link.node.sdo[0x6060].raw = 10                       # CST is


# -- the emulated drive obeys its object dictionary (each failed on the emulator before) --------
def write(bed, index, value, subindex=0):
    """An SDO write while the cycle runs (test setup only; the product never does this)."""
    variable = bed.stack.link.node.sdo[index]
    (variable[subindex] if subindex else variable).raw = value


def test_nmt_stop_while_enabled_reacts_per_0x6007(sim_bed):
    bed = sim_bed()
    bed.enable()
    bed.stack.link.node.nmt.send_command(0x02)                  # NMT stop
    assert bed.wait_for(lambda: bed.drive.state in (DriveState.FAULT_REACTION_ACTIVE, DriveState.FAULT)), bed.describe()
    assert bed.drive.error_code == 0x8100 and bed.drive.brake_engaged


def test_nmt_stop_with_0x6007_disable_voltage(sim_bed):
    bed = sim_bed()
    write(bed, 0x6007, 2)
    bed.enable()
    bed.stack.link.node.nmt.send_command(0x80)                  # NMT pre-operational
    assert bed.wait_for(lambda: bed.drive.state == DriveState.SWITCH_ON_DISABLED), bed.describe()


def test_fault_reaction_option_ramps_in_fault_reaction_active_and_recover_waits(sim_bed):
    """0x605E = 2: the drive brakes on its quick-stop ramp in Fault reaction active, then Fault;
    the master's reset waits for Fault and the recover succeeds."""
    bed = sim_bed(limits=dict(over_speed=10.0, fault_reaction_timeout=3.0))
    write(bed, 0x605E, 2)
    write(bed, 0x6085, round(bed.scaling.crank_acceleration_to_increments(0.5)))   # a slow ramp: 0.5 rad/s^2
    bed.enable()
    bed.command(bed.hold_torque() + 4.0)
    assert bed.wait_for(lambda: bed.drive.crank_velocity > 0.3, timeout=3.0), bed.describe()
    bed.emulator.inject_emcy(0x2310)
    assert bed.wait_for(lambda: bed.drive.state == DriveState.FAULT_REACTION_ACTIVE)
    assert bed.wait_for(lambda: bed.output.drive_state == DriveState.FAULT_REACTION_ACTIVE)
    assert not bed.drive.brake_engaged                          # the ramp brakes with the power stage
    ok, message = bed.recover()
    assert ok, message + " " + bed.describe()
    assert bed.drive.state == DriveState.SWITCH_ON_DISABLED and abs(bed.drive.crank_velocity) < 0.05


def test_quick_stop_option_6_holds_in_quick_stop_active_until_the_master_disables(sim_bed):
    """0x605A = 6: quick-stop ramp, then hold in Quick stop active, powered, reporting the finished
    stop with statusword bit 10; the master then sends disable voltage (transition 12). Before
    issue 14 the drive always went to Switch on disabled; before the master's fix it stayed in
    Quick stop active for ever (test_quick_stop_options.py)."""
    bed = sim_bed(limits=dict(over_speed=10.0))
    write(bed, 0x605A, 6)
    bed.enable()
    bed.command(bed.hold_torque() + 3.0)
    assert bed.wait_for(lambda: bed.drive.crank_velocity > 0.3, timeout=3.0), bed.describe()
    bed.master.request("halt")
    assert bed.wait_for(lambda: bed.drive.state == DriveState.QUICK_STOP_ACTIVE)
    assert bed.wait_for(lambda: bed.drive.state == DriveState.SWITCH_ON_DISABLED, timeout=3.0), bed.describe()
    assert bed.drive.brake_engaged and abs(bed.drive.crank_velocity) < 0.05
    # The stop ran its ramp in Quick stop active and ended on the drive's bit 10, not on a timeout.
    assert any(o.drive_state == DriveState.QUICK_STOP_ACTIVE and o.statusword & 0x400 for o in bed.outputs)


def test_a_stale_command_halts_with_the_power_stage_on(sim_bed):
    """Before: disable operation, the power stage off and the brake on at every stale command."""
    from swingboard_driver.master import INHIBIT_COMMAND_STALE
    bed = sim_bed()
    bed.enable()
    bed.inputs = dataclasses.replace(bed.inputs, torque_allowed=False, inhibit_flags=INHIBIT_COMMAND_STALE)
    assert bed.wait_for(lambda: bed.output.statusword & 0x400 and bed.drive.halted, timeout=3.0), bed.describe()
    assert bed.drive.state == DriveState.OPERATION_ENABLED and not bed.drive.brake_engaged
    assert abs(bed.drive.crank_velocity) < 0.02
    bed.inputs = dataclasses.replace(bed.inputs, torque_allowed=True, inhibit_flags=0)
    assert bed.wait_for(lambda: not bed.drive.halted and bed.output.commanded_torque != 0.0)


def test_a_warning_emcy_over_the_bus_is_reported_not_latched(sim_bed):
    bed = sim_bed()
    bed.enable()
    bed.emulator.inject_warning(0x4310)
    assert bed.wait_for(lambda: bed.output.statusword & 0x80 and bed.output.last_emcy_code == 0x4310)
    assert bed.wait_for(lambda: any("0x4310" in text for _, text in bed.master.warnings))
    assert not bed.master.faults and bed.drive.state == DriveState.OPERATION_ENABLED


def test_statusword_bit_11_when_0x6072_limits_the_torque(sim_bed):
    bed = sim_bed()
    write(bed, 0x6072, abs(bed.scaling.torque_per_mille(abs(bed.hold_torque()) + 3.0)))
    bed.enable()
    bed.command(bed.hold_torque() + 10.0)
    assert bed.wait_for(lambda: bed.output.statusword & 0x800), bed.describe()


def test_disable_operation_option_1_ramps_before_the_power_stage_goes_off(sim_bed):
    """0x605C = 1: disable operation slows the crank down first (before: stored and ignored)."""
    bed = sim_bed(limits=dict(over_speed=10.0))
    write(bed, 0x605C, 1)
    bed.enable()
    bed.command(bed.hold_torque() + 3.0)
    assert bed.wait_for(lambda: bed.drive.crank_velocity > 0.3, timeout=3.0), bed.describe()
    bed.inputs = dataclasses.replace(bed.inputs, torque_allowed=False, inhibit_flags=INHIBIT_SAFETY_NOT_OK,
                                     stop_category=0)          # target Switched on: controlword 0x07
    assert bed.wait_for(lambda: bed.drive._ramp is not None and bed.drive._ramp["purpose"] == "disable")
    assert not bed.drive.brake_engaged                         # the ramp brakes with the power stage
    assert bed.wait_for(lambda: bed.drive.state == DriveState.SWITCHED_ON, timeout=3.0), bed.describe()


def test_bus_error_frames_are_reported_and_bus_off_latches(sim_bed):
    import can
    from swingboard_driver.faults import Fault
    bed = sim_bed()
    bed.enable()
    passive = can.Message(is_error_frame=True, arbitration_id=0x04, data=bytes([0, 0x20, 0, 0, 0, 0, 0, 0]),
                          is_extended_id=False)
    bed.emulator.bus.send(passive)                             # the frame a SocketCAN controller reports
    assert bed.wait_for(lambda: bed.master.bus_state == "error_passive"), bed.master.warnings
    assert not bed.master.faults
    bed.emulator.bus.send(can.Message(is_error_frame=True, arbitration_id=0x40, data=bytes(8), is_extended_id=False))
    assert bed.wait_for(lambda: bed.master.faults.active.get(Fault.BUS_ERROR))
    assert bed.wait_for(lambda: bed.output.commanded_torque == 0.0)


def homing(method, offset=0):
    def edit(drive):
        drive["crank_zero"] = {"method": "homing", "homing_method": method, "home_offset": offset}
        drive["emulation"] = {"position_at_crank_zero": 555555}   # the encoder's own zero is elsewhere
    return edit


def test_homing_on_the_current_position_sets_the_crank_zero(sim_bed):
    """Crank zero by CiA 402 homing at configure (0x6098 = 37): the crank rests at its zero mark and
    the encoder reads 555555 there; after configure the master reads angle 0, then the motion."""
    bed = sim_bed(description=described(DEFAULT, homing(37)))
    assert bed.wait_for(lambda: bed.output is not None and bed.output.has_feedback)
    assert bed.output.crank_angle == pytest.approx(0.0, abs=1e-4)          # 555555 increments = 2.66 rad unhomed
    assert bed.drive.state == DriveState.SWITCH_ON_DISABLED and bed.drive.mode_display == 10
    bed.enable()
    assert bed.wait_for(lambda: abs(bed.output.crank_angle - bed.drive.crank_angle) < 2e-3)


def test_a_homing_method_that_would_move_the_crank_is_refused_naming_0x6098(sim_stack):
    error, _ = sim_stack(described(DEFAULT, homing(1)), described(DEFAULT, homing(1)))
    assert error and "0x6098" in error, error


def test_an_interpolation_period_other_than_the_sync_period_is_refused_naming_0x60C2(sim_stack):
    def period(drive):
        drive["interpolation_period"] = 0.002
    error, _ = sim_stack(described(DEFAULT, period), described(DEFAULT))
    assert error and "0x60C2" in error, error
