"""Drive descriptions (config/drives/*.yaml): loading, validation naming the field, units from the
factor group, PDO layouts as data; and the master's CiA 402 conformance logic (fault reset only
from Fault, halt, EMCY classes) without a bus."""
import copy
import math
import pathlib

import pytest
import yaml

from swingboard_driver.cia402 import (CW_FAULT_RESET, CW_HALT, DriveState, EmcyClass, PowerStateMachine,
                                      ResetOutcome, Target, classify_emcy, drive_transition, statusword_for)
from swingboard_driver.drive_description import DescriptionError, load_description, parse_description
from swingboard_driver.pdo import FrameError
from swingboard_driver.pdo_layout import PdoLayout, layouts
from swingboard_driver.units import DriveScaling, UnitsError, describe_si_unit, scaling_from_factor_group

REPO = pathlib.Path(__file__).resolve().parents[3]
DRIVES = REPO / "config" / "drives"
DEFAULT = DRIVES / "swingboard_emulated.yaml"
VENDOR = DRIVES / "vendor_mrpm.yaml"


def document(path=DEFAULT):
    return yaml.safe_load(path.read_text())


def parse(doc, path=DEFAULT):
    return parse_description(doc, str(path))


def test_the_shipped_default_describes_the_emulated_drive():
    description = load_description(str(DEFAULT))
    assert description.node_id == 2 and description.bitrate == 1_000_000
    assert description.scaling() == DriveScaling(131072, 10.0, 1.27)
    assert [p.number for p in description.enabled_tpdos()] == [1, 2]
    assert {p.number for p in description.tpdo if not p.enabled} == {3, 4}
    assert description.tpdo[0].cob_id == 0x182 and description.rpdo[0].cob_id == 0x202
    assert description.tpdo[0].mapping == ((0x6041, 0, 16, False), (0x6064, 0, 32, True), (0x6077, 0, 16, True))
    assert all(write.required for write in description.sdo if write.index != 0x605E)


def test_the_second_description_has_other_units_and_pdo_layout():
    description = load_description(str(VENDOR))
    scaling = description.scaling()
    assert description.units.source == "factor_group" and description.polarity_value == 0xC0
    assert scaling.torque_sign == -1 and scaling.position_zero == 123456789
    # 1 rad/s at the crank in 0.001 rpm: 60000 / (2 pi)
    assert scaling.velocity_increments(1.0) == pytest.approx(60000.0 / (2 * math.pi))
    assert scaling.crank_angle(123456789 + 10485760) == pytest.approx(2 * math.pi)
    assert description.tpdo[0].cob_id == 0x190
    assert description.rpdo[0].objects == ((0x6071, 0), (0x6040, 0))


@pytest.mark.parametrize("edit, field", [
    (lambda d: d["drive"].pop("node_id"), "drive.node_id"),
    (lambda d: d["drive"].__setitem__("node_id", 200), "drive.node_id"),
    (lambda d: d["drive"].__setitem__("dcf", "missing.eds"), "drive.dcf"),
    (lambda d: d["drive"]["sdo"][4].__setitem__("value", "max_tork"), "drive.sdo[4].value"),
    (lambda d: d["drive"]["sdo"].append({"index": 0x2345, "value": 1}), "drive.sdo[11]"),
    (lambda d: d["drive"]["sdo"][0].__setitem__("requried", True), "drive.sdo[0].requried"),
    (lambda d: d["drive"]["tpdo"][2]["mapping"].pop(0), "drive.tpdo"),          # no velocity actual
    (lambda d: d["drive"]["tpdo"][1]["mapping"].append({"index": 0x6040}), "drive.tpdo.1.mapping"),  # > 64 bits
    (lambda d: d["drive"]["tpdo"][1]["mapping"].__setitem__(0, {"index": 0x6099}), "drive.tpdo.1.mapping[0]"),
    (lambda d: d["drive"]["rpdo"].__setitem__(7, {"enabled": True, "mapping": [{"index": 0x6040}]}), "drive.rpdo.7"),
    (lambda d: d["drive"]["tpdo"][2].__setitem__("cob_id", 0x182), "drive.tpdo"),
    (lambda d: d["drive"]["units"].__setitem__("source", "guess"), "drive.units.source"),
    (lambda d: d["drive"]["units"].__setitem__("gear_ratio", -10), "drive.units.gear_ratio"),
    (lambda d: d["drive"].__setitem__("polarity", "inverted"), "drive.polarity"),
    (lambda d: d["drive"].__setitem__("crank_zero", {"method": "homing"}), "drive.crank_zero.homing_method"),
    (lambda d: d["drive"].__setitem__("required_modes", [12]), "drive.required_modes"),
    (lambda d: d["drive"].__setitem__("colour", "red"), "drive.colour"),
])
def test_an_invalid_description_names_the_field(edit, field):
    doc = copy.deepcopy(document())
    edit(doc)
    with pytest.raises(DescriptionError) as error:
        parse(doc)
    assert f": {field}" in str(error.value) and str(DEFAULT) in str(error.value)


def test_an_optional_write_may_name_an_object_the_eds_lacks():
    doc = document()
    doc["drive"]["sdo"].append({"index": 0x2345, "value": 1, "required": False})
    assert parse(doc).sdo[-1].required is False


FACTOR_GROUP = {(0x608F, 1): 1048576, (0x608F, 2): 1, (0x6091, 1): 10, (0x6091, 2): 1, (0x60A8, 0): 0x00B50000,
                (0x60A9, 0): 0xFDB44700, (0x60AA, 0): 0xFDB40300, (0x6076, 0): 2000}


def test_units_from_the_factor_group():
    scaling = scaling_from_factor_group(lambda i, s: FACTOR_GROUP[(i, s)])
    expected = load_description(str(VENDOR)).scaling()
    assert scaling.increments_per_crank_rad == pytest.approx(expected.increments_per_crank_rad)
    assert scaling.velocity_units_per_crank_rad_s == pytest.approx(expected.velocity_units_per_crank_rad_s)
    assert scaling.acceleration_units_per_crank_rad_s2 == pytest.approx(expected.acceleration_units_per_crank_rad_s2)
    assert scaling.rated_torque == 2.0
    # Velocity in 0.001 rpm is not position units per s: 1 rad/s is 9549.3 units, not 1.67e6.
    assert scaling.velocity_increments(1.0) == pytest.approx(9549.2966, rel=1e-6)
    assert describe_si_unit(0xFDB44700) == "1e-3 rev/min"
    with pytest.raises(UnitsError, match="0x60A9"):
        scaling_from_factor_group(lambda i, s: 0x00FF4700 if i == 0x60A9 else FACTOR_GROUP[(i, s)])


def test_pdo_layouts_pack_what_the_description_maps():
    vendor = load_description(str(VENDOR))
    rpdo, = layouts(vendor.rpdo, "RPDO")
    assert rpdo.pack({(0x6040, 0): 0x0F, (0x6071, 0): -5}) == (-5).to_bytes(2, "little", signed=True) + b"\x0f\x00"
    tpdo1, tpdo2 = layouts(vendor.tpdo, "TPDO")
    frame = tpdo1.pack({(0x6041, 0): 0x1237, (0x6061, 0): 10, (0x603F, 0): 0x8130, (0x6077, 0): -300})
    assert len(frame) == 7 and tpdo1.unpack(frame)[(0x6077, 0)] == -300
    with pytest.raises(FrameError, match="TPDO1"):
        tpdo1.unpack(frame[:-1])
    with pytest.raises(OverflowError):
        PdoLayout("RPDO1", 0x205, ((0x6071, 0, 16, True),)).pack({(0x6071, 0): 40000})


# -- conformance of the master's state machine ---------------------------------------------------
def test_fault_reset_waits_out_fault_reaction_active():
    """CiA 402 transition 15 is from Fault only: a reset sent in Fault reaction active is ignored
    by the drive, so the master waits until the drive reports Fault."""
    psm = PowerStateMachine(reset_pulse_time=0.003, fault_reaction_timeout=1.0)
    psm.request_fault_reset(now=0.0)
    words = [psm.step(DriveState.FAULT_REACTION_ACTIVE, Target.SWITCH_ON_DISABLED, now=0.001 * k)
             for k in range(1, 50)]
    assert not any(word & CW_FAULT_RESET for word in words) and psm.fault_reset_pending
    state, previous, words = DriveState.FAULT, 0, []
    for k in range(50, 60):
        word = psm.step(state, Target.SWITCH_ON_DISABLED, now=0.001 * k)
        words.append(word)
        state, previous = drive_transition(state, word, previous), word
    assert words[:2] == [0x00, CW_FAULT_RESET] and state == DriveState.SWITCH_ON_DISABLED
    assert psm.reset_outcome == ResetOutcome.SENT and not psm.fault_reset_pending


def test_fault_reset_gives_up_after_the_fault_reaction_timeout():
    psm = PowerStateMachine(fault_reaction_timeout=0.2)
    psm.request_fault_reset(now=10.0)
    psm.step(DriveState.FAULT_REACTION_ACTIVE, Target.SWITCH_ON_DISABLED, now=10.1)
    assert psm.fault_reset_pending
    psm.step(DriveState.FAULT_REACTION_ACTIVE, Target.SWITCH_ON_DISABLED, now=10.25)
    assert psm.reset_outcome == ResetOutcome.TIMEOUT and not psm.fault_reset_pending


def test_halt_keeps_the_power_stage_on():
    psm = PowerStateMachine()
    word = psm.step(DriveState.OPERATION_ENABLED, Target.HALT)
    assert word == 0x0F | CW_HALT
    assert drive_transition(DriveState.OPERATION_ENABLED, word, 0x0F) == DriveState.OPERATION_ENABLED
    assert not psm.step(DriveState.SWITCHED_ON, Target.HALT) & CW_HALT     # halt only while enabled


def test_emcy_classes():
    fault = statusword_for(DriveState.FAULT_REACTION_ACTIVE)
    warned = statusword_for(DriveState.OPERATION_ENABLED, warning=True)
    assert classify_emcy(0x0000, 0x00, None) == EmcyClass.RESET
    assert classify_emcy(0x4310, 0x00, None) == EmcyClass.WARNING          # register 0: no error present
    assert classify_emcy(0x4310, 0x09, warned) == EmcyClass.WARNING
    assert classify_emcy(0x2310, 0x03, fault) == EmcyClass.FAULT
    assert classify_emcy(0x2310, 0x03, None) == EmcyClass.UNDECIDED
    assert classify_emcy(0x2310, 0x03, statusword_for(DriveState.OPERATION_ENABLED)) == EmcyClass.UNDECIDED
