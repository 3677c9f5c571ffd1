"""The simulated-plant backend: the master's cycle drives an emulated drive (:class:`DriveModel`,
same state machine, brake and plant as the CAN emulator) directly, without CAN.

No frames exist, so the communication faults (heartbeats, SYNC, bus) cannot occur here; the
master's motion supervision, state machine and unit conversions run unchanged.
"""
from __future__ import annotations

import time

from .can_link import Feedback, LinkSettings
from .cia402 import MODE_CYCLIC_SYNCHRONOUS_TORQUE
from .drive_model import DriveModel
from .pdo import NMT_OPERATIONAL


class PlantLink:
    """A link whose "bus" is a direct call into the drive model, one SYNC per exchange."""

    simulated = True
    heartbeat_enabled = True
    drive_nmt_state = NMT_OPERATIONAL

    def __init__(self, model: DriveModel, settings: LinkSettings):
        self.model = model
        self.settings = settings
        self.cycle_period = settings.cycle_period
        self._fresh: Feedback | None = None
        self.frames_sent = self.frames_received = self.bits = 0

    def open(self):
        pass

    def close(self):
        pass

    def configure(self):
        """The settings the CAN master writes by SDO, written into the model directly."""
        config, scaling = self.model.config, self.model.scaling
        config.max_torque_per_mille = self.settings.max_torque_per_mille
        config.quick_stop_deceleration = scaling.crank_acceleration_to_increments(self.settings.quick_stop_deceleration)
        config.mode_of_operation = MODE_CYCLIC_SYNCHRONOUS_TORQUE

    def exchange(self, controlword: int, target_torque: int, now: float):
        self.model.write_rpdo(controlword, target_torque)
        tpdo1, tpdo2 = self.model.sync(self.cycle_period)
        self._fresh = Feedback(tpdo1, tpdo2, now)

    def take_feedback(self) -> Feedback | None:
        fresh, self._fresh = self._fresh, None
        return fresh

    def take_events(self) -> list:
        return []

    def drive_heartbeat_age(self, now: float) -> float:
        return 0.0
