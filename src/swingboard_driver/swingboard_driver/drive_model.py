"""The emulated CiA 402 servo drive's behaviour, independent of CAN: its own power state
machine, the cyclic synchronous modes with the loops a real drive closes, its limits, quick stop,
fault reaction, holding brake and the plant.

Used by the emulated CAN drive (``emulator.py``, stepped by SYNC) and by the plant backend
(``plant_backend.py``, stepped by the master's cycle directly). Both configure it through
:meth:`DriveModel.write_object`, with the objects and units of the drive's EDS.

The drive law, once per SYNC period ``dt`` in Operation enabled (SI at the crank inside):

* CSP (mode 8): position demand = target position 0x607A, clamped to the software position
  limits 0x607D (and the velocity offset dropped while clamped); velocity demand =
  ``Kp * (position demand - position actual) + velocity offset 0x60B1``, clamped to the max
  motor speed 0x6080; torque = velocity PI (``Kv``, integral time ``Tn``) + torque offset 0x60B2,
  clamped to 0x6072 (conditional integration: the integral holds while the torque clamp or the
  speed clamp binds in the direction of the error).
  Following error beyond 0x6065 for longer than 0x6066 faults the drive (EMCY 0x8611).
* CSV (mode 9): velocity demand = target velocity 0x60FF + velocity offset 0x60B1, then as CSP.
* CST (mode 10): torque = target torque 0x6071 + torque offset 0x60B2, clamped to 0x6072 (the
  speed is only supervised, below).
* Every mode, powered: actual position outside 0x607D faults the drive (EMCY 0x8612), a speed
  beyond ``overspeed_factor`` x 0x6080 faults it (EMCY 0x8400); the fault reaction removes torque
  at once and the brake stops the crank.

Gains are the drive's own objects (units in the EDS): position loop gain 0x60FB:1 in 0.001/s,
velocity loop gain 0x60F9:1 in uN*m per rad/s and integral time 0x60F9:2 in us, both at the
motor shaft (the crank sees ``Kv x gear ratio^2``). 0x60C2 (interpolation period) is the period
of the target updates; the master updates every SYNC, so it equals the SYNC period.

Mode switching: 0x6060 takes effect at the next SYNC while the power stage is off; while in
Operation enabled the drive keeps its mode (0x6061 shows the mode in effect; the master checks it
before it enables and before it commands).

Stops obey their option codes, with the time their ramp takes (issue 14): quick stop 0x605A
(0: power off at once; 1/2: slow-down (0x6084, else 0x6085) / quick-stop ramp, then Switch on
disabled; 5/6: the ramp, then Quick stop active holding at standstill with statusword bit 10, until
disable voltage), disable operation 0x605C
(0: at once; 1: slow-down ramp, then Switched on), halt 0x605D (bit 8 in Operation enabled; 1/2:
the ramp, then holding at standstill with the power stage on, statusword bit 10) and fault
reaction 0x605E (0: torque off at once; 1/2: the ramp in Fault reaction active, then Fault).
Statusword bit 7 is a warning (:meth:`DriveModel.raise_warning`), bit 11 an internal limit (the
0x6072 torque clamp or the 0x6080 speed clamp acting). Polarity 0x607E reverses the reported
position and velocity.

Holding brake: engaged whenever the power stage is not enabled (any state but Operation enabled
and Quick stop active). An engaged brake decelerates a moving crank with ``brake_torque`` and
then holds it at standstill (it is sized to hold the bed's worst-case gravity load), so torque
off never drops the board.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

from .cia402 import (CW_HALT, CYCLIC_MODES, MODE_CYCLIC_SYNCHRONOUS_POSITION, MODE_CYCLIC_SYNCHRONOUS_TORQUE,
                     MODE_CYCLIC_SYNCHRONOUS_VELOCITY, DriveState, drive_transition, statusword_for)
from .pdo import RxCommand, Tpdo1, Tpdo2
from .units import DriveScaling, wrap_int32

POWERED = (DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE)
HOMING_MODE = 6
EMCY_OVER_SPEED = 0x8400           # velocity/speed controller: motor speed beyond the limit
EMCY_FOLLOWING_ERROR = 0x8611
EMCY_POSITION_LIMIT = 0x8612       # reference / software position limit
FOLLOWING_ERROR_OFF = 0xFFFFFFFF   # 0x6065 value that switches the supervision off


def _same(value: int) -> int:
    return value


# Drive-law objects stored as they are (or scaled by a constant) in DriveModelConfig:
# (index, subindex or None for any) -> (attribute, conversion of the raw value).
_PLAIN_OBJECTS = {
    (0x6072, None): ("max_torque_per_mille", _same),
    (0x6085, None): ("quick_stop_deceleration", float),
    (0x6060, None): ("mode_of_operation", _same),
    (0x6080, None): ("max_motor_speed", float),
    (0x60FB, 1): ("position_gain", lambda value: value * 1e-3),           # 0.001/s
    (0x6065, None): ("following_error_window", _same),
    (0x6066, None): ("following_error_timeout", lambda value: value * 1e-3),   # ms
    (0x60FF, None): ("target_velocity", _same),
    (0x605A, None): ("quick_stop_option", _same),
    (0x605C, None): ("disable_operation_option", _same),
    (0x605D, None): ("halt_option", _same),
    (0x605E, None): ("fault_reaction_option", _same),
    (0x6084, None): ("profile_deceleration", float),
    (0x6098, None): ("homing_method", _same),
    (0x607C, None): ("home_offset", _same),
}


@dataclass
class DriveModelConfig:
    """Drive-side settings (the EDS defaults; the master overwrites them by SDO at configure).

    Attributes
    ----------
    max_torque_per_mille : int
        0x6072, torque limit in per mille of rated torque.
    quick_stop_deceleration : float
        0x6085 in increments/s^2 at the motor.
    mode_of_operation : int
        0x6060 as written (8 CSP, 9 CSV, 10 CST); 0x6061 shows the mode in effect.
    brake_torque : float
        N*m at the crank the holding brake exerts while the crank moves.
    velocity_gain, velocity_integral_gain : float
        The drive's velocity loop (CSP, CSV, quick stop), N*m/(rad/s) and N*m/rad at the crank
        (from 0x60F9:1 and 0x60F9:2).
    position_gain : float
        1/s, the position loop gain (0x60FB:1).
    max_motor_speed : float
        0x6080, in the unit of the drive's ``scaling.max_speed_unit`` (rpm at the motor by default).
    overspeed_factor : float
        The drive faults beyond this multiple of 0x6080.
    position_limits : tuple of int
        0x607D:1, 0x607D:2 in increments; min >= max switches them off (the EDS default 0, 0).
    following_error_window : int
        0x6065 in increments (0xFFFFFFFF = off).
    following_error_timeout : float
        s, 0x6066.
    target_velocity : int
        0x60FF in increments/s (CSV; the master keeps it 0 and sends the velocity in 0x60B1).
    interpolation_period : float
        s, 0x60C2 (value x 10^index).
    standstill_velocity : float
        rad/s at the crank below which a quick stop is complete.
    quick_stop_margin : float
        s added to v/deceleration before a quick stop is forced to end with the brake.
    """

    max_torque_per_mille: int = 2000
    quick_stop_deceleration: float = 1.0e6
    mode_of_operation: int = 0
    brake_torque: float = 80.0
    velocity_gain: float = 15.0
    velocity_integral_gain: float = 300.0
    position_gain: float = 20.0
    max_motor_speed: float = 3000.0
    overspeed_factor: float = 1.2
    position_limits: tuple = (0, 0)
    following_error_window: int = FOLLOWING_ERROR_OFF
    following_error_timeout: float = 0.01
    target_velocity: int = 0
    interpolation_period: float = 0.001
    standstill_velocity: float = 0.02
    quick_stop_margin: float = 0.5
    interpolation_raw: tuple = field(default=(1, -3), repr=False)
    quick_stop_option: int = 2          # 0x605A
    disable_operation_option: int = 0   # 0x605C
    halt_option: int = 1                # 0x605D
    fault_reaction_option: int = 0      # 0x605E
    profile_deceleration: float = 0.0   # 0x6084 in acceleration units (0: the 0x6085 ramp)
    homing_method: int = 0              # 0x6098 (35, 37: on the current position)
    home_offset: int = 0                # 0x607C, position units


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
        self.mode_display = 0                      # 0x6061, the mode in effect
        self.error_code = 0
        self.error_register = 0
        self.fault_causes: set[int] = set()       # error codes whose cause is still present
        self.pending_emcy: list[int] = []         # faults the drive raised itself, to be sent
        self.applied_torque = 0.0                  # N*m at the crank this cycle
        self.command = RxCommand()                 # latest RPDO values, applied at the next SYNC
        self.controlword = 0
        self.following_error = 0                   # 0x60F4, increments
        self.position_demand = 0                   # increments, after the software limits
        self.velocity_demand = 0.0                 # rad/s at the crank
        self._previous_controlword = 0
        self._held_angle: float | None = initial_crank_angle
        self._plant = make_plant(initial_crank_angle, 0.0)
        self._ramp: dict | None = None            # a stop in progress (quick stop, halt, disable, fault)
        self.polarity_reversed = False             # 0x607E reverses position and velocity as reported
        self.warning = False                       # statusword bit 7
        self.internal_limit = False                # statusword bit 11
        self.halted = False                        # halt / quick stop 5-6 at standstill: statusword bit 10
        self.homing_attained = False               # homing mode: statusword bits 12 and 10
        self.homing_error = False                  # homing mode: statusword bit 13
        self._integral = 0.0                       # N*m, the velocity loop's integral
        self._demand_clamped = 0                   # +1 / -1 while 0x6080 clamps the velocity demand
        self._following_since: float | None = None
        self._time = 0.0

    @property
    def target_torque(self) -> int:
        """0x6071 of the latest RPDO, per mille."""
        return self.command.target_torque

    # -- inputs ---------------------------------------------------------------------------
    def write_rpdo(self, controlword: int, target_torque: int | RxCommand):
        """The latest RPDOs (applied at the next SYNC): the controlword and either the CST
        target torque (per mille) or the full :class:`RxCommand`."""
        self.controlword = controlword
        self.command = target_torque if isinstance(target_torque, RxCommand) else RxCommand(target_torque=target_torque)

    def write_object(self, index: int, subindex: int, value: int) -> bool:
        """An SDO write of a drive-profile object (raw value in the EDS's units). False if the
        object is not one the drive law uses (the caller just stores it)."""
        config, scaling = self.config, self.scaling
        plain = _PLAIN_OBJECTS.get((index, subindex)) or _PLAIN_OBJECTS.get((index, None))
        if plain is not None:
            name, convert = plain
            setattr(config, name, convert(value))
        elif index == 0x60F9 and subindex == 1:
            integral_time = config.velocity_gain / config.velocity_integral_gain if config.velocity_integral_gain else 0.0
            config.velocity_gain = value * 1e-6 * scaling.gear_ratio ** 2
            config.velocity_integral_gain = config.velocity_gain / integral_time if integral_time else 0.0
        elif index == 0x60F9 and subindex == 2:
            config.velocity_integral_gain = config.velocity_gain / (value * 1e-6) if value else 0.0
        elif index == 0x607D and subindex in (1, 2):
            low, high = config.position_limits
            config.position_limits = (value, high) if subindex == 1 else (low, value)
        elif index == 0x60C2 and subindex in (1, 2):
            mantissa, exponent = config.interpolation_raw
            config.interpolation_raw = (value, exponent) if subindex == 1 else (mantissa, value)
            config.interpolation_period = config.interpolation_raw[0] * 10.0 ** config.interpolation_raw[1]
        else:
            return False
        return True

    def read_object(self, index: int, subindex: int = 0) -> int | None:
        """Live values of the drive (None: the stored object value applies)."""
        live = {0x603F: self.error_code, 0x1001: self.error_register, 0x6041: self.statusword(),
                0x6061: self.mode_display, 0x60F4: self.following_error,
                0x6064: self._position_actual()}
        return live.get(index)

    def raise_fault(self, error_code: int, persistent: bool = False):
        """Enter Fault reaction active -> Fault with ``error_code`` (0x603F).

        ``persistent``: the cause stays until :meth:`clear_fault_cause` (a fault reset is refused).
        """
        if self.state not in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
            powered = self.state in POWERED
            self.state = DriveState.FAULT_REACTION_ACTIVE
            kind = {1: "slow", 2: "quick"}.get(self.config.fault_reaction_option)
            if kind and powered:                   # 0x605E 1/2: brake the motion under control first
                self._start_ramp("fault", kind, DriveState.FAULT)
            else:
                self._ramp = None
                self.applied_torque = 0.0          # 0x605E 0: the reaction removes torque at once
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

    def take_emcy(self) -> list[int]:
        """Error codes of the faults the drive raised by itself since the last call (to send as EMCY)."""
        codes, self.pending_emcy = self.pending_emcy, []
        return codes

    def raise_warning(self, active: bool = True):
        """A warning condition (statusword bit 7): the drive keeps operating."""
        self.warning = active

    def statusword(self) -> int:
        follows = self.state == DriveState.OPERATION_ENABLED and self.mode_display in CYCLIC_MODES and not self.halted
        word = statusword_for(self.state, follows, warning=self.warning, target_reached=self.halted,
                              internal_limit=self.internal_limit)
        if self.mode_display == HOMING_MODE:
            word |= (0x1400 if self.homing_attained else 0) | (0x2000 if self.homing_error else 0)
        return word

    def step_state(self):
        """A controlword written by SDO (pre-operational: no SYNC, so no time passes): the state
        transition and homing at once."""
        before = self.state
        self.state = drive_transition(self.state, self.controlword, self._previous_controlword,
                                      self.fault_cause_present)
        if self.safe_torque_off and self.state == DriveState.OPERATION_ENABLED and before != self.state:
            self.state = before
        if self.state != DriveState.OPERATION_ENABLED and self.mode_display != self.config.mode_of_operation:
            self.mode_display = self.config.mode_of_operation
        self._homing_step()
        self._previous_controlword = self.controlword

    def _homing_step(self):
        """Homing mode, Operation enabled, a rising bit 4: methods 35/37 take the current position as
        the home offset 0x607C (no motion); other methods are a homing error here."""
        start = self.controlword & 0x10 and not self._previous_controlword & 0x10
        if self.mode_display != HOMING_MODE or self.state != DriveState.OPERATION_ENABLED or not start:
            return
        if self.config.homing_method in (35, 37):
            delta = self.config.home_offset - self._position_actual()
            self.position_offset += -delta if self.polarity_reversed else delta
            self.homing_attained, self.homing_error = True, False
        else:
            self.homing_attained, self.homing_error = False, True

    @property
    def fault_cause_present(self) -> bool:
        return bool(self.fault_causes)

    # -- state ----------------------------------------------------------------------------
    @property
    def brake_engaged(self) -> bool:
        return self.state not in POWERED and not (self._ramp and self._ramp["purpose"] == "fault")

    @property
    def crank_angle(self) -> float:
        return self._held_angle if self._held_angle is not None else self._plant.crank_angle

    @property
    def crank_velocity(self) -> float:
        return 0.0 if self._held_angle is not None else self._plant.crank_velocity

    @property
    def max_crank_speed(self) -> float:
        """rad/s at the crank of 0x6080."""
        return self.scaling.crank_max_speed(self.config.max_motor_speed)

    # -- the SYNC step ----------------------------------------------------------------------
    def sync(self, dt: float) -> tuple[Tpdo1, Tpdo2]:
        """Apply the latest RPDO, advance the drive and the plant by ``dt`` s, sample the TPDOs."""
        self._time += dt
        if self.state == DriveState.FAULT_REACTION_ACTIVE and self._ramp is None:
            self.state = DriveState.FAULT        # reaction: power stage off, brake on
        before = self.state
        self.state = drive_transition(self.state, self.controlword, self._previous_controlword,
                                      self.fault_cause_present)
        self._previous_controlword = self.controlword
        self._apply_options(before)
        if self.safe_torque_off and self.state == DriveState.OPERATION_ENABLED and before != self.state:
            self.state = before                  # STO: the power stage cannot be enabled
        if before == DriveState.FAULT and self.state != DriveState.FAULT:
            self.error_code, self.error_register = 0, 0
        if self.state != DriveState.OPERATION_ENABLED and self.mode_display != self.config.mode_of_operation:
            self.mode_display = self.config.mode_of_operation     # mode switch with the power stage off
        if self.state == DriveState.OPERATION_ENABLED and before != self.state:
            self._integral, self._following_since = 0.0, None       # the loops start afresh
        torque = self._torque(dt)
        self._advance(torque, dt)
        self._supervise(dt)
        return self._sample()

    def _apply_options(self, before: DriveState):
        """What the transition just taken means under the option codes (the ramps they start)."""
        config = self.config
        if self.state == DriveState.QUICK_STOP_ACTIVE and before != DriveState.QUICK_STOP_ACTIVE:
            option = config.quick_stop_option
            if option == 0:
                self.state, self._ramp = DriveState.SWITCH_ON_DISABLED, None   # power off at once
            else:
                then = DriveState.QUICK_STOP_ACTIVE if option in (5, 6) else DriveState.SWITCH_ON_DISABLED
                self._start_ramp("quick_stop", "slow" if option in (1, 5) else "quick", then)
        elif before == DriveState.OPERATION_ENABLED and self.state == DriveState.SWITCHED_ON \
                and config.disable_operation_option == 1:
            self.state = DriveState.OPERATION_ENABLED      # 0x605C 1: slow down first, then disable
            if not (self._ramp and self._ramp["purpose"] == "disable"):
                self._start_ramp("disable", "slow", DriveState.SWITCHED_ON)
        elif self.state == DriveState.OPERATION_ENABLED:
            halt = bool(self.controlword & CW_HALT)
            ramping = self._ramp and self._ramp["purpose"] == "halt"
            if halt and not ramping and before == DriveState.OPERATION_ENABLED:
                self._start_ramp("halt", "quick" if config.halt_option == 2 else "slow", DriveState.OPERATION_ENABLED)
            elif not halt and ramping:
                self._ramp, self.halted, self._integral = None, False, 0.0       # the command takes over again
        if self.state not in (DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE,
                              DriveState.FAULT_REACTION_ACTIVE):
            self._ramp, self.halted = None, False

    def _torque(self, dt: float) -> float:
        limit = abs(self.scaling.crank_torque(self.config.max_torque_per_mille))
        self.internal_limit = False
        if self._ramp is not None:
            return self._clamp(self._ramp_torque(dt), limit)
        if self.state == DriveState.OPERATION_ENABLED:
            mode = self.mode_display
            if mode == MODE_CYCLIC_SYNCHRONOUS_TORQUE:
                return self._torque_mode(limit)
            if mode in (MODE_CYCLIC_SYNCHRONOUS_POSITION, MODE_CYCLIC_SYNCHRONOUS_VELOCITY):
                return self._velocity_loop(self._velocity_demand(mode), limit, dt,
                                           self.scaling.crank_torque(self.command.torque_offset))
            return 0.0
        return 0.0

    def _clamp(self, torque: float, limit: float) -> float:
        if abs(torque) > limit:
            self.internal_limit = True             # statusword bit 11: 0x6072 acting
            return math.copysign(limit, torque)
        return torque

    def _torque_mode(self, limit: float) -> float:
        command = self.command
        return self._clamp(self.scaling.crank_torque(command.target_torque + command.torque_offset), limit)

    def _velocity_demand(self, mode: int) -> float:
        increments = self.scaling.increments_per_crank_rad
        velocity_units = self.scaling.velocity_units_per_crank_rad_s
        command = self.command
        velocity_offset = command.velocity_offset
        if mode == MODE_CYCLIC_SYNCHRONOUS_POSITION:
            target = command.target_position
            low, high = self.config.position_limits
            if low < high and not low <= target <= high:
                target = min(high, max(low, target))
                # At a software limit the feed-forward must not push past it.
                if (target == high and velocity_offset > 0) or (target == low and velocity_offset < 0):
                    velocity_offset = 0
            self.position_demand = target
            self.following_error = wrap_int32(target - self._position_actual())
            demand = self.config.position_gain * self.following_error / increments + velocity_offset / velocity_units
        else:
            demand = (self.config.target_velocity + velocity_offset) / velocity_units
        speed = self.max_crank_speed
        self.velocity_demand = max(-speed, min(speed, demand))
        self._demand_clamped = (demand > speed) - (demand < -speed)
        self.internal_limit = bool(self._demand_clamped)   # statusword bit 11: 0x6080 acting
        return self.velocity_demand

    def _velocity_loop(self, demand: float, limit: float, dt: float, feedforward: float) -> float:
        config = self.config
        error = demand - self.crank_velocity
        unclamped = config.velocity_gain * error + self._integral + feedforward
        torque = max(-limit, min(limit, unclamped))
        if torque != unclamped:
            self.internal_limit = True             # statusword bit 11: 0x6072 acting
        # Conditional integration: the integral holds while the torque clamp, or the 0x6080 clamp
        # of the demand, binds in the error's direction (no wind-up on a runaway demand).
        torque_free = torque == unclamped or (unclamped > limit) != (error > 0.0)
        demand_free = not self._demand_clamped or (self._demand_clamped > 0) != (error > 0.0)
        if torque_free and demand_free:
            self._integral += config.velocity_integral_gain * error * dt
        return torque

    def _start_ramp(self, purpose: str, kind: str, then: DriveState):
        """Ramp the velocity reference to zero at the quick-stop (0x6085) or slow-down (0x6084)
        deceleration; at standstill (or after v/deceleration + margin) go to ``then``, holding at
        standstill with the power stage on when ``then`` is powered."""
        config = self.config
        raw = config.profile_deceleration if kind == "slow" and config.profile_deceleration > 0 \
            else config.quick_stop_deceleration
        deceleration = raw / self.scaling.acceleration_units_per_crank_rad_s2
        velocity = self.crank_velocity
        self._ramp = dict(purpose=purpose, then=then, velocity=velocity, deceleration=deceleration, integral=0.0,
                          deadline=self._time + abs(velocity) / deceleration + config.quick_stop_margin)

    def _ramp_torque(self, dt: float) -> float:
        ramp, config = self._ramp, self.config
        reference = max(0.0, abs(ramp["velocity"]) - ramp["deceleration"] * dt)
        ramp["velocity"] = math.copysign(reference, ramp["velocity"])
        error = ramp["velocity"] - self.crank_velocity
        ramp["integral"] += error * dt
        torque = config.velocity_gain * error + config.velocity_integral_gain * ramp["integral"]
        stopped = (reference == 0.0 and abs(self.crank_velocity) < config.standstill_velocity) \
            or self._time >= ramp["deadline"]
        if not stopped:
            return torque
        if ramp["then"] in POWERED:                # hold at standstill, power stage on
            self.state = ramp["then"]
            # Bit 10: the halt, or a quick stop that stays in Quick stop active (0x605A 5/6), is
            # finished and the drive is halted (CiA 402).
            self.halted = ramp["purpose"] == "halt" or ramp["then"] == DriveState.QUICK_STOP_ACTIVE
            return torque
        self.state, self._ramp, self.halted = ramp["then"], None, False
        return 0.0

    def _advance(self, torque: float, dt: float):
        self.applied_torque = torque
        if not self.brake_engaged:
            if self._held_angle is not None:                # brake released: start from rest
                self._plant = self.make_plant(self._held_angle, 0.0)
                self._held_angle = None
            self._plant.step_held(torque, dt, external_torque=self.external_torque)
            return
        if self._held_angle is not None:
            return
        velocity = self._plant.crank_velocity
        braking = -math.copysign(self.config.brake_torque, velocity)
        self._plant.step_held(0.0, dt, external_torque=self.external_torque + braking)
        if self._plant.crank_velocity * velocity <= 0.0:    # came to rest within the step: hold
            self._held_angle = self._plant.crank_angle

    def _supervise(self, dt: float):
        """The drive's own limits: software position limits, over-speed, following error."""
        if self.state not in POWERED:
            self._following_since = None
            return
        config = self.config
        low, high = config.position_limits
        if low < high and not low <= self._position_actual() <= high:
            self._fault(EMCY_POSITION_LIMIT)
        elif abs(self.crank_velocity) > config.overspeed_factor * self.max_crank_speed:
            self._fault(EMCY_OVER_SPEED)
        elif (self.state == DriveState.OPERATION_ENABLED and self.mode_display == MODE_CYCLIC_SYNCHRONOUS_POSITION
              and config.following_error_window != FOLLOWING_ERROR_OFF
              and abs(self.following_error) > config.following_error_window):
            if self._following_since is None:
                self._following_since = self._time
            if self._time - self._following_since >= config.following_error_timeout:
                self._fault(EMCY_FOLLOWING_ERROR)
        else:
            self._following_since = None

    def _fault(self, code: int):
        self.raise_fault(code)
        self.pending_emcy.append(code)
        self._following_since = None

    def _position_actual(self) -> int:
        position = round(self.scaling.position_increments(self.crank_angle)) + self.position_offset
        if self.polarity_reversed:                 # 0x607E against the motor's mounting
            position = 2 * self.scaling.position_zero - position
        return wrap_int32(position)

    def _sample(self) -> tuple[Tpdo1, Tpdo2]:
        velocity = round(self.scaling.velocity_increments(self.crank_velocity))
        return (Tpdo1(self.statusword(), self._position_actual(),
                      self.scaling.torque_per_mille(self.applied_torque + self.torque_actual_offset)),
                Tpdo2(-velocity if self.polarity_reversed else velocity, self.error_code, self.mode_display))
