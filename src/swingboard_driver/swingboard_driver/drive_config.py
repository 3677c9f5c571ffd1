"""Configuring a drive from its description over SDO (before NMT start; never from the cycle).

The steps, each ending in one :class:`ConfigureError` that names the object when the drive does
not match:
1. :func:`check_modes`: 0x6502 supports every required mode.
2. :func:`read_units`: the units the drive reports (0x608F, 0x6091, 0x6076, and with
   ``source: factor_group`` 0x60A8/0x60A9/0x60AA) equal the description's.
3. :func:`write_objects`: the SDO writes in order, each read back; a required object missing or a
   write refused fails, an optional one is a warning (returned).
4. :func:`configure_pdos`: the PDO maps and COB-IDs written with canopen's ``PdoMap.save()`` and
   read back; the PDOs to disable get bit 31 of their COB-ID.

They take a canopen ``RemoteNode`` and raise before NMT start, so a drive that fails them never
leaves pre-operational and is never enabled.
"""
from __future__ import annotations

import math
import time

from canopen.objectdictionary import ODVariable
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

from .cia402 import DriveState, state_from_statusword
from .drive_description import DERIVED_VALUES, DriveDescription
from .units import DriveScaling, UnitsError, describe_si_unit, scaling_from_factor_group

ABORT_LACKS = {0x06020000: "object does not exist", 0x06090011: "sub-index does not exist"}
MODE_NAMES = {1: "profile position", 3: "profile velocity", 4: "profile torque", 6: "homing",
              7: "interpolated position", 8: "cyclic synchronous position",
              9: "cyclic synchronous velocity", 10: "cyclic synchronous torque"}
PDO_NOT_VALID = 0x80000000


class ConfigureError(RuntimeError):
    """The drive does not match its description (the message names the object)."""


def _label(index: int, subindex: int = 0, name: str = "") -> str:
    return f"0x{index:04X}" + (f":{subindex}" if subindex else "") + (f" ({name})" if name else "")


def _variable(node, index, subindex):
    entry = node.sdo[index]
    if isinstance(entry.od, ODVariable):                 # (hasattr(entry, "raw") would upload it)
        return entry
    return entry[subindex]


def read(node, index: int, subindex: int = 0, name: str = "") -> int:
    """SDO upload of one object; ConfigureError naming it when the drive lacks it or does not answer."""
    try:
        return _variable(node, index, subindex).raw
    except KeyError as error:
        raise ConfigureError(f"{_label(index, subindex, name)} is not in the drive's EDS") from error
    except SdoAbortedError as error:
        reason = ABORT_LACKS.get(error.code)
        what = "lacks" if reason else "refused to read"
        raise ConfigureError(f"drive {node.id} {what} {_label(index, subindex, name)}: SDO abort "
                             f"0x{error.code:08X} ({reason or error})") from error
    except SdoCommunicationError as error:
        raise ConfigureError(f"drive {node.id} did not answer reading {_label(index, subindex, name)}: {error}") from error


def check_modes(node, description: DriveDescription, modes=()):
    """0x6502 supported drive modes: bit n-1 for mode n; every required mode (the description's
    and ``modes``, the one the driver runs) must be there."""
    supported = read(node, 0x6502, 0, "supported drive modes")
    wanted = list(dict.fromkeys(list(description.required_modes) + list(modes)))
    missing = [mode for mode in wanted if not supported >> (mode - 1) & 1]
    if missing:
        names = ", ".join(f"{mode} ({MODE_NAMES.get(mode, 'mode')})" for mode in missing)
        raise ConfigureError(f"drive {node.id}: 0x6502 (supported drive modes) = 0x{supported:08X} lacks "
                             f"required mode {names}")


# What the RPDOs must carry in each cyclic mode (the command of that mode).
MODE_RPDO_OBJECTS = {8: ((0x607A, 0, "target position"),), 9: ((0x60B1, 0, "velocity offset"),),
                     10: ((0x6071, 0, "target torque"),)}


def check_mode_mapping(description: DriveDescription, mode: int):
    """The description's RPDOs map the command of ``mode`` (ConfigureError naming the object)."""
    mapped = {obj for p in description.enabled_rpdos() for obj in p.objects}
    for index, subindex, name in MODE_RPDO_OBJECTS.get(mode, ()):
        if (index, subindex) not in mapped:
            raise ConfigureError(f"mode {mode} ({MODE_NAMES.get(mode, 'mode')}) needs 0x{index:04X} ({name}) in an "
                                 f"RPDO, and the description maps none (drive.rpdo)")


def read_units(node, description: DriveDescription) -> DriveScaling:
    """The drive's units, checked against the description; returns the scaling the master uses."""
    u = description.units
    expected = description.scaling()

    def reader(index, subindex):
        return read(node, index, subindex, _UNIT_NAMES.get(index, ""))

    checks = [((0x608F, 1), (0x608F, 2), u.encoder_increments_per_rev, "encoder increments per motor revolution"),
              ((0x6091, 1), (0x6091, 2), u.gear_ratio, "motor revolutions per crank revolution")]
    for (index, sub_a), (_, sub_b), want, meaning in checks:
        value = reader(index, sub_a) / reader(index, sub_b)
        if not math.isclose(value, want, rel_tol=1e-9):
            raise ConfigureError(f"drive {node.id}: {_label(index, 0, _UNIT_NAMES[index])} reports {value:g} "
                                 f"{meaning}; the description says {want:g}")
    rated = reader(0x6076, 0) / 1000.0
    if not math.isclose(rated, u.rated_torque, rel_tol=1e-9):
        raise ConfigureError(f"drive {node.id}: 0x6076 (motor rated torque) reports {rated:g} N*m; the description "
                             f"says {u.rated_torque:g} N*m")
    if u.source != "factor_group":
        return expected
    for index, want in u.si_units.items():
        value = reader(index, 0)
        if value != want:
            raise ConfigureError(f"drive {node.id}: {_label(index, 0, _UNIT_NAMES[index])} reports 0x{value:08X} "
                                 f"({describe_si_unit(value)}); the description says 0x{want:08X} "
                                 f"({describe_si_unit(want)})")
    try:
        measured = scaling_from_factor_group(reader, expected.position_zero, expected.torque_sign,
                                             expected.max_speed_unit)
    except UnitsError as error:
        raise ConfigureError(f"drive {node.id}: {error}") from error
    for name, index, got, want in (
            ("position", 0x60A8, measured.increments_per_crank_rad, expected.increments_per_crank_rad),
            ("velocity", 0x60A9, measured.velocity_units_per_crank_rad_s, expected.velocity_units_per_crank_rad_s),
            ("acceleration", 0x60AA, measured.acceleration_units_per_crank_rad_s2,
             expected.acceleration_units_per_crank_rad_s2)):
        if not math.isclose(got, want, rel_tol=1e-6):
            raise ConfigureError(f"drive {node.id}: its {name} unit ({_label(index, 0, _UNIT_NAMES[index])}) is "
                                 f"{got * 2 * math.pi:g} units per crank revolution; the description says "
                                 f"{want * 2 * math.pi:g}")
    return measured


_UNIT_NAMES = {0x608F: "position encoder resolution", 0x6091: "gear ratio", 0x6076: "motor rated torque",
               0x60A8: "SI unit position", 0x60A9: "SI unit velocity", 0x60AA: "SI unit acceleration"}


def write_objects(node, description: DriveDescription, derived: dict, extra=()) -> list[str]:
    """The description's SDO writes (then ``extra``: (index, subindex, value, required, name)), each
    read back. Returns the warnings of optional writes that failed.

    Parameters
    ----------
    derived : dict
        Values of :data:`DERIVED_VALUES` names (raw, in the drive's units).
    """
    warnings = []
    writes = [(w.index, w.subindex, w.value, w.required, w.name) for w in description.sdo] + list(extra)
    for index, subindex, value, required, name in writes:
        if isinstance(value, str):
            if value not in derived:
                raise ConfigureError(f"{_label(index, subindex, name)}: derived value {value!r} "
                                     f"({DERIVED_VALUES.get(value, '?')}) not available")
            value = derived[value]
        problem = _write_checked(node, index, subindex, int(value), name)
        if problem is None:
            continue
        if required:
            raise ConfigureError(problem)
        warnings.append(problem + " (optional: configure goes on)")
    return warnings


def _write_checked(node, index, subindex, value, name) -> str | None:
    label = _label(index, subindex, name)
    try:
        variable = _variable(node, index, subindex)
    except KeyError:
        return f"{label} is not in the drive's EDS"
    try:
        variable.raw = value
        back = variable.raw
    except SdoAbortedError as error:
        reason = ABORT_LACKS.get(error.code)
        if reason:
            return f"drive {node.id} lacks {label}: SDO abort 0x{error.code:08X} ({reason})"
        return f"drive {node.id} refused {label} = {value}: SDO abort 0x{error.code:08X} ({error})"
    except SdoCommunicationError as error:
        return f"drive {node.id} did not answer writing {label} = {value}: {error}"
    except (ValueError, OverflowError, TypeError) as error:
        return f"{label} = {value} does not fit the object: {error}"
    if back != value:
        return f"drive {node.id} accepted {label} = {value} but reads back {back}"
    return None


def configure_pdos(node, network, description: DriveDescription, rpdo_deadline: float):
    """Write the PDO maps, COB-IDs, transmission types (RPDO1's event timer = ``rpdo_deadline`` s
    unless described) and disable the others; read everything back."""
    for maps, configs in ((node.rpdo, description.rpdo), (node.tpdo, description.tpdo)):
        kind = "RPDO" if maps is node.rpdo else "TPDO"
        for config in configs:
            pdo_map = maps[config.number]
            label = f"{kind}{config.number} (0x{pdo_map.com_record.od.index:04X}/0x{pdo_map.map_array.od.index:04X})"
            try:
                if not config.enabled:
                    cob = pdo_map.com_record[1].raw
                    pdo_map.com_record[1].raw = cob | PDO_NOT_VALID
                    if not pdo_map.com_record[1].raw & PDO_NOT_VALID:
                        raise ConfigureError(f"drive {node.id}: {label} stays enabled after disabling it")
                    continue
                pdo_map.read()
                pdo_map.clear()
                for index, subindex, _, _ in config.mapping:
                    pdo_map.add_variable(index, subindex)
                pdo_map.cob_id = config.cob_id
                pdo_map.trans_type = config.transmission
                timer = config.event_timer
                if timer is None and kind == "RPDO" and config.number == 1:
                    timer = rpdo_deadline
                pdo_map.event_timer = round(timer * 1000) if timer else 0
                pdo_map.enabled = True
                pdo_map.save()
                pdo_map.read()
            except SdoAbortedError as error:
                raise ConfigureError(f"drive {node.id} refused the {label} configuration: SDO abort "
                                     f"0x{error.code:08X} ({error})") from error
            mapped = tuple((var.index, var.subindex) for var in pdo_map.map)
            if mapped != config.objects or pdo_map.cob_id != config.cob_id or not pdo_map.enabled:
                raise ConfigureError(f"drive {node.id}: {label} reads back COB-ID 0x{pdo_map.cob_id:X} "
                                     f"{'enabled' if pdo_map.enabled else 'disabled'} mapping "
                                     f"{[f'0x{i:04X}:{s}' for i, s in mapped]}; the description says COB-ID "
                                     f"0x{config.cob_id:X} mapping {[f'0x{i:04X}:{s}' for i, s in config.objects]}")
    # Decoding is ours (length-checked, by the description's layout): drop canopen's own PDO subscriptions.
    for maps in (node.rpdo, node.tpdo):
        for pdo_map in maps.map.values():
            if pdo_map.cob_id in network.subscribers and pdo_map.on_message in network.subscribers[pdo_map.cob_id]:
                network.unsubscribe(pdo_map.cob_id, pdo_map.on_message)


def write_polarity(node, description: DriveDescription) -> list[str]:
    """0x607E: written (and read back) when the description reverses the motor; a drive without it
    then fails the configure. Normal polarity writes 0 only if the drive has the object."""
    value = description.polarity_value
    problem = _write_checked(node, 0x607E, 0, value, "polarity")
    if problem is None:
        return []
    if value:
        raise ConfigureError(problem)
    return [problem + " (normal polarity: configure goes on)"] if "lacks" not in problem and "EDS" not in problem else []


HOMING_MODE = 6
HOMING_ON_CURRENT_POSITION = (35, 37)
SW_HOMING_ATTAINED, SW_HOMING_ERROR, SW_TARGET_REACHED = 1 << 12, 1 << 13, 1 << 10


def run_homing(node, description: DriveDescription, poll: float = 0.005):
    """CiA 402 homing at configure (``crank_zero.method: homing``), by SDO before NMT start:
    0x6098 and 0x607C written, 0x6060 = 6, the power stage walked to Operation enabled by
    controlword, bit 4 raised, then waited for homing attained (statusword bits 12 and 10) within
    ``crank_zero.timeout`` s; the drive is disabled again afterwards, also on failure. Only the
    methods on the current position (35, 37) are run: they do not move the crank.

    Raises
    ------
    ConfigureError
        Naming 0x6098 (method not run, homing error, timeout) or the refused object.
    """
    zero = description.crank_zero
    if zero.homing_method not in HOMING_ON_CURRENT_POSITION:
        raise ConfigureError(f"0x6098 (homing method) = {zero.homing_method}: this driver runs only the homing "
                             f"methods on the current position {HOMING_ON_CURRENT_POSITION} (no motion at configure)")
    for index, value, name in ((0x6098, zero.homing_method, "homing method"), (0x607C, zero.home_offset, "home offset"),
                               (0x6060, HOMING_MODE, "modes of operation")):
        problem = _write_checked(node, index, 0, value, name)
        if problem:
            raise ConfigureError(problem)
    try:
        for word, wanted in ((0x06, DriveState.READY_TO_SWITCH_ON), (0x07, DriveState.SWITCHED_ON),
                             (0x0F, DriveState.OPERATION_ENABLED)):
            _controlword(node, word)
            _wait(node, lambda sw, wanted=wanted: state_from_statusword(sw) == wanted, zero.timeout,
                  f"0x6041 (statusword) did not reach {wanted.name} for homing")
        _controlword(node, 0x1F)                              # bit 4: start homing
        statusword = _wait(node, lambda sw: sw & SW_HOMING_ERROR or (sw & SW_HOMING_ATTAINED and sw & SW_TARGET_REACHED),
                           zero.timeout, f"0x6098 (homing method {zero.homing_method}): homing not attained "
                           f"within {zero.timeout} s")
        if statusword & SW_HOMING_ERROR:
            raise ConfigureError(f"0x6098 (homing method {zero.homing_method}): the drive reports a homing error "
                                 f"(0x6041 = 0x{statusword:04X})")
    finally:
        _controlword(node, 0x00)                              # disable voltage: the brake holds again


def _controlword(node, word):
    problem = _write_checked(node, 0x6040, 0, word, "controlword")
    if problem and "reads back" not in problem:
        raise ConfigureError(problem)


def _wait(node, done, timeout, text, poll=0.005):
    deadline = time.monotonic() + timeout
    while True:
        statusword = read(node, 0x6041, 0, "statusword")
        if done(statusword):
            return statusword
        if time.monotonic() > deadline:
            raise ConfigureError(f"{text} (0x6041 = 0x{statusword:04X})")
        time.sleep(poll)
