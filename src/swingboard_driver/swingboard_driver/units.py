"""Drive units <-> SI at the crank: the ONE place where the driver converts them.

Conventions
-----------
* Position 0x6064 and velocity 0x606C are in motor encoder increments (and increments/s) at
  the motor shaft, before the reducer. One crank revolution is
  ``encoder_increments_per_rev * gear_ratio`` increments.
* Torque 0x6071/0x6077/0x6072 is in per mille of the motor rated torque 0x6076 (mN*m at the
  motor); the torque at the crank is the motor torque times the gear ratio (reducer losses are
  part of the plant's friction model, not of this conversion).
* Positive values drive the crank counter-clockwise (swingboard_dynamics' convention).
* A drive description (``drive_description.py``) may give other units: velocity 0x606C and
  acceleration 0x6085 in units of their own (e.g. 0.001 rpm, rpm/s), position in units other than
  the encoder's, a crank zero (the position value at crank angle 0) and a reversed torque sign (a
  motor mounted the other way round; 0x607E reverses position and velocity on the drive, never the
  torque). :func:`scaling_from_factor_group` derives them from the drive's factor group.
* Max motor speed 0x6080 has a unit of its own, which drives do not agree on: CiA 402 and most
  manuals give rpm at the motor shaft (``motor_rpm``), others use their velocity unit (that of
  0x606C, ``velocity``; e.g. 0.1 um/s on Beckhoff's AX8000). The drive description states it
  (``units.max_motor_speed_unit``); the factor group does not cover it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

INT32_SPAN = 1 << 32
# Units of max motor speed 0x6080: rpm at the motor shaft (CiA 402), or the velocity unit of 0x606C.
MAX_SPEED_UNITS = {"motor_rpm": "rpm at the motor shaft (CiA 402)",
                   "velocity": "the drive's velocity unit (that of 0x606C, velocity_units_per_crank_rev_s)"}
INT16_MIN, INT16_MAX = -(1 << 15), (1 << 15) - 1


@dataclass(frozen=True)
class DriveScaling:
    """Scaling between drive units and SI at the crank.

    Parameters
    ----------
    encoder_increments_per_rev : int
        Encoder increments per motor revolution (0x608F:1 / 0x608F:2).
    gear_ratio : float
        Motor revolutions per crank revolution (0x6091:1 / 0x6091:2), e.g. 10.
    rated_torque : float
        Motor rated torque (0x6076), N*m at the motor.
    position_units_per_crank_rev : float or None
        Units of 0x6064/0x607A per crank revolution; None = encoder increments
        (``encoder_increments_per_rev * gear_ratio``).
    velocity_units_per_crank_rev_s : float or None
        Units of 0x606C/0x60FF/0x60B1 per crank revolution per second; None = position units/s.
    acceleration_units_per_crank_rev_s2 : float or None
        Units of 0x6085 per crank revolution per s^2; None = position units/s^2.
    position_zero : int
        Position value (drive units) at crank angle 0 (crank zero of an absolute encoder).
    torque_sign : int
        +1, or -1 when positive drive torque turns the crank clockwise (motor mounted reversed).
    max_speed_unit : str
        Unit of max motor speed 0x6080: "motor_rpm" (rpm at the motor shaft) or "velocity" (the
        unit of 0x606C); see :data:`MAX_SPEED_UNITS`.
    """

    encoder_increments_per_rev: int
    gear_ratio: float
    rated_torque: float
    position_units_per_crank_rev: float | None = None
    velocity_units_per_crank_rev_s: float | None = None
    acceleration_units_per_crank_rev_s2: float | None = None
    position_zero: int = 0
    torque_sign: int = 1
    max_speed_unit: str = "motor_rpm"

    def __post_init__(self):
        if self.encoder_increments_per_rev <= 0:
            raise ValueError(f"encoder_increments_per_rev must be > 0, got {self.encoder_increments_per_rev}")
        if not self.gear_ratio > 0:
            raise ValueError(f"gear_ratio must be > 0, got {self.gear_ratio}")
        if not self.rated_torque > 0:
            raise ValueError(f"rated_torque must be > 0 N*m, got {self.rated_torque}")
        for name in ("position_units_per_crank_rev", "velocity_units_per_crank_rev_s",
                     "acceleration_units_per_crank_rev_s2"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ValueError(f"{name} must be > 0, got {value}")
        if self.torque_sign not in (1, -1):
            raise ValueError(f"torque_sign must be 1 or -1, got {self.torque_sign}")
        if self.max_speed_unit not in MAX_SPEED_UNITS:
            raise ValueError(f"max_speed_unit must be one of {', '.join(MAX_SPEED_UNITS)}, got {self.max_speed_unit!r}")

    @property
    def increments_per_crank_rad(self) -> float:
        """Position units (encoder increments unless described otherwise) per crank radian."""
        per_rev = self.position_units_per_crank_rev or self.encoder_increments_per_rev * self.gear_ratio
        return per_rev / (2.0 * math.pi)

    @property
    def velocity_units_per_crank_rad_s(self) -> float:
        """Velocity units (0x606C) per rad/s at the crank."""
        if self.velocity_units_per_crank_rev_s is None:
            return self.increments_per_crank_rad
        return self.velocity_units_per_crank_rev_s / (2.0 * math.pi)

    @property
    def acceleration_units_per_crank_rad_s2(self) -> float:
        """Acceleration units (0x6085) per rad/s^2 at the crank."""
        if self.acceleration_units_per_crank_rev_s2 is None:
            return self.increments_per_crank_rad
        return self.acceleration_units_per_crank_rev_s2 / (2.0 * math.pi)

    def crank_angle(self, position_increments: int | float) -> float:
        """Crank angle (rad) of an (unwrapped) position in drive units (crank zero removed)."""
        return (position_increments - self.position_zero) / self.increments_per_crank_rad

    def position_increments(self, crank_angle: float) -> float:
        """Position (drive units, unwrapped, not rounded, crank zero added) of a crank angle in rad."""
        return crank_angle * self.increments_per_crank_rad + self.position_zero

    def crank_velocity(self, velocity_increments_per_s: int | float) -> float:
        """Crank velocity (rad/s) of a velocity in drive units (0x606C)."""
        return velocity_increments_per_s / self.velocity_units_per_crank_rad_s

    def velocity_increments(self, crank_velocity: float) -> float:
        """Velocity (drive units of 0x606C, not rounded) of a crank velocity in rad/s."""
        return crank_velocity * self.velocity_units_per_crank_rad_s

    def crank_acceleration(self, acceleration_units: int | float) -> float:
        """Crank acceleration (rad/s^2) of an acceleration in drive units (0x6085)."""
        return acceleration_units / self.acceleration_units_per_crank_rad_s2

    @property
    def crank_torque_per_mille(self) -> float:
        """N*m at the crank of one per mille of rated torque (signed: ``torque_sign``)."""
        return self.torque_sign * self.rated_torque * self.gear_ratio / 1000.0

    def crank_torque(self, torque_per_mille: int | float) -> float:
        """Torque at the crank (N*m) of a drive torque in per mille of rated torque."""
        return torque_per_mille * self.crank_torque_per_mille

    def torque_per_mille(self, crank_torque: float) -> int:
        """Nearest INT16 per mille value of a crank torque in N*m (saturated to the INT16 range)."""
        raw = round(crank_torque / self.crank_torque_per_mille)
        return max(INT16_MIN, min(INT16_MAX, raw))

    def crank_rpm_to_motor_rpm(self, crank_rpm: float) -> float:
        """Motor speed (rpm at the motor shaft) for a crank speed in rpm."""
        return crank_rpm * self.gear_ratio

    @property
    def max_speed_units_per_crank_rad_s(self) -> float:
        """Units of max motor speed 0x6080 per rad/s at the crank (``max_speed_unit``)."""
        if self.max_speed_unit == "velocity":
            return self.velocity_units_per_crank_rad_s
        return self.gear_ratio * 60.0 / (2.0 * math.pi)

    def max_speed_raw(self, crank_speed: float) -> float:
        """0x6080 (not rounded) for a crank speed in rad/s."""
        return crank_speed * self.max_speed_units_per_crank_rad_s

    def crank_max_speed(self, raw: int | float) -> float:
        """Crank speed (rad/s) of a 0x6080 value."""
        return raw / self.max_speed_units_per_crank_rad_s

    def crank_acceleration_to_increments(self, crank_acceleration: float) -> float:
        """Acceleration in drive units of 0x6085 for rad/s^2 at the crank."""
        return crank_acceleration * self.acceleration_units_per_crank_rad_s2


class PositionUnwrapper:
    """Unwraps the INT32 position 0x6064 into a continuous count.

    The drive's position wraps from 2^31-1 to -2^31 (about 82 min at 20 rpm crank with 2^17
    increments/rev and 10:1). Between two samples the position may change by less than half the
    INT32 span; the smallest signed difference is taken.
    """

    def __init__(self):
        self._last_raw: int | None = None
        self._unwrapped = 0

    def reset(self):
        """Forget the history (after a drive reset or a position set)."""
        self._last_raw = None
        self._unwrapped = 0

    def update(self, raw_position: int) -> int:
        """Feed one raw INT32 position; returns the unwrapped position in increments."""
        if self._last_raw is None:
            self._unwrapped = raw_position
        else:
            delta = (raw_position - self._last_raw) % INT32_SPAN
            if delta >= INT32_SPAN // 2:
                delta -= INT32_SPAN
            self._unwrapped += delta
        self._last_raw = raw_position
        return self._unwrapped


def wrap_int32(value: int) -> int:
    """An integer wrapped into the INT32 range (what the drive's 0x6064 register holds)."""
    return (value + (1 << 31)) % INT32_SPAN - (1 << 31)


# -- the factor group (CiA 402: 0x608F, 0x6091, 0x60A8, 0x60A9, 0x60AA, 0x6076) ------------------
# SI unit objects (UINT32): bits 24-31 the power of ten (signed), bits 16-23 the position unit,
# bits 8-15 the time unit (0 for position). Position unit codes: increments, revolution, degree,
# radian; time: second, minute.
UNIT_INCREMENT, UNIT_REVOLUTION, UNIT_DEGREE, UNIT_RADIAN = 0xB5, 0xB4, 0x41, 0x10
TIME_SECOND, TIME_MINUTE = 0x03, 0x47
UNIT_NAMES = {UNIT_INCREMENT: "inc", UNIT_REVOLUTION: "rev", UNIT_DEGREE: "deg", UNIT_RADIAN: "rad"}
TIME_NAMES = {TIME_SECOND: "s", TIME_MINUTE: "min"}
_TIME_SECONDS = {TIME_SECOND: 1.0, TIME_MINUTE: 60.0}
SI_UNIT_OBJECTS = {"position": 0x60A8, "velocity": 0x60A9, "acceleration": 0x60AA}


class UnitsError(ValueError):
    """A factor-group value this driver cannot use (names the object)."""


def decode_si_unit(value: int) -> tuple[int, int, int]:
    """(power of ten, position unit code, time unit code) of an SI unit object value."""
    prefix = (value >> 24) & 0xFF
    return (prefix - 256 if prefix >= 128 else prefix), (value >> 16) & 0xFF, (value >> 8) & 0xFF


def describe_si_unit(value: int) -> str:
    """Readable form of an SI unit object value, e.g. ``1e-3 rev/min``."""
    prefix, unit, time_unit = decode_si_unit(value)
    text = f"1e{prefix} " if prefix else ""
    text += UNIT_NAMES.get(unit, f"unit 0x{unit:02X}")
    if time_unit:
        text += "/" + TIME_NAMES.get(time_unit, f"time 0x{time_unit:02X}")
    return text


def _units_per_crank_rev(value: int, index: int, increments_per_crank_rev: float, power: int) -> float:
    """Drive units per crank revolution (per s^power) of an SI unit object (taken at the driving
    shaft after the gear 0x6091, which is the crank)."""
    prefix, unit, time_unit = decode_si_unit(value)
    per_rev = {UNIT_INCREMENT: increments_per_crank_rev, UNIT_REVOLUTION: 1.0, UNIT_DEGREE: 360.0,
               UNIT_RADIAN: 2.0 * math.pi}.get(unit)
    if per_rev is None:
        raise UnitsError(f"0x{index:04X}: unknown position unit code 0x{unit:02X} (value 0x{value:08X})")
    if power:
        if time_unit not in _TIME_SECONDS:
            raise UnitsError(f"0x{index:04X}: unknown time unit code 0x{time_unit:02X} (value 0x{value:08X})")
        per_rev *= _TIME_SECONDS[time_unit] ** power
    return per_rev / 10.0 ** prefix


def scaling_from_factor_group(read, position_zero: int = 0, torque_sign: int = 1,
                              max_speed_unit: str = "motor_rpm") -> DriveScaling:
    """The drive's units from its factor group.

    Parameters
    ----------
    read : callable
        ``read(index, subindex) -> int`` (an SDO upload) for 0x608F:1/2, 0x6091:1/2, 0x60A8,
        0x60A9, 0x60AA and 0x6076 (mN*m).
    position_zero, torque_sign, max_speed_unit
        As in :class:`DriveScaling` (the description's crank zero, polarity and 0x6080 unit: the
        factor group does not give the unit of 0x6080).

    Returns
    -------
    DriveScaling
    """
    increments = read(0x608F, 1) / read(0x608F, 2)
    gear_ratio = read(0x6091, 1) / read(0x6091, 2)
    per_rev = increments * gear_ratio
    position = _units_per_crank_rev(read(0x60A8, 0), 0x60A8, per_rev, 0)
    velocity = _units_per_crank_rev(read(0x60A9, 0), 0x60A9, per_rev, 1)
    acceleration = _units_per_crank_rev(read(0x60AA, 0), 0x60AA, per_rev, 2)
    return DriveScaling(round(increments), gear_ratio, read(0x6076, 0) / 1000.0, position, velocity,
                        acceleration, position_zero, torque_sign, max_speed_unit)
