"""PDO layouts from a drive description: packing and unpacking of frames whose mapped objects
are data (``drive_description.PdoConfig``), not code.

A layout is the ordered list of (index, subindex, bits, signed) of one PDO; values are keyed by
(index, subindex). Little-endian as CANopen; a frame of the wrong length is a
:class:`~swingboard_driver.pdo.FrameError` and never used.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

from .pdo import FrameError

# struct codes of the whole-byte sizes struct packs (unsigned, signed); 3, 5, 6, 7 bytes: bytewise.
_CODES = {1: "Bb", 2: "Hh", 4: "Ii", 8: "Qq"}


@dataclass(frozen=True)
class PdoLayout:
    """One PDO's frame layout.

    Attributes
    ----------
    name : str
        E.g. "TPDO1" (for messages).
    cob_id : int
    entries : tuple of (index, subindex, bits, signed)
    """

    name: str
    cob_id: int
    entries: tuple

    def __post_init__(self):
        for index, subindex, bits, _ in self.entries:
            if bits % 8 or not 8 <= bits <= 64:
                raise ValueError(f"{self.name}: 0x{index:04X}:{subindex} has {bits} bits (whole bytes only)")
        # Packed once per SYNC per PDO: one struct for the whole frame when every size is one struct has.
        sizes = [bits // 8 for _, _, bits, _ in self.entries]
        codes = None if any(size not in _CODES for size in sizes) else "<" + "".join(
            _CODES[size][bool(signed)] for size, (_, _, _, signed) in zip(sizes, self.entries))
        object.__setattr__(self, "_struct", struct.Struct(codes) if codes else None)
        object.__setattr__(self, "_keys", tuple((index, subindex) for index, subindex, _, _ in self.entries))
        object.__setattr__(self, "_length", sum(sizes))

    @property
    def length(self) -> int:
        """Frame length in bytes."""
        return self._length

    @property
    def objects(self) -> tuple:
        return self._keys

    def pack(self, values: dict) -> bytes:
        """The frame of ``values`` ({(index, subindex): int}); an object without a value is 0.

        Raises
        ------
        OverflowError
            A value out of its object's range (never silently wrapped).
        """
        if self._struct is not None:
            try:
                return self._struct.pack(*[int(values.get(key, 0)) for key in self._keys])
            except struct.error:
                pass                                     # out of range: say which object, below
        data = bytearray()
        for index, subindex, bits, signed in self.entries:
            value = int(values.get((index, subindex), 0))
            data += value.to_bytes(bits // 8, "little", signed=signed)
        return bytes(data)

    def unpack(self, data: bytes) -> dict:
        """{(index, subindex): int} of a frame. Raises FrameError on a wrong length."""
        if len(data) != self._length:
            raise FrameError(f"malformed {self.name}: {len(data)} bytes, expected {self._length}")
        if self._struct is not None:
            return dict(zip(self._keys, self._struct.unpack(data)))
        values, offset = {}, 0
        for index, subindex, bits, signed in self.entries:
            size = bits // 8
            values[(index, subindex)] = int.from_bytes(data[offset:offset + size], "little", signed=signed)
            offset += size
        return values


def layouts(pdos, kind: str) -> tuple:
    """The layouts of the enabled PDOs of a description (``kind`` "RPDO" or "TPDO")."""
    return tuple(PdoLayout(f"{kind}{p.number}", p.cob_id, p.mapping) for p in pdos if p.enabled)
