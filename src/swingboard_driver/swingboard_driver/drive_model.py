"""The emulated CiA 402 servo drive's behaviour, independent of CAN: its own power state
machine, cyclic synchronous torque, quick stop, fault reaction, holding brake and the plant.

Used by the emulated CAN drive (``emulator.py``, clocked by SYNC frames) and by the plant
backend (``plant_backend.py``, clocked by the master's cycle directly).

Holding brake: engaged whenever the power stage is not enabled (any state but Operation enabled
and Quick stop active). An engaged brake decelerates a moving crank with ``brake_torque`` and
then holds it at standstill (it is sized to hold the bed's worst-case gravity load), so torque
off never drops the board.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from .cia402 import (MODE_CYCLIC_SYNCHRONOUS_TORQUE, DriveState, drive_transition, statusword_for)
from .pdo import Tpdo1, Tpdo2
from .units import DriveScaling, wrap_int32

POWERED = (DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE)


@dataclass
class DriveModelConfig:
    """Drive-side settings (defaults of the EDS; the master overwrites some by SDO).

    Attributes
    ----------
    max_torque_per_mille : int
        0x6072, torque limit in per mille of rated torque.
    quick_stop_deceleration : float
        0x6085 in increments/s^2 at the motor.
    mode_of_operation : int
        0x6060 (10 = cyclic synchronous torque).
    brake_torque : float
        N*m at the crank the holding brake exerts while the crank moves.
    velocity_gain, velocity_integral_gain : float
        The drive's velocity loop during a quick stop, N*m/(rad/s) and N*m/rad at the crank.
    standstill_velocity : float
        rad/s at the crank below which a quick stop is complete.
    quick_stop_margin : float
        s added to v/deceleration before a quick stop is forced to end with the brake.
    """

    max_torque_per_mille: int = 2000
    quick_stop_deceleration: float = 1.0e6
    mode_of_operation: int = 0
    brake_torque: float = 80.0
    velocity_gain: float = 20.0
    velocity_integral_gain: float = 400.0
    standstill_velocity: float = 0.02
    quick_stop_margin: float = 0.5


class DriveModel:
    """One emulated drive.

    Parameters
    ----------
    make_plant : callable
        ``make_plant(crank_angle, crank_velocity)`` -> a plant with ``step(torque, dt,
        external_torque)``, ``crank_angle``, ``crank_velocity`` (swingboard_dynamics.Plant).
    scaling : DriveScaling
        The drive's units (its 0x608F, 0x6091, 0x6076).
    initial_crank_angle : float
        rad, where the crank rests at power-up.
    position_offset : int
        Encoder count at crank angle 0 (lets tests start near the INT32 wrap).
    """

    def __init__(self, make_plant: Callable, scaling: DriveScaling, config: DriveModelConfig | None = None,
                 initial_crank_angle: float = 0.0, position_offset: int = 0):
        self.make_plant = make_plant
        self.scaling = scaling
        self.config = config or DriveModelConfig()
        self.position_offset = position_offset
        self.external_torque = 0.0                 # N*m at the crank, e.g. patient resistance
        # Fault injection: safe torque off active in hardware (enable operation is refused), and
        # an offset on the reported torque actual 0x6077 (a torque-measurement fault), N*m.
        self.safe_torque_off = False
        self.torque_actual_offset = 0.0
        self.state = DriveState.SWITCH_ON_DISABLED
        self.error_code = 0
        self.error_register = 0
        self.fault_causes: set[int] = set()       # error codes whose cause is still present
        self.applied_torque = 0.0                  # N*m at the crank this cycle
        self.target_torque = 0                     # per mille, latest RPDO
        self.controlword = 0
        self._previous_controlword = 0
        self._held_angle: float | None = initial_crank_angle
        self._plant = make_plant(initial_crank_angle, 0.0)
        self._quick_stop: dict | None = None
        self._time = 0.0

    # -- inputs ---------------------------------------------------------------------------
    def write_rpdo(self, controlword: int, target_torque: int):
        """The latest RPDO1 (applied at the next SYNC)."""
        self.controlword = controlword
        self.target_torque = target_torque

    def raise_fault(self, error_code: int, persistent: bool = False):
        """Enter Fault reaction active -> Fault with ``error_code`` (0x603F).

        ``persistent``: the cause stays until :meth:`clear_fault_cause` (a fault reset is refused).
        """
        if self.state not in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
            self.state = DriveState.FAULT_REACTION_ACTIVE
        self.applied_torque = 0.0                  # the reaction removes torque at once
        self.error_code = error_code
        self.error_register = 0x01 | (0x10 if error_code & 0xFF00 in (0x8100, 0x8200, 0x8700) else 0)
        if persistent:
            self.fault_causes.add(error_code)

    def clear_fault_cause(self, error_code: int | None = None):
        """The cause of ``error_code`` (None: of every fault) is gone."""
        if error_code is None:
            self.fault_causes.clear()
        else:
            self.fault_causes.discard(error_code)

    @property
    def fault_cause_present(self) -> bool:
        return bool(self.fault_causes)

    # -- state ----------------------------------------------------------------------------
    @property
    def brake_engaged(self) -> bool:
        return self.state not in POWERED

    @property
    def crank_angle(self) -> float:
        return self._held_angle if self._held_angle is not None else self._plant.crank_angle

    @property
    def crank_velocity(self) -> float:
        return 0.0 if self._held_angle is not None else self._plant.crank_velocity

    # -- the SYNC step ----------------------------------------------------------------------
    def sync(self, dt: float) -> tuple[Tpdo1, Tpdo2]:
        """Apply the latest RPDO, advance the drive and the plant by ``dt`` s, sample the TPDOs."""
        self._time += dt
        if self.state == DriveState.FAULT_REACTION_ACTIVE:
            self.state = DriveState.FAULT        # reaction: power stage off, brake on
        before = self.state
        self.state = drive_transition(self.state, self.controlword, self._previous_controlword,
                                      self.fault_cause_present)
        self._previous_controlword = self.controlword
        if self.safe_torque_off and self.state == DriveState.OPERATION_ENABLED and before != self.state:
            self.state = before                  # STO: the power stage cannot be enabled
        if before == DriveState.FAULT and self.state != DriveState.FAULT:
            self.error_code, self.error_register = 0, 0
        if self.state == DriveState.QUICK_STOP_ACTIVE and before != DriveState.QUICK_STOP_ACTIVE:
            self._start_quick_stop()
        torque = self._torque(dt)
        self._advance(torque, dt)
        return self._sample()

    def _torque(self, dt: float) -> float:
        limit = self.scaling.crank_torque(self.config.max_torque_per_mille)
        if self.state == DriveState.OPERATION_ENABLED:
            if self.config.mode_of_operation != MODE_CYCLIC_SYNCHRONOUS_TORQUE:
                return 0.0
            return max(-limit, min(limit, self.scaling.crank_torque(self.target_torque)))
        if self.state == DriveState.QUICK_STOP_ACTIVE:
            return max(-limit, min(limit, self._quick_stop_torque(dt)))
        return 0.0

    def _start_quick_stop(self):
        deceleration = self.config.quick_stop_deceleration / self.scaling.increments_per_crank_rad
        velocity = self.crank_velocity
        self._quick_stop = dict(velocity=velocity, deceleration=deceleration, integral=0.0,
                                deadline=self._time + abs(velocity) / deceleration + self.config.quick_stop_margin)

    def _quick_stop_torque(self, dt: float) -> float:
        stop = self._quick_stop
        reference = max(0.0, abs(stop["velocity"]) - stop["deceleration"] * dt)
        stop["velocity"] = math.copysign(reference, stop["velocity"])
        error = stop["velocity"] - self.crank_velocity
        stop["integral"] += error * dt
        reference_reached = stop["velocity"] == 0.0
        if (reference_reached and abs(self.crank_velocity) < self.config.standstill_velocity) \
                or self._time >= stop["deadline"]:
            self.state = DriveState.SWITCH_ON_DISABLED      # quick-stop option 2: then disable
            self._quick_stop = None
            return 0.0
        return self.config.velocity_gain * error + self.config.velocity_integral_gain * stop["integral"]

    def _advance(self, torque: float, dt: float):
        self.applied_torque = torque
        if not self.brake_engaged:
            if self._held_angle is not None:                # brake released: start from rest
                self._plant = self.make_plant(self._held_angle, 0.0)
                self._held_angle = None
            self._plant.step(torque, dt, external_torque=self.external_torque)
            return
        if self._held_angle is not None:
            return
        velocity = self._plant.crank_velocity
        braking = -math.copysign(self.config.brake_torque, velocity)
        self._plant.step(0.0, dt, external_torque=self.external_torque + braking)
        if self._plant.crank_velocity * velocity <= 0.0:    # came to rest within the step: hold
            self._held_angle = self._plant.crank_angle

    def _sample(self) -> tuple[Tpdo1, Tpdo2]:
        position = wrap_int32(round(self.scaling.position_increments(self.crank_angle)) + self.position_offset)
        follows = self.config.mode_of_operation == MODE_CYCLIC_SYNCHRONOUS_TORQUE
        return (Tpdo1(statusword_for(self.state, follows), position,
                      self.scaling.torque_per_mille(self.applied_torque + self.torque_actual_offset)),
                Tpdo2(round(self.scaling.velocity_increments(self.crank_velocity)), self.error_code,
                      self.config.mode_of_operation))
