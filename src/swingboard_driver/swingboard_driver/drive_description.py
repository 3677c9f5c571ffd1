"""A drive description file (``config/drives/<name>.yaml``): what the master configures on one
servo drive, as data, in the shape ros2_canopen users know from ``bus.yml``.

The file names the drive's EDS/DCF, its node id and bitrate, the SDO writes at configure (each
required or optional), the PDO maps with their COB-IDs (read back after writing) and the PDOs to
disable, the units (factors, or read from the drive's factor group), the polarity (0x607E), the
crank zero (an offset for an absolute encoder, or a CiA 402 homing method 0x6098 run at
configure), the modes that must be supported (0x6502) and the interpolation period (0x60C2).
:func:`load_description` validates it and raises :class:`DescriptionError` naming the field.
The link (``can_link.py``) applies it; nothing here talks to a bus.

A value in ``sdo`` is an integer, or the name of a value the driver derives from its parameters
(:data:`DERIVED_VALUES`), e.g. ``max_torque`` for 0x6072.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import yaml

from .units import MAX_SPEED_UNITS, DriveScaling

DERIVED_VALUES = {
    "sync_cob_id": "0x1005, the SYNC COB-ID (0x80)",
    "sync_period": "0x1006, cycle_period in us",
    "heartbeat_producer": "0x1017, drive_heartbeat_period in ms",
    "heartbeat_consumer": "0x1016:1, master node id << 16 | master heartbeat x timeout factor in ms",
    "max_torque": "0x6072, max_torque in the drive's torque unit",
    "max_motor_speed": "0x6080, over_speed at the crank in the unit of units.max_motor_speed_unit",
    "quick_stop_deceleration": "0x6085, quick_stop_deceleration in the drive's acceleration unit",
}
TPDO_DEFAULT_BASE = {1: 0x180, 2: 0x280, 3: 0x380, 4: 0x480}
RPDO_DEFAULT_BASE = {1: 0x200, 2: 0x300, 3: 0x400, 4: 0x500}
# Objects the master's cycle needs in the PDOs (what it sends / reads every SYNC).
RPDO_REQUIRED = {(0x6040, 0): "controlword", (0x6071, 0): "target torque"}
TPDO_REQUIRED = {(0x6041, 0): "statusword", (0x6064, 0): "position actual value",
                 (0x6077, 0): "torque actual value", (0x606C, 0): "velocity actual value",
                 (0x603F, 0): "error code", (0x6061, 0): "modes of operation display"}
POLARITIES = {"normal": 0x00, "reversed": 0xC0}       # 0x607E: bit 7 position, bit 6 velocity
UNIT_SOURCES = ("description", "factor_group")
CRANK_ZERO_METHODS = ("offset", "homing")


class DescriptionError(ValueError):
    """An invalid drive description; the message names the file and the field."""


@dataclass(frozen=True)
class SdoWrite:
    """One SDO write at configure.

    Attributes
    ----------
    index, subindex : int
    value : int or str
        The raw value, or a name of :data:`DERIVED_VALUES`.
    required : bool
        True: a drive that lacks the object or refuses the value fails the configure. False: a
        warning, and the configure goes on.
    name : str
        The object's name (from the EDS), for messages.
    """

    index: int
    subindex: int
    value: int | str
    required: bool = True
    name: str = ""

    @property
    def label(self) -> str:
        sub = f":{self.subindex}" if self.subindex else ""
        return f"0x{self.index:04X}{sub}" + (f" ({self.name})" if self.name else "")


@dataclass(frozen=True)
class PdoConfig:
    """One RPDO or TPDO.

    Attributes
    ----------
    number : int
        1-based PDO number (RPDO n = 0x1400+n-1 / 0x1600+n-1, TPDO n = 0x1800+n-1 / 0x1A00+n-1).
    enabled : bool
        False: the PDO is disabled at configure (COB-ID bit 31 set).
    cob_id : int
        The COB-ID (11-bit).
    transmission : int
        Transmission type (1 = every SYNC).
    event_timer : float or None
        s; on an RPDO the drive's deadline (None: the driver's ``rpdo_deadline`` on RPDO1).
    mapping : tuple of (index, subindex, bits, signed)
        The mapped objects in frame order (bits and sign from the EDS).
    """

    number: int
    enabled: bool
    cob_id: int
    transmission: int = 1
    event_timer: float | None = None
    mapping: tuple = ()

    @property
    def objects(self) -> tuple:
        return tuple((index, subindex) for index, subindex, _, _ in self.mapping)


@dataclass(frozen=True)
class UnitsSpec:
    """The drive's units.

    Attributes
    ----------
    source : str
        "description": the factors below; "factor_group": read 0x608F, 0x6091, 0x60A8, 0x60A9,
        0x60AA, 0x6076 at configure (and compare with the expected values given here).
    encoder_increments_per_rev, gear_ratio, rated_torque
        0x608F, 0x6091 (motor revolutions per crank revolution), 0x6076 (N*m at the motor).
    position_units_per_crank_rev, velocity_units_per_crank_rev_s, acceleration_units_per_crank_rev_s2
        Units of 0x6064, 0x606C, 0x6085 per crank revolution (per s, per s^2); None = increments.
    si_units : dict
        Expected 0x60A8/0x60A9/0x60AA values ({index: value}); checked when given.
    max_motor_speed_unit : str
        Unit of max motor speed 0x6080 (required in the file): "motor_rpm" (rpm at the motor
        shaft, CiA 402) or "velocity" (the unit of 0x606C). The factor group does not give it.
    """

    source: str = "description"
    encoder_increments_per_rev: int = 131072
    gear_ratio: float = 10.0
    rated_torque: float = 1.27
    position_units_per_crank_rev: float | None = None
    velocity_units_per_crank_rev_s: float | None = None
    acceleration_units_per_crank_rev_s2: float | None = None
    si_units: dict = field(default_factory=dict)
    max_motor_speed_unit: str = "motor_rpm"


@dataclass(frozen=True)
class CrankZero:
    """Where crank angle 0 is.

    Attributes
    ----------
    method : str
        "offset": ``position_offset`` is the position value (drive units) at crank angle 0 (an
        absolute encoder). "homing": CiA 402 homing method ``homing_method`` (0x6098) with home
        offset ``home_offset`` (0x607C) run at configure; afterwards the drive reports 0 at the
        crank's zero.
    """

    method: str = "offset"
    position_offset: int = 0
    homing_method: int = 0
    home_offset: int = 0
    timeout: float = 2.0


@dataclass(frozen=True)
class DriveDescription:
    """A validated drive description (see the module docstring)."""

    name: str
    path: str
    eds_path: str
    node_id: int
    bitrate: int
    sdo: tuple
    rpdo: tuple
    tpdo: tuple
    units: UnitsSpec
    polarity: str = "normal"
    crank_zero: CrankZero = CrankZero()
    required_modes: tuple = (10,)
    interpolation_period: float | None = None
    emulation: dict = field(default_factory=dict)

    @property
    def polarity_value(self) -> int:
        """The 0x607E value."""
        return POLARITIES[self.polarity]

    def scaling(self) -> DriveScaling:
        """The master's scaling from the described units (factor group: the expected values)."""
        u = self.units
        return DriveScaling(u.encoder_increments_per_rev, u.gear_ratio, u.rated_torque,
                            u.position_units_per_crank_rev, u.velocity_units_per_crank_rev_s,
                            u.acceleration_units_per_crank_rev_s2, self.position_zero,
                            -1 if self.polarity == "reversed" else 1, u.max_motor_speed_unit)

    @property
    def position_zero(self) -> int:
        return self.crank_zero.position_offset if self.crank_zero.method == "offset" else 0

    def enabled_tpdos(self) -> tuple:
        return tuple(p for p in self.tpdo if p.enabled)

    def enabled_rpdos(self) -> tuple:
        return tuple(p for p in self.rpdo if p.enabled)


# -- loading ------------------------------------------------------------------------------------
def load_description(path: str, od=None, node_id: int | None = None, eds_path: str | None = None) -> DriveDescription:
    """Load and validate a drive description.

    Parameters
    ----------
    path : str
        The YAML file.
    od : canopen.ObjectDictionary, optional
        The drive's object dictionary; default: imported from the file's ``dcf``.
    node_id, eds_path : optional
        Override the file's ``node_id`` / ``dcf`` (automatic COB-IDs follow the node id).

    Returns
    -------
    DriveDescription

    Raises
    ------
    DescriptionError
        Naming the file and the field that is wrong.
    """
    try:
        with open(path, encoding="utf-8") as stream:
            document = yaml.safe_load(stream)
    except OSError as error:
        raise DescriptionError(f"drive description {path}: cannot read: {error}") from error
    except yaml.YAMLError as error:
        raise DescriptionError(f"drive description {path}: not valid YAML: {error}") from error
    if isinstance(document, dict) and isinstance(document.get("drive"), dict):
        document = {**document, "drive": {**document["drive"]}}
        if node_id is not None:
            document["drive"]["node_id"] = node_id
        if eds_path:
            document["drive"]["dcf"] = os.path.abspath(eds_path)
    return parse_description(document, path, od)


def parse_description(document, path: str = "<description>", od=None) -> DriveDescription:
    """Validate a parsed description (see :func:`load_description`)."""
    reader = _Reader(path)
    if not isinstance(document, dict) or not isinstance(document.get("drive"), dict):
        reader.fail("drive", "the file must hold a mapping 'drive:'")
    d = document["drive"]
    reader.known(d, "drive", ("name", "dcf", "node_id", "bitrate", "sdo", "rpdo", "tpdo", "units", "polarity",
                              "crank_zero", "required_modes", "interpolation_period", "emulation"))
    dcf = reader.string(d, "drive.dcf")
    eds_path = dcf if os.path.isabs(dcf) else os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), dcf))
    if od is None:
        if not os.path.isfile(eds_path):
            reader.fail("drive.dcf", f"no such file {eds_path}")
        import canopen
        try:
            od = canopen.import_od(eds_path)
        except Exception as error:  # canopen raises several types on a broken EDS
            reader.fail("drive.dcf", f"cannot import {eds_path}: {error}")
    node_id = reader.integer(d, "drive.node_id", 1, 127)
    bitrate = reader.integer(d, "drive.bitrate", 10_000, 1_000_000)
    sdo = tuple(_sdo(reader, entry, f"drive.sdo[{i}]", od) for i, entry in enumerate(reader.list(d, "drive.sdo")))
    rpdo = _pdos(reader, d, "rpdo", node_id, od)
    tpdo = _pdos(reader, d, "tpdo", node_id, od)
    _require_mapped(reader, rpdo, "drive.rpdo", RPDO_REQUIRED)
    _require_mapped(reader, tpdo, "drive.tpdo", TPDO_REQUIRED)
    units = _units(reader, d.get("units"), od)
    polarity = d.get("polarity", "normal")
    if polarity not in POLARITIES:
        reader.fail("drive.polarity", f"{polarity!r} is not one of {', '.join(POLARITIES)}")
    if polarity != "normal":
        _need_object(reader, od, 0x607E, 0, "drive.polarity")
    crank_zero = _crank_zero(reader, d.get("crank_zero", {}), od)
    modes = d.get("required_modes", [10])
    if not isinstance(modes, list) or not modes or not all(isinstance(m, int) and 1 <= m <= 10 for m in modes):
        reader.fail("drive.required_modes", f"must be a list of modes of operation 1..10, got {modes!r}")
    if modes:
        _need_object(reader, od, 0x6502, 0, "drive.required_modes")
    period = d.get("interpolation_period")
    if period is not None:
        if isinstance(period, bool) or not isinstance(period, (int, float)) or not period > 0:
            reader.fail("drive.interpolation_period", f"must be a period in s > 0 or null, got {period!r}")
        _need_object(reader, od, 0x60C2, 1, "drive.interpolation_period")
    emulation = d.get("emulation", {})
    if not isinstance(emulation, dict):
        reader.fail("drive.emulation", "must be a mapping")
    return DriveDescription(name=reader.string(d, "drive.name"), path=os.path.abspath(path), eds_path=eds_path,
                            node_id=node_id, bitrate=bitrate, sdo=sdo, rpdo=rpdo, tpdo=tpdo, units=units,
                            polarity=polarity, crank_zero=crank_zero, required_modes=tuple(modes),
                            interpolation_period=None if period is None else float(period), emulation=emulation)


class _Reader:
    def __init__(self, path):
        self.path = path

    def fail(self, where: str, text: str):
        raise DescriptionError(f"drive description {self.path}: {where}: {text}")

    def known(self, mapping: dict, where: str, names):
        unknown = sorted(set(mapping) - set(names))
        if unknown:
            self.fail(f"{where}.{unknown[0]}", f"unknown field (known: {', '.join(names)})")

    def string(self, mapping, where):
        value = mapping.get(where.rsplit(".", 1)[-1])
        if not isinstance(value, str) or not value:
            self.fail(where, f"must be a non-empty string, got {value!r}")
        return value

    def integer(self, mapping, where, low, high, default=None):
        value = mapping.get(where.rsplit(".", 1)[-1], default)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            self.fail(where, f"must be an integer in {low}..{high}, got {value!r}")
        return value

    def number(self, mapping, where, default=None, optional=False):
        value = mapping.get(where.rsplit(".", 1)[-1], default)
        if value is None and optional:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            self.fail(where, f"must be a number > 0, got {value!r}")
        return value

    def list(self, mapping, where):
        value = mapping.get(where.rsplit(".", 1)[-1], [])
        if not isinstance(value, list):
            self.fail(where, f"must be a list, got {type(value).__name__}")
        return value


def _od_variable(od, index, subindex):
    try:
        entry = od[index]
    except KeyError:
        return None
    if hasattr(entry, "subindices") or hasattr(entry, "names"):
        try:
            return entry[subindex]
        except KeyError:
            return None
    return entry if subindex == 0 else None


def _need_object(reader, od, index, subindex, where):
    variable = _od_variable(od, index, subindex)
    if variable is None:
        reader.fail(where, f"object 0x{index:04X}:{subindex} is not in the drive's EDS")
    return variable


def _sdo(reader, entry, where, od) -> SdoWrite:
    if not isinstance(entry, dict):
        reader.fail(where, "must be a mapping {index, sub_index, value, required}")
    reader.known(entry, where, ("index", "sub_index", "value", "required"))
    index = reader.integer(entry, f"{where}.index", 0x1000, 0xFFFF)
    subindex = reader.integer(entry, f"{where}.sub_index", 0, 255, default=0)
    value = entry.get("value")
    if isinstance(value, str):
        if value not in DERIVED_VALUES:
            reader.fail(f"{where}.value", f"{value!r} is neither an integer nor one of {', '.join(DERIVED_VALUES)}")
    elif isinstance(value, bool) or not isinstance(value, int):
        reader.fail(f"{where}.value", f"must be an integer or a derived value name, got {value!r}")
    required = entry.get("required", True)
    if not isinstance(required, bool):
        reader.fail(f"{where}.required", f"must be true or false, got {required!r}")
    variable = _od_variable(od, index, subindex)
    if variable is None and required:
        reader.fail(where, f"object 0x{index:04X}:{subindex} is not in the drive's EDS")
    return SdoWrite(index, subindex, value, required, variable.name if variable is not None else "")


def _pdos(reader, d, kind, node_id, od) -> tuple:
    section = d.get(kind, {})
    if not isinstance(section, dict):
        reader.fail(f"drive.{kind}", "must be a mapping {number: {enabled, cob_id, transmission, mapping}}")
    bases = TPDO_DEFAULT_BASE if kind == "tpdo" else RPDO_DEFAULT_BASE
    comm_base, map_base = (0x1800, 0x1A00) if kind == "tpdo" else (0x1400, 0x1600)
    result = []
    for number, entry in sorted(section.items(), key=lambda item: str(item[0])):
        where = f"drive.{kind}.{number}"
        if isinstance(number, bool) or not isinstance(number, int) or not 1 <= number <= 512:
            reader.fail(where, "the PDO number must be an integer 1..512")
        if not isinstance(entry, dict):
            reader.fail(where, "must be a mapping {enabled, cob_id, transmission, event_timer, mapping}")
        reader.known(entry, where, ("enabled", "cob_id", "transmission", "event_timer", "mapping"))
        enabled = entry.get("enabled", True)
        if not isinstance(enabled, bool):
            reader.fail(f"{where}.enabled", f"must be true or false, got {enabled!r}")
        if _od_variable(od, comm_base + number - 1, 1) is None:
            reader.fail(where, f"the drive's EDS has no 0x{comm_base + number - 1:04X} (the PDO's communication record)")
        cob = entry.get("cob_id", "auto")
        if cob == "auto":
            if number not in bases:
                reader.fail(f"{where}.cob_id", "'auto' only for PDOs 1-4 (CiA 301 default COB-IDs); give the COB-ID")
            cob = bases[number] + node_id
        elif isinstance(cob, bool) or not isinstance(cob, int) or not 0x181 <= cob <= 0x57F:
            reader.fail(f"{where}.cob_id", f"must be 'auto' or a PDO COB-ID 0x181..0x57F, got {cob!r}")
        transmission = reader.integer(entry, f"{where}.transmission", 0, 255, default=1)
        timer = entry.get("event_timer")
        if timer is not None:
            timer = reader.number(entry, f"{where}.event_timer")
        mapping = []
        raw_mapping = entry.get("mapping", [])
        if enabled:
            if not isinstance(raw_mapping, list) or not raw_mapping:
                reader.fail(f"{where}.mapping", "an enabled PDO needs a non-empty list of {index, sub_index}")
            if _od_variable(od, map_base + number - 1, 0) is None:
                reader.fail(where, f"the drive's EDS has no 0x{map_base + number - 1:04X} (the PDO's mapping)")
            for i, item in enumerate(raw_mapping):
                item_where = f"{where}.mapping[{i}]"
                if not isinstance(item, dict):
                    reader.fail(item_where, "must be a mapping {index, sub_index}")
                reader.known(item, item_where, ("index", "sub_index"))
                index = reader.integer(item, f"{item_where}.index", 0x1000, 0xFFFF)
                subindex = reader.integer(item, f"{item_where}.sub_index", 0, 255, default=0)
                variable = _need_object(reader, od, index, subindex, item_where)
                if not getattr(variable, "pdo_mappable", True):
                    reader.fail(item_where, f"0x{index:04X}:{subindex} ({variable.name}) is not PDO-mappable in the EDS")
                mapping.append((index, subindex, len(variable), variable.data_type in _SIGNED_TYPES))
            bits = sum(entry[2] for entry in mapping)
            if bits > 64:
                reader.fail(f"{where}.mapping", f"{bits} bits do not fit in one CAN frame (64)")
        result.append(PdoConfig(number, enabled, cob, transmission, timer, tuple(mapping)))
    cobs = [p.cob_id for p in result if p.enabled]
    if len(cobs) != len(set(cobs)):
        reader.fail(f"drive.{kind}", "two enabled PDOs share a COB-ID")
    return tuple(result)


_SIGNED_TYPES = (0x02, 0x03, 0x04, 0x10, 0x15)     # INTEGER8/16/32/24/64


def _require_mapped(reader, pdos, where, required):
    mapped = {obj for p in pdos if p.enabled for obj in p.objects}
    for (index, subindex), name in required.items():
        if (index, subindex) not in mapped:
            reader.fail(where, f"0x{index:04X} ({name}) must be mapped in an enabled PDO: the master's cycle needs it")


def _units(reader, section, od) -> UnitsSpec:
    if not isinstance(section, dict):
        reader.fail("drive.units", "must be a mapping")
    names = ("source", "encoder_increments_per_rev", "gear_ratio", "rated_torque", "position_units_per_crank_rev",
             "velocity_units_per_crank_rev_s", "acceleration_units_per_crank_rev_s2", "si_units",
             "max_motor_speed_unit")
    reader.known(section, "drive.units", names)
    speed_unit = section.get("max_motor_speed_unit")
    if speed_unit not in MAX_SPEED_UNITS:
        said = "missing" if speed_unit is None else f"{speed_unit!r} is not a known unit"
        reader.fail("drive.units.max_motor_speed_unit",
                    f"{said}: state the unit of 0x6080 (max motor speed), drives differ: "
                    + "; ".join(f"{name} = {meaning}" for name, meaning in MAX_SPEED_UNITS.items()))
    source = section.get("source", "description")
    if source not in UNIT_SOURCES:
        reader.fail("drive.units.source", f"{source!r} is not one of {', '.join(UNIT_SOURCES)}")
    si_units = section.get("si_units", {})
    if not isinstance(si_units, dict):
        reader.fail("drive.units.si_units", "must be a mapping {0x60A8: value, ...}")
    for index, value in si_units.items():
        if index not in (0x60A8, 0x60A9, 0x60AA):
            reader.fail("drive.units.si_units", f"0x{index:X} is not 0x60A8, 0x60A9 or 0x60AA")
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 0xFFFFFFFF:
            reader.fail(f"drive.units.si_units.0x{index:04X}", f"must be a UINT32, got {value!r}")
    if source == "factor_group":
        for index, subindex in ((0x608F, 1), (0x6091, 1), (0x60A8, 0), (0x60A9, 0), (0x60AA, 0), (0x6076, 0)):
            _need_object(reader, od, index, subindex, "drive.units.source")
    increments = reader.integer(section, "drive.units.encoder_increments_per_rev", 1, 2 ** 32, default=131072)
    spec = UnitsSpec(source, increments, reader.number(section, "drive.units.gear_ratio", 10.0),
                     reader.number(section, "drive.units.rated_torque", 1.27),
                     reader.number(section, "drive.units.position_units_per_crank_rev", optional=True),
                     reader.number(section, "drive.units.velocity_units_per_crank_rev_s", optional=True),
                     reader.number(section, "drive.units.acceleration_units_per_crank_rev_s2", optional=True),
                     dict(si_units), speed_unit)
    return spec


def _crank_zero(reader, section, od) -> CrankZero:
    if not isinstance(section, dict):
        reader.fail("drive.crank_zero", "must be a mapping {method, ...}")
    reader.known(section, "drive.crank_zero", ("method", "position_offset", "homing_method", "home_offset", "timeout"))
    method = section.get("method", "offset")
    if method not in CRANK_ZERO_METHODS:
        reader.fail("drive.crank_zero.method", f"{method!r} is not one of {', '.join(CRANK_ZERO_METHODS)}")
    if method == "offset":
        offset = reader.integer(section, "drive.crank_zero.position_offset", -2 ** 31, 2 ** 31 - 1, default=0)
        return CrankZero("offset", position_offset=offset)
    homing = reader.integer(section, "drive.crank_zero.homing_method", -128, 127)
    for index in (0x6098, 0x607C):
        _need_object(reader, od, index, 0, "drive.crank_zero")
    home_offset = reader.integer(section, "drive.crank_zero.home_offset", -2 ** 31, 2 ** 31 - 1, default=0)
    timeout = reader.number(section, "drive.crank_zero.timeout", 2.0)
    return CrankZero("homing", homing_method=homing, home_offset=home_offset, timeout=float(timeout))


DEFAULT_DESCRIPTION = "swingboard_emulated.yaml"


def resolve_description(name: str) -> str:
    """Path of a description parameter value: a path as given, or a bare file name in the shipped
    descriptions' directory ("" = the default)."""
    name = name or DEFAULT_DESCRIPTION
    if os.sep in name or os.path.isfile(name):
        return name
    return os.path.join(installed_descriptions_dir(), name)


def installed_descriptions_dir() -> str:
    """Where the shipped descriptions are: the installed share/swingboard_driver/drives, else the repo's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        share = os.path.join(get_package_share_directory("swingboard_driver"), "drives")
        if os.path.isdir(share):
            return share
    except Exception:  # not installed as an ament package (tests from the source tree)
        pass
    return os.path.normpath(os.path.join(os.path.dirname(__file__), "..", "..", "..", "config", "drives"))
