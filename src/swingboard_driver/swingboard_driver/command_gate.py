"""Which torque the driver may apply this cycle: the latest TorqueCommand only while it is fresh,
and only while a fresh SafetyStatus with level OK or WARN is present.

Fresh means: received less than ``timeout`` ago (monotonic clock), its stamp less than
``timeout`` old (wall clock), and for the safety status its sequence number changed within the
timeout (a monitor that repeats itself is dead). A dead safety monitor is a Category 0 stop.
A TorqueCommand whose torque is not finite counts as one with ``torque_off``.
ROS callbacks store plain tuples (atomic assignment); the cyclic thread evaluates them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .master import INHIBIT_COMMAND_STALE, INHIBIT_SAFETY_NOT_OK, INHIBIT_TORQUE_OFF, CycleInput

LEVEL_OK, LEVEL_WARN, LEVEL_STOP = 0, 1, 2
STOP_CATEGORY_1 = 1


@dataclass(frozen=True)
class GateSettings:
    command_timeout: float = 0.02     # s
    safety_timeout: float = 0.1       # s
    setpoint_timeout: float = 0.05    # s


class CommandGate:
    def __init__(self, settings: GateSettings):
        self.settings = settings
        self._command = None          # (torque, torque_off, received_monotonic, stamp_wall, angle, velocity, serial)
        self._serial = 0
        self._safety = None           # (level, stop_category, received, stamp, sequence_changed_at)
        self._setpoint = None         # (crank_angle, received, stamp)
        self._last_sequence = None

    def update_command(self, torque: float, received: float, stamp: float, torque_off: bool = False,
                       crank_angle_target: float | None = None, crank_velocity_feedforward: float = 0.0):
        """Store the latest TorqueCommand: torque (CST: the torque; CSP/CSV: the torque
        feed-forward), and for CSP the crank position target and its velocity (None / 0 when the
        command has none). A non-finite torque (NaN, inf) is a command to give no torque: it
        replaces the previous command (which must not stay fresh) as ``torque_off``."""
        if not math.isfinite(torque):
            torque, torque_off = 0.0, True
        if crank_angle_target is not None and not math.isfinite(crank_angle_target):
            crank_angle_target = None
        if not math.isfinite(crank_velocity_feedforward):
            crank_velocity_feedforward = 0.0
        self._serial += 1
        self._command = (torque, torque_off, received, stamp, crank_angle_target, crank_velocity_feedforward,
                         self._serial)

    def update_setpoint(self, crank_angle: float, received: float, stamp: float):
        self._setpoint = (crank_angle, received, stamp)

    def update_safety(self, level: int, stop_category: int, sequence: int, received: float, stamp: float):
        changed_at = received if sequence != self._last_sequence else (self._safety[4] if self._safety else None)
        self._last_sequence = sequence
        self._safety = (level, stop_category, received, stamp, changed_at)

    def evaluate(self, now: float, wall_now: float) -> CycleInput:
        """The cycle's input: torque, whether it may be applied, why not, and any stop request."""
        s = self.settings
        inhibit = 0
        stop_category = 0                                    # no fresh safety status = Cat 0
        safety = self._safety
        if safety is not None and safety[4] is not None and _fresh(safety[2], safety[3], now, wall_now,
                                                                   s.safety_timeout) \
                and now - safety[4] < s.safety_timeout:
            level, category = safety[0], safety[1]
            if level in (LEVEL_OK, LEVEL_WARN):
                stop_category = None
            else:
                stop_category = 1 if category == STOP_CATEGORY_1 else 0
        if stop_category is not None:
            inhibit |= INHIBIT_SAFETY_NOT_OK
        command = self._command
        torque, angle, velocity, serial, age = 0.0, None, 0.0, 0, 0.0
        if command is None or not _fresh(command[2], command[3], now, wall_now, s.command_timeout):
            inhibit |= INHIBIT_COMMAND_STALE
        elif command[1]:
            inhibit |= INHIBIT_TORQUE_OFF
        else:
            torque, angle, velocity, serial = command[0], command[4], command[5], command[6]
            age = max(0.0, wall_now - command[3])
        setpoint = self._setpoint
        setpoint_angle = setpoint[0] if setpoint is not None and _fresh(setpoint[1], setpoint[2], now, wall_now,
                                                                        s.setpoint_timeout) else None
        return CycleInput(torque=torque, torque_allowed=inhibit == 0, inhibit_flags=inhibit,
                          stop_category=stop_category, setpoint_crank_angle=setpoint_angle,
                          target_crank_angle=angle, target_crank_velocity=velocity, command_serial=serial,
                          command_age=age)


def _fresh(received: float, stamp: float, now: float, wall_now: float, timeout: float) -> bool:
    return now - received < timeout and -timeout < wall_now - stamp < timeout
