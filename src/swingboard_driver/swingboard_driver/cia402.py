"""CiA 402 power state machine: statusword decoding, controlword commands, a non-blocking master
step toward a target state, and the drive-side transitions (used by the emulated drive).

Statusword masks are canopen's ``profiles.p402.State402.SW_MASK``. Unlike
``BaseNode402.state = ...`` (which blocks for up to ~0.8 s), :class:`PowerStateMachine.step`
returns one controlword per cycle and never waits. The halt bit (8) is set only in Operation
enabled, toward :attr:`Target.HALT` (the drive stops on its 0x605D ramp and holds with the power
stage on), never during a mode change, where it is a known source of unexpected motion (the bed's cyclic
synchronous modes are CSP, CSV and CST).

A fault reset is sent only from Fault (CiA 402 transition 15): while the drive is in Fault
reaction active the master waits, at most ``fault_reaction_timeout`` s, then reports the reset
as failed (:attr:`PowerStateMachine.reset_outcome`). The machine takes ``now`` (s) and keeps no
clock of its own.

Quick stop active is left by disable voltage (transition 12) once the quick stop is finished:
a drive with quick-stop option 1/2 (0x605A) goes to Switch on disabled by itself at standstill, one
with option 5/6 stays in Quick stop active, powered, and sets statusword bit 10 (target reached)
when the quick stop is finished and the drive is halted (CiA 402). The master sends quick stop
while the ramp runs and disable voltage once bit 10 says it is finished, or once the drive has been
in Quick stop active ``quick_stop_timeout`` s (a drive that never reports it): every stop the
master asks for ends with the power stage off and the brake holding (Category 1: a controlled stop,
then the power removed). Transition 16 (Quick stop active -> Operation enabled, options 5-8) is
optional in CiA 402 and never used: the master re-enables from Switch on disabled.
"""
from __future__ import annotations

import enum

from canopen.profiles.p402 import State402


class DriveState(enum.IntEnum):
    """CiA 402 power states (values = BoardState.DRIVE_*)."""

    NOT_READY_TO_SWITCH_ON = 0
    SWITCH_ON_DISABLED = 1
    READY_TO_SWITCH_ON = 2
    SWITCHED_ON = 3
    OPERATION_ENABLED = 4
    QUICK_STOP_ACTIVE = 5
    FAULT_REACTION_ACTIVE = 6
    FAULT = 7
    UNKNOWN = 255


_P402_NAMES = {
    DriveState.NOT_READY_TO_SWITCH_ON: "NOT READY TO SWITCH ON",
    DriveState.SWITCH_ON_DISABLED: "SWITCH ON DISABLED",
    DriveState.READY_TO_SWITCH_ON: "READY TO SWITCH ON",
    DriveState.SWITCHED_ON: "SWITCHED ON",
    DriveState.OPERATION_ENABLED: "OPERATION ENABLED",
    DriveState.QUICK_STOP_ACTIVE: "QUICK STOP ACTIVE",
    DriveState.FAULT_REACTION_ACTIVE: "FAULT REACTION ACTIVE",
    DriveState.FAULT: "FAULT",
}
# Fault reaction active must be tested before fault (its mask includes the fault pattern).
_DECODE_ORDER = [DriveState.FAULT_REACTION_ACTIVE, DriveState.FAULT, DriveState.NOT_READY_TO_SWITCH_ON,
                 DriveState.SWITCH_ON_DISABLED, DriveState.READY_TO_SWITCH_ON, DriveState.SWITCHED_ON,
                 DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE]
_MASKS = [(state, *State402.SW_MASK[_P402_NAMES[state]]) for state in _DECODE_ORDER]

# Statusword bits.
SW_VOLTAGE_ENABLED = 1 << 4
SW_WARNING = 1 << 7
SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_INTERNAL_LIMIT = 1 << 11        # internal limit active (e.g. torque limited by 0x6072, speed by 0x6080)
SW_FOLLOWS_COMMAND = 1 << 12       # cyclic modes: the drive follows the command value

# Controlword commands (bit 7 = fault reset).
CW_DISABLE_VOLTAGE = State402.CW_DISABLE_VOLTAGE     # 0x00
CW_QUICK_STOP = State402.CW_QUICK_STOP               # 0x02
CW_SHUTDOWN = State402.CW_SHUTDOWN                   # 0x06
CW_SWITCH_ON = State402.CW_SWITCH_ON                 # 0x07 (= disable operation)
CW_ENABLE_OPERATION = State402.CW_OPERATION_ENABLED  # 0x0F
CW_FAULT_RESET = 0x80
CW_HALT = 0x100

# Modes of operation (0x6060 / 0x6061).
MODE_NONE = 0
MODE_CYCLIC_SYNCHRONOUS_POSITION = 8      # CSP: the drive closes position and velocity loops
MODE_CYCLIC_SYNCHRONOUS_VELOCITY = 9      # CSV: the drive closes the velocity loop
MODE_CYCLIC_SYNCHRONOUS_TORQUE = 10       # CST: the host closes every loop
CYCLIC_MODES = (MODE_CYCLIC_SYNCHRONOUS_POSITION, MODE_CYCLIC_SYNCHRONOUS_VELOCITY, MODE_CYCLIC_SYNCHRONOUS_TORQUE)
MODE_NAMES = {MODE_CYCLIC_SYNCHRONOUS_POSITION: "csp", MODE_CYCLIC_SYNCHRONOUS_VELOCITY: "csv",
              MODE_CYCLIC_SYNCHRONOUS_TORQUE: "cst"}
MODES_BY_NAME = {name: mode for mode, name in MODE_NAMES.items()}


def state_from_statusword(statusword: int) -> DriveState:
    """The power state a statusword reports (canopen's p402 masks)."""
    for state, mask, value in _MASKS:
        if statusword & mask == value:
            return state
    return DriveState.UNKNOWN


def statusword_for(state: DriveState, follows_command: bool = False, warning: bool = False,
                   target_reached: bool = False, internal_limit: bool = False) -> int:
    """The statusword a drive reports in ``state`` (remote bit set, bit 12 in cyclic operation,
    bit 7 warning, bit 10 target reached (halt: standstill), bit 11 internal limit active)."""
    base = {
        DriveState.NOT_READY_TO_SWITCH_ON: 0x00,
        DriveState.SWITCH_ON_DISABLED: 0x40,
        DriveState.READY_TO_SWITCH_ON: 0x21 | SW_VOLTAGE_ENABLED,
        DriveState.SWITCHED_ON: 0x23 | SW_VOLTAGE_ENABLED,
        DriveState.OPERATION_ENABLED: 0x27 | SW_VOLTAGE_ENABLED,
        DriveState.QUICK_STOP_ACTIVE: 0x07 | SW_VOLTAGE_ENABLED,
        DriveState.FAULT_REACTION_ACTIVE: 0x0F | SW_VOLTAGE_ENABLED,
        DriveState.FAULT: 0x08,
    }[state]
    if follows_command and state == DriveState.OPERATION_ENABLED:
        base |= SW_FOLLOWS_COMMAND
    if warning:
        base |= SW_WARNING
    if target_reached:
        base |= SW_TARGET_REACHED
    if internal_limit:
        base |= SW_INTERNAL_LIMIT
    return base | SW_REMOTE


class Target(enum.Enum):
    """Where the master wants the drive."""

    SWITCH_ON_DISABLED = "switch_on_disabled"   # power stage off, voltage off (brake holds)
    SWITCHED_ON = "switched_on"                 # power stage off, ready to enable at once (brake holds)
    OPERATION_ENABLED = "operation_enabled"     # torque follows the target torque
    QUICK_STOP = "quick_stop"                   # ramp to standstill (0x6085), then as 0x605A says
    HALT = "halt"                               # Operation enabled with bit 8: stop on 0x605D, hold powered


# Controlword to move one step from a state toward a target.
_STEP = {
    Target.OPERATION_ENABLED: {
        DriveState.SWITCH_ON_DISABLED: CW_SHUTDOWN,
        DriveState.READY_TO_SWITCH_ON: CW_SWITCH_ON,
        DriveState.SWITCHED_ON: CW_ENABLE_OPERATION,
        DriveState.OPERATION_ENABLED: CW_ENABLE_OPERATION,
        DriveState.QUICK_STOP_ACTIVE: CW_QUICK_STOP,   # let a quick stop finish first
    },
    Target.SWITCHED_ON: {
        DriveState.SWITCH_ON_DISABLED: CW_SHUTDOWN,
        DriveState.READY_TO_SWITCH_ON: CW_SWITCH_ON,
        DriveState.SWITCHED_ON: CW_SWITCH_ON,
        DriveState.OPERATION_ENABLED: CW_SWITCH_ON,    # disable operation: at once (0x605C = 0)
        DriveState.QUICK_STOP_ACTIVE: CW_DISABLE_VOLTAGE,
    },
    Target.QUICK_STOP: {
        DriveState.OPERATION_ENABLED: CW_QUICK_STOP,
        DriveState.QUICK_STOP_ACTIVE: CW_QUICK_STOP,
    },
    # Halt acts only in Operation enabled; elsewhere the power stage stays as it is (off).
    Target.HALT: {
        DriveState.SWITCH_ON_DISABLED: CW_SHUTDOWN,
        DriveState.READY_TO_SWITCH_ON: CW_SWITCH_ON,
        DriveState.SWITCHED_ON: CW_SWITCH_ON,
        DriveState.OPERATION_ENABLED: CW_ENABLE_OPERATION | CW_HALT,
        DriveState.QUICK_STOP_ACTIVE: CW_QUICK_STOP,
    },
}


class ResetOutcome(enum.Enum):
    """How the last fault reset ended."""

    PENDING = "pending"             # waiting for Fault (out of Fault reaction active), or pulsing
    SENT = "sent"                   # the rising edge of bit 7 was sent from Fault
    NOTHING_TO_RESET = "nothing"    # the drive was not in Fault (nor Fault reaction active)
    TIMEOUT = "timeout"             # still in Fault reaction active after fault_reaction_timeout


class PowerStateMachine:
    """Master side: one controlword per cycle toward a target state, never blocking.

    A fault reset is a rising edge of controlword bit 7, sent from Fault only: after
    :meth:`request_fault_reset` the machine waits while the drive is in Fault reaction active (at
    most ``fault_reaction_timeout`` s), then sends bit 7 low once and high for
    ``reset_pulse_time`` s (at least one cycle), then low again.

    Parameters
    ----------
    reset_pulse_time : float
        s, how long bit 7 is held high.
    fault_reaction_timeout : float
        s, how long a reset waits for the drive to leave Fault reaction active.
    quick_stop_timeout : float
        s, the floor of the bound on Quick stop active: the master sends disable voltage, though
        the drive has not reported the quick stop finished (statusword bit 10), only after
        ``max(quick_stop_timeout, speed / quick_stop_deceleration + quick_stop_margin)`` s there,
        speed being the largest crank speed (rad/s) seen there: never before the ramp could end.
    quick_stop_deceleration : float
        rad/s^2 at the crank, the quick-stop ramp the drive was given (0x6085); None = no
        ramp-derived bound (only ``quick_stop_timeout``).
    quick_stop_margin : float
        s added to the ramp's duration (the drive's velocity loop lags its ramp reference).
    """

    def __init__(self, reset_pulse_time: float = 0.005, fault_reaction_timeout: float = 1.0,
                 quick_stop_timeout: float = 2.0, quick_stop_deceleration: float | None = None,
                 quick_stop_margin: float = 0.5):
        self.reset_pulse_time = reset_pulse_time
        self.fault_reaction_timeout = fault_reaction_timeout
        self.quick_stop_timeout = quick_stop_timeout
        self.quick_stop_deceleration = quick_stop_deceleration
        self.quick_stop_margin = quick_stop_margin
        self._reset: dict | None = None
        self.reset_outcome: ResetOutcome | None = None
        self._quick_stop_since: float | None = None
        self._quick_stop_speed = 0.0             # rad/s, the largest crank speed in Quick stop active

    def request_fault_reset(self, now: float = 0.0):
        """Start a fault reset at ``now`` (s); it acts once the drive is in Fault."""
        self._reset = dict(requested=now, phase="wait", high_since=None)
        self.reset_outcome = ResetOutcome.PENDING

    @property
    def fault_reset_pending(self) -> bool:
        return self._reset is not None

    def step(self, state: DriveState, target: Target, now: float = 0.0, statusword: int = 0,
             crank_velocity: float = 0.0) -> int:
        """The controlword for this cycle, given the drive's reported state, the target, ``now`` (s),
        the statusword it came from (bit 10 in Quick stop active: the quick stop is finished) and
        the crank velocity it reported (rad/s; bounds how long a quick stop may take)."""
        if self._reset is not None:
            word = self._reset_step(state, now)
            if word is not None:
                return word
        if self._quick_stop_finished(state, statusword, now, crank_velocity):
            return CW_DISABLE_VOLTAGE              # transition 12: power stage off, the brake holds
        return _STEP.get(target, {}).get(state, CW_DISABLE_VOLTAGE)

    def _quick_stop_finished(self, state: DriveState, statusword: int, now: float,
                             crank_velocity: float = 0.0) -> bool:
        """In Quick stop active: the drive reports the quick stop finished (bit 10; options 5-8
        stay there), or it has been there longer than its ramp can take (:meth:`quick_stop_bound`)."""
        if state != DriveState.QUICK_STOP_ACTIVE:
            self._quick_stop_since, self._quick_stop_speed = None, 0.0
            return False
        if self._quick_stop_since is None:
            self._quick_stop_since = now
        self._quick_stop_speed = max(self._quick_stop_speed, abs(crank_velocity))
        return bool(statusword & SW_TARGET_REACHED) or now - self._quick_stop_since >= self.quick_stop_bound()

    def quick_stop_bound(self) -> float:
        """s in Quick stop active before disable voltage without bit 10: the ramp from the largest
        crank speed seen there at ``quick_stop_deceleration``, plus ``quick_stop_margin``, and never
        less than ``quick_stop_timeout`` (a drive that leaves by itself, options 1/2, or reports
        bit 10, options 5/6, is never cut by it; the floor keeps a stop that began near standstill,
        or a velocity reading that lags the drive by a cycle, from being cut after the margin)."""
        if not self.quick_stop_deceleration or self.quick_stop_deceleration <= 0.0:
            return self.quick_stop_timeout
        ramp = self._quick_stop_speed / self.quick_stop_deceleration + self.quick_stop_margin
        return max(self.quick_stop_timeout, ramp)

    def _reset_step(self, state: DriveState, now: float) -> int | None:
        reset = self._reset
        if reset["phase"] == "wait":
            if state == DriveState.FAULT_REACTION_ACTIVE:
                if now - reset["requested"] > self.fault_reaction_timeout:
                    self._reset, self.reset_outcome = None, ResetOutcome.TIMEOUT
                    return None
                return CW_DISABLE_VOLTAGE          # the drive ignores the controlword there
            if state != DriveState.FAULT:
                self._reset, self.reset_outcome = None, ResetOutcome.NOTHING_TO_RESET
                return None
            reset["phase"] = "low"
            return CW_DISABLE_VOLTAGE              # bit 7 low first: the next word is an edge
        if reset["phase"] == "low":
            reset["phase"], reset["high_since"] = "high", now
            return CW_FAULT_RESET
        if now - reset["high_since"] < self.reset_pulse_time and state == DriveState.FAULT:
            return CW_FAULT_RESET
        self._reset, self.reset_outcome = None, ResetOutcome.SENT
        return CW_DISABLE_VOLTAGE


def drive_transition(state: DriveState, controlword: int, previous_controlword: int,
                     fault_cause_present: bool = False) -> DriveState:
    """Drive side: the state after a controlword (CiA 402 transitions 2-12, 15, 16 excluded).

    Quick stop active is left by the drive itself (quick-stop options 1/2) or by disable voltage
    (transition 12; the drive model stays there at standstill with options 5/6).
    Fault is left only on a rising edge of bit 7 while no fault cause is present.
    """
    if state == DriveState.FAULT:
        rising = controlword & CW_FAULT_RESET and not previous_controlword & CW_FAULT_RESET
        return DriveState.SWITCH_ON_DISABLED if rising and not fault_cause_present else state
    if state in (DriveState.FAULT_REACTION_ACTIVE, DriveState.NOT_READY_TO_SWITCH_ON):
        return state
    if controlword & CW_FAULT_RESET:
        return state
    disable_voltage = controlword & 0x02 == 0
    quick_stop = controlword & 0x06 == 0x02
    shutdown = controlword & 0x07 == 0x06
    switch_on = controlword & 0x0F == 0x07
    enable = controlword & 0x0F == 0x0F
    if state == DriveState.QUICK_STOP_ACTIVE:
        return DriveState.SWITCH_ON_DISABLED if disable_voltage else state
    if disable_voltage:
        return DriveState.SWITCH_ON_DISABLED
    if quick_stop:
        return (DriveState.QUICK_STOP_ACTIVE if state == DriveState.OPERATION_ENABLED
                else DriveState.SWITCH_ON_DISABLED)
    if state == DriveState.SWITCH_ON_DISABLED:
        return DriveState.READY_TO_SWITCH_ON if shutdown else state
    if shutdown:
        return DriveState.READY_TO_SWITCH_ON
    if state == DriveState.READY_TO_SWITCH_ON:
        return DriveState.SWITCHED_ON if switch_on or enable else state
    if state == DriveState.SWITCHED_ON:
        return DriveState.OPERATION_ENABLED if enable else state
    if state == DriveState.OPERATION_ENABLED:
        return DriveState.SWITCHED_ON if switch_on else state
    return state


# -- EMCY classification (CiA 301 error register 0x1001, CiA 402 statusword bits 3 and 7) --------
SW_FAULT = 1 << 3


class EmcyClass(enum.Enum):
    """What an EMCY means for the master."""

    RESET = "reset"            # error code 0x0000: an error was reset (no error)
    WARNING = "warning"        # reported, not latched: the drive keeps operating
    FAULT = "fault"            # the drive is in Fault (reaction active): latched
    UNDECIDED = "undecided"    # error register set but the statusword does not say fault (yet)


def classify_emcy(code: int, register: int, statusword: int | None) -> EmcyClass:
    """Class of an EMCY from its error register and the drive's statusword.

    Parameters
    ----------
    code : int
        EMCY error code (0x603F).
    register : int
        The error register (0x1001) sent with it; 0 = no error present.
    statusword : int or None
        The statusword sampled after the EMCY (None: none yet).

    Returns
    -------
    EmcyClass
        RESET for code 0; WARNING when the register is 0, or the statusword shows no fault but
        the warning bit 7; FAULT when the statusword has the fault bit 3; UNDECIDED otherwise
        (the master waits for the next statusword, and latches when none decides in time).
    """
    if code == 0:
        return EmcyClass.RESET
    if register == 0:
        return EmcyClass.WARNING
    if statusword is None:
        return EmcyClass.UNDECIDED
    if statusword & SW_FAULT:
        return EmcyClass.FAULT
    if statusword & SW_WARNING:
        return EmcyClass.WARNING
    return EmcyClass.UNDECIDED
