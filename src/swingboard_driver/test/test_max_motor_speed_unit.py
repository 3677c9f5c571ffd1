"""Max motor speed 0x6080 in the unit the drive description states (``units.max_motor_speed_unit``):
rpm at the motor shaft (CiA 402) or the drive's velocity unit (that of 0x606C). Before: 0x6080 was
always written in motor rpm and the description had no field for its unit, so a drive whose 0x6080
is in another unit got a wrong speed limit (the vendor-style drive, 0.001 rpm at the crank: 240
units = 0.024 crank rpm instead of 24 crank rpm)."""
import copy
import math
import pathlib

import pytest
import yaml

from swingboard_driver.can_link import LinkSettings, derived_values, drive_objects
from swingboard_driver.drive_description import DescriptionError, load_description, parse_description

DRIVES = pathlib.Path(__file__).resolve().parents[3] / "config" / "drives"
DEFAULT = DRIVES / "swingboard_emulated.yaml"
VENDOR = DRIVES / "vendor_mrpm.yaml"
CRANK_RPM = 24.0                                # LinkSettings.max_crank_speed_rpm: over_speed 2.5 rad/s


def raw_6080(description):
    settings = LinkSettings(max_crank_speed_rpm=CRANK_RPM)
    scaling = description.scaling()
    written = {(index, sub): value for index, sub, value in drive_objects(settings, scaling, 0.0)}
    derived = derived_values(settings, scaling)["max_motor_speed"]
    assert written[(0x6080, 0)] == derived          # the description's sdo entry and the drive-law list agree
    return derived


def test_0x6080_is_written_in_the_unit_each_shipped_description_states():
    default, vendor = load_description(str(DEFAULT)), load_description(str(VENDOR))
    assert default.units.max_motor_speed_unit == "motor_rpm"
    assert raw_6080(default) == round(CRANK_RPM * 10.0)                  # motor rpm through 10:1
    assert vendor.units.max_motor_speed_unit == "velocity"
    assert raw_6080(vendor) == round(CRANK_RPM * 1000.0)                 # 0.001 rpm at the crank shaft
    # Either way the drive reads back the same crank speed limit.
    for description in (default, vendor):
        scaling = description.scaling()
        assert scaling.crank_max_speed(raw_6080(description)) == pytest.approx(CRANK_RPM * 2 * math.pi / 60, rel=1e-3)


@pytest.mark.parametrize("value, said", [(None, "missing"), ("rpm", "'rpm' is not a known unit")])
def test_a_description_without_the_unit_of_0x6080_is_refused_naming_file_and_field(value, said):
    doc = copy.deepcopy(yaml.safe_load(DEFAULT.read_text()))
    if value is None:
        doc["drive"]["units"].pop("max_motor_speed_unit")
    else:
        doc["drive"]["units"]["max_motor_speed_unit"] = value
    with pytest.raises(DescriptionError) as error:
        parse_description(doc, str(DEFAULT))
    text = str(error.value)
    assert text.startswith(f"drive description {DEFAULT}: drive.units.max_motor_speed_unit: {said}"), text
    assert "motor_rpm" in text and "velocity" in text and "0x6080" in text


def test_the_emulated_vendor_drive_limits_the_crank_at_over_speed(sim_bed):
    """The master configures the emulated drive built from the vendor description: the drive's own
    speed limit (0x6080 read in its unit) is the crank's 24 rpm, not a thousandth of it."""
    description = load_description(str(VENDOR))
    bed = sim_bed(description=description, initial_crank_angle=0.3)
    assert bed.emulator.node.sdo[0x6080].raw == round(CRANK_RPM * 1000.0)
    assert bed.drive.max_crank_speed == pytest.approx(CRANK_RPM * 2 * math.pi / 60, rel=1e-3)
