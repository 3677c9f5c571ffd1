"""CiA 402 power state machine: statusword decoding, controlword commands, a non-blocking master
step toward a target state, and the drive-side transitions (used by the emulated drive).

Statusword masks are canopen's ``profiles.p402.State402.SW_MASK``. Unlike
``BaseNode402.state = ...`` (which blocks for up to ~0.8 s), :class:`PowerStateMachine.step`
returns one controlword per cycle and never waits. The halt bit (8) is never set: in the bed's
cyclic synchronous modes (CSP, CSV, CST) halting is a quick stop, and setting it during a mode
change is a known source of unexpected motion.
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


def statusword_for(state: DriveState, follows_command: bool = False) -> int:
    """The statusword a drive reports in ``state`` (remote bit set, bit 12 in cyclic operation)."""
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
    return base | SW_REMOTE


class Target(enum.Enum):
    """Where the master wants the drive."""

    SWITCH_ON_DISABLED = "switch_on_disabled"   # power stage off, voltage off (brake holds)
    SWITCHED_ON = "switched_on"                 # power stage off, ready to enable at once (brake holds)
    OPERATION_ENABLED = "operation_enabled"     # torque follows the target torque
    QUICK_STOP = "quick_stop"                   # ramp to standstill (0x6085), then switch on disabled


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
}


class PowerStateMachine:
    """Master side: one controlword per cycle toward a target state, never blocking.

    A fault reset is a rising edge of controlword bit 7: after :meth:`request_fault_reset`, the
    next cycles send bit 7 low once, then high for ``reset_pulse_cycles``, then low again.
    """

    def __init__(self, reset_pulse_cycles: int = 5):
        self.reset_pulse_cycles = reset_pulse_cycles
        self._reset_phase: int | None = None

    def request_fault_reset(self):
        """Start a fault-reset pulse (acts only while the drive is in Fault)."""
        self._reset_phase = 0

    @property
    def fault_reset_pending(self) -> bool:
        return self._reset_phase is not None

    def step(self, state: DriveState, target: Target) -> int:
        """The controlword for this cycle, given the drive's reported state and the target."""
        if self._reset_phase is not None:
            phase = self._reset_phase
            if phase == 0 and state not in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
                self._reset_phase = None           # nothing to reset
            else:
                self._reset_phase = phase + 1 if phase < self.reset_pulse_cycles else None
                return CW_FAULT_RESET if phase > 0 else CW_DISABLE_VOLTAGE
        return _STEP.get(target, {}).get(state, CW_DISABLE_VOLTAGE)


def drive_transition(state: DriveState, controlword: int, previous_controlword: int,
                     fault_cause_present: bool = False) -> DriveState:
    """Drive side: the state after a controlword (CiA 402 transitions 2-12, 15, 16 excluded).

    Quick stop active is left by the drive itself (quick-stop option 2) or by disable voltage.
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
