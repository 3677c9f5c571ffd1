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
"""
from __future__ import annotations

import math
from dataclasses import dataclass

INT32_SPAN = 1 << 32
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
    """

    encoder_increments_per_rev: int
    gear_ratio: float
    rated_torque: float

    def __post_init__(self):
        if self.encoder_increments_per_rev <= 0:
            raise ValueError(f"encoder_increments_per_rev must be > 0, got {self.encoder_increments_per_rev}")
        if not self.gear_ratio > 0:
            raise ValueError(f"gear_ratio must be > 0, got {self.gear_ratio}")
        if not self.rated_torque > 0:
            raise ValueError(f"rated_torque must be > 0 N*m, got {self.rated_torque}")

    @property
    def increments_per_crank_rad(self) -> float:
        """Encoder increments per radian of crank rotation."""
        return self.encoder_increments_per_rev * self.gear_ratio / (2.0 * math.pi)

    def crank_angle(self, position_increments: int | float) -> float:
        """Crank angle (rad) of an (unwrapped) position in increments."""
        return position_increments / self.increments_per_crank_rad

    def position_increments(self, crank_angle: float) -> float:
        """Position (increments, unwrapped, not rounded) of a crank angle in rad."""
        return crank_angle * self.increments_per_crank_rad

    def crank_velocity(self, velocity_increments_per_s: int | float) -> float:
        """Crank velocity (rad/s) of a velocity in increments/s."""
        return velocity_increments_per_s / self.increments_per_crank_rad

    def velocity_increments(self, crank_velocity: float) -> float:
        """Velocity (increments/s, not rounded) of a crank velocity in rad/s."""
        return crank_velocity * self.increments_per_crank_rad

    @property
    def crank_torque_per_mille(self) -> float:
        """N*m at the crank of one per mille of rated torque."""
        return self.rated_torque * self.gear_ratio / 1000.0

    def crank_torque(self, torque_per_mille: int | float) -> float:
        """Torque at the crank (N*m) of a drive torque in per mille of rated torque."""
        return torque_per_mille * self.crank_torque_per_mille

    def torque_per_mille(self, crank_torque: float) -> int:
        """Nearest INT16 per mille value of a crank torque in N*m (saturated to the INT16 range)."""
        raw = round(crank_torque / self.crank_torque_per_mille)
        return max(INT16_MIN, min(INT16_MAX, raw))

    def crank_rpm_to_motor_rpm(self, crank_rpm: float) -> float:
        """Motor speed (rpm, the unit of 0x6080) for a crank speed in rpm."""
        return crank_rpm * self.gear_ratio

    def crank_acceleration_to_increments(self, crank_acceleration: float) -> float:
        """Acceleration in increments/s^2 (the unit of 0x6085) for rad/s^2 at the crank."""
        return crank_acceleration * self.increments_per_crank_rad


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
