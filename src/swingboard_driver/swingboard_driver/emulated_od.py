"""The emulated drive's object dictionary rules, apart from the CAN plumbing of ``emulator.py``:
which values it accepts (an unsupported 0x6060 or option code is refused with an SDO abort, as a
real drive refuses it), the PDO layouts it reads from its own mapping objects at NMT start, and
the unit system it is built with from a drive description (its factor group, polarity, encoder
zero).

Nothing here has a clock or a bus; the emulator calls it from its SDO and NMT callbacks.
"""
from __future__ import annotations

from dataclasses import dataclass

from canopen.sdo.exceptions import SdoAbortedError

from .drive_description import DriveDescription
from .pdo_layout import PdoLayout
from .units import DriveScaling

ABORT_VALUE_RANGE = 0x06090030         # value range of parameter exceeded
ABORT_OBJECT_MISSING = 0x06020000      # object does not exist in the object dictionary
PDO_NOT_VALID = 0x80000000
# Option codes the emulated drive implements (CiA 402): quick stop 0x605A, shutdown 0x605B,
# disable operation 0x605C, halt 0x605D, fault reaction 0x605E.
SUPPORTED_OPTIONS = {0x605A: {0, 1, 2, 5, 6}, 0x605B: {0, 1}, 0x605C: {0, 1}, 0x605D: {1, 2}, 0x605E: {0, 1, 2}}
_SIGNED = (0x02, 0x03, 0x04, 0x10, 0x15)


def check_write(index: int, subindex: int, value: int, supported_modes: int):
    """Refuse (SdoAbortedError 0x06090030) a value the drive does not implement.

    Parameters
    ----------
    supported_modes : int
        0x6502 of the drive (bit n-1 set = mode n supported).
    """
    if index == 0x6060 and value != 0 and not (1 <= value <= 32 and supported_modes >> (value - 1) & 1):
        raise SdoAbortedError(ABORT_VALUE_RANGE)
    if index in SUPPORTED_OPTIONS and value not in SUPPORTED_OPTIONS[index]:
        raise SdoAbortedError(ABORT_VALUE_RANGE)
    if index == 0x607E and value & ~0xC0:
        raise SdoAbortedError(ABORT_VALUE_RANGE)          # only position (7) and velocity (6) polarity


def read_layouts(sdo, od, kind: str, node_id: int) -> tuple:
    """The enabled PDOs as the drive's own mapping objects say (``kind`` "RPDO" or "TPDO").

    Parameters
    ----------
    sdo : callable
        ``sdo(index, subindex) -> int``, the drive's current object value.
    od : canopen.ObjectDictionary
        For the bit length and sign of each mapped object.

    Returns
    -------
    tuple of PdoLayout
        With ``name`` "RPDOn"/"TPDOn". Raises ValueError for a mapping of an object the drive
        lacks (the caller faults with EMCY 0x8210, like a real drive refuses to go operational).
    """
    comm_base, map_base = (0x1400, 0x1600) if kind == "RPDO" else (0x1800, 0x1A00)
    result = []
    for number in range(1, 513):
        if comm_base + number - 1 not in od:
            if number > 4:
                break
            continue
        cob = sdo(comm_base + number - 1, 1)
        if cob & PDO_NOT_VALID:
            continue
        entries = []
        for sub in range(1, sdo(map_base + number - 1, 0) + 1):
            entry = sdo(map_base + number - 1, sub)
            index, subindex, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
            try:
                variable = od[index] if subindex == 0 and not hasattr(od[index], "subindices") else od[index][subindex]
            except KeyError as error:
                raise ValueError(f"{kind}{number} maps 0x{index:04X}:{subindex}, which the drive lacks") from error
            if len(variable) != bits:
                raise ValueError(f"{kind}{number} maps 0x{index:04X}:{subindex} with {bits} bits, "
                                 f"the object has {len(variable)}")
            entries.append((index, subindex, bits, variable.data_type in _SIGNED))
        result.append(PdoLayout(f"{kind}{number}", cob & 0x7FF, tuple(entries)))
    return tuple(result)


@dataclass(frozen=True)
class EmulatedUnits:
    """How the emulated drive is built for a description (sim_can).

    Attributes
    ----------
    scaling : DriveScaling
        Its unit system as it reports it with the described polarity and zero (what a master
        configured from the same description expects).
    objects : dict
        {(index, subindex): value} of its factor group (0x608F, 0x6091, 0x6076, 0x60A8, 0x60A9,
        0x60AA): the values it answers at configure.
    motor_reversed : bool
        The motor turns the crank clockwise for positive motor rotation: without 0x607E = 0xC0
        it reports position and velocity with the crank's opposite sign.
    """

    scaling: DriveScaling
    objects: dict
    motor_reversed: bool = False


def emulated_units(description: DriveDescription | None, fallback: DriveScaling) -> EmulatedUnits:
    """The emulated drive's units for ``description`` (None: ``fallback``, the EDS defaults)."""
    if description is None:
        return EmulatedUnits(fallback, {})
    u, emulation = description.units, description.emulation
    reversed_motor = bool(emulation.get("motor_reversed", False))
    zero = int(emulation.get("position_at_crank_zero", description.position_zero))
    scaling = DriveScaling(u.encoder_increments_per_rev, u.gear_ratio, u.rated_torque, u.position_units_per_crank_rev,
                           u.velocity_units_per_crank_rev_s, u.acceleration_units_per_crank_rev_s2, zero,
                           -1 if reversed_motor else 1, u.max_motor_speed_unit)
    objects = {(0x608F, 1): u.encoder_increments_per_rev, (0x608F, 2): 1,
               (0x6091, 1): round(u.gear_ratio * 1000), (0x6091, 2): 1000,
               (0x6076, 0): round(u.rated_torque * 1000)}
    if round(u.gear_ratio) == u.gear_ratio:
        objects[(0x6091, 1)], objects[(0x6091, 2)] = int(u.gear_ratio), 1
    for index, value in u.si_units.items():
        objects[(index, 0)] = value
    overrides = emulation.get("objects", {})
    for key, value in overrides.items():                   # tests: a drive that reports other values
        index, _, sub = str(key).partition(":")
        objects[(int(index, 0), int(sub or "0", 0))] = value
    return EmulatedUnits(scaling, objects, reversed_motor)
