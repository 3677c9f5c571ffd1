"""The simulated-plant backend: the master's cycle drives an emulated drive (:class:`DriveModel`,
same state machine, brake and plant as the CAN emulator) directly, without CAN.

No frames exist, so the communication faults (heartbeats, SYNC, bus) cannot occur here; the
master's motion supervision, state machine and unit conversions run unchanged.
"""
from __future__ import annotations

import time

from .can_link import Feedback, LinkSettings, drive_objects
from .drive_model import DriveModel
from .pdo import NMT_OPERATIONAL, RxCommand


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
        """The objects the CAN master writes by SDO, written into the model directly."""
        crank_angle = self.model.scaling.crank_angle(self.model.read_object(0x6064))
        for index, subindex, value in drive_objects(self.settings, self.model.scaling, crank_angle):
            self.model.write_object(index, subindex, value)

    def exchange(self, controlword: int, command: RxCommand | int, now: float):
        self.model.write_rpdo(controlword, command)
        tpdo1, tpdo2 = self.model.sync(self.cycle_period)
        self._fresh = Feedback(tpdo1, tpdo2, now)

    def take_feedback(self) -> Feedback | None:
        fresh, self._fresh = self._fresh, None
        return fresh

    def take_events(self) -> list:
        """The faults the drive raised itself (following error, limits), as the EMCY would say."""
        return [("emcy", code, self.model.error_register or 0x01) for code in self.model.take_emcy()]

    def drive_heartbeat_age(self, now: float) -> float:
        return 0.0
