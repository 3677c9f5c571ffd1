"""The cyclic PDO layout of the bed's drive and its packing (struct, little-endian as CANopen).

RPDO1 (master -> drive, 8 bytes): controlword 0x6040 (UINT16), target position 0x607A (INT32),
    torque offset 0x60B2 (INT16).
RPDO2 (master -> drive, 6 bytes): velocity offset 0x60B1 (INT32), target torque 0x6071 (INT16).
    One map serves the three cyclic modes: CSP uses 0x607A + 0x60B1 + 0x60B2, CSV 0x60B1 (+ 0x60FF,
    configured 0) + 0x60B2, CST 0x6071 + 0x60B2 (see :class:`RxCommand`).
TPDO1 (drive -> master, 8 bytes): statusword 0x6041 (UINT16), position actual 0x6064 (INT32),
    torque actual 0x6077 (INT16).
TPDO2 (drive -> master, 7 bytes): velocity actual 0x606C (INT32), error code 0x603F (UINT16),
    modes of operation display 0x6061 (INT8). In CST the drive does not know the reference, so
    its following error 0x60F4 says nothing; the error code and mode display are what the master
    needs every cycle (fault cause without an SDO, and "never enable before the mode is CST").

All PDOs are synchronous (transmission type 1): the drive applies RPDO1 and samples TPDOs on
SYNC. A frame of the wrong length is malformed: :class:`FrameError`, never integrated.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import can

SYNC_COB_ID = 0x80
EMCY_BASE = 0x80
RPDO1_BASE = 0x200
RPDO2_BASE = 0x300
TPDO1_BASE = 0x180
TPDO2_BASE = 0x280
HEARTBEAT_BASE = 0x700
NMT_COB_ID = 0x000

# NMT states as the heartbeat reports them.
NMT_INITIALISING, NMT_STOPPED, NMT_OPERATIONAL, NMT_PRE_OPERATIONAL = 0, 4, 5, 127

# (index, subindex, bits) per mapped object, in frame order.
RPDO1_MAP = ((0x6040, 0, 16), (0x607A, 0, 32), (0x60B2, 0, 16))
RPDO2_MAP = ((0x60B1, 0, 32), (0x6071, 0, 16))
TPDO1_MAP = ((0x6041, 0, 16), (0x6064, 0, 32), (0x6077, 0, 16))
TPDO2_MAP = ((0x606C, 0, 32), (0x603F, 0, 16), (0x6061, 0, 8))

_RPDO1 = struct.Struct("<Hih")
_RPDO2 = struct.Struct("<ih")
_TPDO1 = struct.Struct("<Hih")
_TPDO2 = struct.Struct("<iHb")
_EMCY = struct.Struct("<HB5s")


class FrameError(ValueError):
    """A CAN frame that does not match its expected layout (wrong length)."""


def mapping_entry(index: int, subindex: int, bits: int) -> int:
    """The UINT32 PDO mapping entry (0x16xx/0x1Axx sub-entries) of one object."""
    return index << 16 | subindex << 8 | bits


@dataclass(frozen=True)
class Tpdo1:
    statusword: int
    position: int        # increments, raw INT32 (wraps)
    torque: int          # per mille of rated torque


@dataclass(frozen=True)
class Tpdo2:
    velocity: int        # increments/s
    error_code: int      # 0x603F
    mode_display: int    # 0x6061


@dataclass(frozen=True)
class RxCommand:
    """The command values of one SYNC, in drive units (what RPDO1 + RPDO2 carry besides the
    controlword).

    Attributes
    ----------
    target_position : int
        0x607A, increments (INT32, wrapped like 0x6064); CSP only.
    velocity_offset : int
        0x60B1, increments/s; the velocity feed-forward in CSP, the velocity command in CSV.
    torque_offset : int
        0x60B2, per mille of rated torque; the torque feed-forward in CSP/CSV, additive in CST.
    target_torque : int
        0x6071, per mille of rated torque; CST only.
    """

    target_position: int = 0
    velocity_offset: int = 0
    torque_offset: int = 0
    target_torque: int = 0


def pack_rpdo1(controlword: int, target_position: int, torque_offset: int) -> bytes:
    """RPDO1 payload; raises struct.error on out-of-range values (never silently wraps)."""
    return _RPDO1.pack(controlword, target_position, torque_offset)


def unpack_rpdo1(data: bytes) -> tuple[int, int, int]:
    """(controlword, target position, torque offset) of an RPDO1 payload."""
    _check_length("RPDO1", data, _RPDO1.size)
    return _RPDO1.unpack(data)


def pack_rpdo2(velocity_offset: int, target_torque: int) -> bytes:
    """RPDO2 payload; raises struct.error on out-of-range values (never silently wraps)."""
    return _RPDO2.pack(velocity_offset, target_torque)


def unpack_rpdo2(data: bytes) -> tuple[int, int]:
    """(velocity offset, target torque) of an RPDO2 payload."""
    _check_length("RPDO2", data, _RPDO2.size)
    return _RPDO2.unpack(data)


def pack_tpdo1(value: Tpdo1) -> bytes:
    return _TPDO1.pack(value.statusword, value.position, value.torque)


def unpack_tpdo1(data: bytes) -> Tpdo1:
    _check_length("TPDO1", data, _TPDO1.size)
    return Tpdo1(*_TPDO1.unpack(data))


def pack_tpdo2(value: Tpdo2) -> bytes:
    return _TPDO2.pack(value.velocity, value.error_code, value.mode_display)


def unpack_tpdo2(data: bytes) -> Tpdo2:
    _check_length("TPDO2", data, _TPDO2.size)
    return Tpdo2(*_TPDO2.unpack(data))


def pack_emcy(error_code: int, error_register: int, manufacturer: bytes = b"") -> bytes:
    """CiA 301 EMCY payload: error code, error register, 5 manufacturer bytes."""
    return _EMCY.pack(error_code, error_register, manufacturer[:5].ljust(5, b"\0"))


def unpack_emcy(data: bytes) -> tuple[int, int]:
    """(error code, error register) of an EMCY payload."""
    _check_length("EMCY", data, _EMCY.size)
    code, register, _ = _EMCY.unpack(data)
    return code, register


def _check_length(name: str, data: bytes, expected: int):
    if len(data) != expected:
        raise FrameError(f"malformed {name}: {len(data)} bytes, expected {expected}")


class Frame(can.Message):
    """A frame the driver or the emulated drive sends: a ``can.Message`` that a copy shares its
    data with (frames are not changed after they are sent, as python-can treats them).

    python-can's ``virtual`` bus (sim_can) deep-copies every frame for each receiver, and
    ``copy.deepcopy`` of the payload bytearray goes the slow generic way: 28 % of the profiled
    cycle (master + emulated drive, ``bench/bench_driver.py --profile``). A real bus copies the
    bytes into the kernel; here a shallow copy is the same.
    """

    __slots__ = ()

    def __deepcopy__(self, memo) -> can.Message:
        return self.__copy__()


def frame(can_id: int, data: bytes) -> Frame:
    """A standard-ID data frame."""
    return Frame(arbitration_id=can_id, data=data, is_extended_id=False)


def frame_bits(dlc: int) -> int:
    """Bits on the wire of a standard-ID data frame, worst-case bit stuffing (for bus load)."""
    unstuffed = 47 + 8 * dlc
    return unstuffed + (34 + 8 * dlc - 1) // 4
