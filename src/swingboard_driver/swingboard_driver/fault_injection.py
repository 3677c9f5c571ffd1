"""Fault injection into the simulated bed from outside the driver process (system tests, drills).

The driver serves ``/driver/inject_fault`` (swingboard_msgs/srv/InjectFault: the fault as one of
its ``FAULT_*`` constants, with its argument in ``emcy_code``, ``frames`` or ``patient_torque``)
only when it runs the ``sim_can`` backend and its ``fault_injection`` parameter is true.
:func:`request_command` turns such a request into one of the text commands below, which
:func:`apply` carries out (tests and drills may also use the text form directly):

    emcy CODE               the drive faults with EMCY CODE (hex like 0x8611 or decimal)
    stop_heartbeat          the drive's heartbeat producer stops
    drop FRAMES             the drive ignores/loses frames: rpdo | sync | tpdo | all
    send_error              every master send fails as on a bus-off (can.CanOperationError)
    patient_torque N        patient resistance, N*m at the crank (+ = counter-clockwise)
    clear                   every injected cause removed (latched faults stay until ~/recover)

No rclpy here: :func:`apply` works on the backend's emulator and bus objects.
"""
from __future__ import annotations

import math

from . import pdo


class InjectionError(ValueError):
    """A command that cannot be applied; the message says why in one line."""


def _frames(what: str, node_id: int) -> tuple[set[int], set[int]]:
    """COB-IDs the emulated drive drops on reception and on transmission for ``drop WHAT``."""
    receive = {"rpdo": {pdo.RPDO1_BASE + node_id}, "sync": {pdo.SYNC_COB_ID}}
    transmit = {"tpdo": {pdo.TPDO1_BASE + node_id, pdo.TPDO2_BASE + node_id}}
    if what == "all":
        return receive["rpdo"] | receive["sync"], transmit["tpdo"]
    if what in receive:
        return receive[what], set()
    if what in transmit:
        return set(), transmit[what]
    raise InjectionError(f"drop {what!r}: expected rpdo, sync, tpdo or all")


def _number(text: str, what: str) -> float:
    try:
        value = float(int(text, 0)) if text.lower().startswith("0x") else float(text)
    except ValueError:
        raise InjectionError(f"{what} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise InjectionError(f"{what} {text!r} is not finite")
    return value


# swingboard_msgs/srv/InjectFault constants (kept here so this module needs no message import).
FAULT_EMCY, FAULT_STOP_HEARTBEAT, FAULT_DROP_FRAMES, FAULT_SEND_ERROR, FAULT_PATIENT_TORQUE, FAULT_CLEAR = range(1, 7)
FRAMES = {1: "rpdo", 2: "sync", 3: "tpdo", 4: "all"}


def request_command(fault: int, emcy_code: int = 0, frames: int = 0, patient_torque: float = 0.0) -> str:
    """The text command of an InjectFault request (its ``fault`` enum and that fault's argument).

    Raises
    ------
    InjectionError
        Unknown ``fault``, or its argument missing / out of range.
    """
    if fault == FAULT_EMCY:
        if not 0 < emcy_code <= 0xFFFF:
            raise InjectionError(f"FAULT_EMCY needs emcy_code in 0x0001..0xFFFF, got {emcy_code:#x}")
        return f"emcy {emcy_code:#06x}"
    if fault == FAULT_STOP_HEARTBEAT:
        return "stop_heartbeat"
    if fault == FAULT_DROP_FRAMES:
        if frames not in FRAMES:
            raise InjectionError(f"FAULT_DROP_FRAMES needs frames FRAMES_RPDO/SYNC/TPDO/ALL (1-4), got {frames}")
        return f"drop {FRAMES[frames]}"
    if fault == FAULT_SEND_ERROR:
        return "send_error"
    if fault == FAULT_PATIENT_TORQUE:
        if not math.isfinite(patient_torque):
            raise InjectionError(f"FAULT_PATIENT_TORQUE needs a finite patient_torque, got {patient_torque}")
        return f"patient_torque {patient_torque!r}"
    if fault == FAULT_CLEAR:
        return "clear"
    raise InjectionError(f"unknown fault {fault}: expected one of the InjectFault FAULT_* constants (1-6)")


def apply(command: str, emulator, bus, node_id: int) -> str:
    """Apply one injection command to the emulated drive / instrumented bus; returns what was done.

    Raises
    ------
    InjectionError
        Unknown command, bad argument, or no emulated drive to inject into.
    """
    if emulator is None or bus is None:
        raise InjectionError("fault injection needs the sim_can backend (an emulated drive)")
    words = command.split()
    if not words:
        raise InjectionError("empty fault-injection command")
    verb, args = words[0].lower(), words[1:]
    if verb == "emcy" and len(args) == 1:
        code = int(_number(args[0], "EMCY code"))
        if not 0 < code <= 0xFFFF:
            raise InjectionError(f"EMCY code {args[0]} outside 0x0001..0xFFFF")
        emulator.inject_emcy(code)
        return f"drive faulted with EMCY 0x{code:04X}"
    if verb == "stop_heartbeat" and not args:
        emulator.heartbeat_enabled = False
        return "drive heartbeat stopped"
    if verb == "drop" and len(args) == 1:
        receive, transmit = _frames(args[0].lower(), node_id)
        emulator.drop_rx |= receive
        emulator.drop_tx |= transmit
        return f"dropping {args[0]} frames"
    if verb == "send_error" and not args:
        bus.fail_sends = True
        return "master sends fail (bus-off)"
    if verb == "patient_torque" and len(args) == 1:
        torque = _number(args[0], "patient torque")
        emulator.set_patient_torque(torque)
        return f"patient torque {torque:+.2f} N*m"
    if verb == "clear" and not args:
        emulator.heartbeat_enabled = True
        emulator.drop_rx.clear()
        emulator.drop_tx.clear()
        emulator.set_patient_torque(0.0)
        emulator.clear_fault_cause()
        bus.fail_sends = False
        return "injected causes cleared (latched faults stay until ~/recover)"
    raise InjectionError(f"unknown fault-injection command {command!r} "
                         "(emcy CODE | stop_heartbeat | drop rpdo|sync|tpdo|all | send_error | "
                         "patient_torque N | clear)")
