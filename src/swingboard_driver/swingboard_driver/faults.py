"""Latched driver faults: bit codes (= BoardState.FAULT_*), texts, reactions and history.

A fault latches on its first occurrence with a text naming the measured value and the limit.
It is cleared only by an explicit recover, and only once its cause is gone.
"""
from __future__ import annotations

import collections
import enum
from dataclasses import dataclass, field


class Fault(enum.IntFlag):
    """Driver fault bits (values = swingboard_msgs/BoardState FAULT_*)."""

    DRIVE_HEARTBEAT_LOST = 1
    MASTER_HEARTBEAT_LOST = 2
    SYNC_LOST = 4
    EMCY = 8
    BUS_ERROR = 16
    STALE_FEEDBACK = 32
    OVER_SPEED = 64
    OVER_TORQUE = 128
    FOLLOWING_ERROR = 256
    ENABLE_TIMEOUT = 512
    DRIVE_FAULT = 1024


class Reaction(enum.Enum):
    """What the master commands when a fault latches."""

    DISABLE = "disable"          # zero torque, power stage off at once (brake holds)
    QUICK_STOP = "quick_stop"    # the drive ramps to standstill (0x6085), then disables


# Motion faults with a healthy drive and bus: let the drive brake the motion under control.
REACTIONS = {Fault.OVER_SPEED: Reaction.QUICK_STOP, Fault.FOLLOWING_ERROR: Reaction.QUICK_STOP}

# CiA 301 / CiA 402 EMCY codes the bed's drive sends (and the emulated drive models).
EMCY_HEARTBEAT = 0x8130        # life guard / heartbeat error (the master's heartbeat stopped)
EMCY_RPDO_TIMEOUT = 0x8250     # RPDO deadline (event timer) expired
EMCY_SYNC_LOST = 0x8700        # SYNC controller: no SYNC within the expected period
EMCY_PDO_LENGTH = 0x8210       # PDO not processed due to length error
EMCY_DESCRIPTIONS = {
    0x0000: "error reset / no error",
    0x2310: "continuous over-current",
    0x3210: "DC link over-voltage",
    0x4310: "drive over-temperature",
    0x5441: "safe torque off active",
    0x7121: "motor blocked",
    EMCY_PDO_LENGTH: "PDO length error",
    EMCY_HEARTBEAT: "heartbeat (life guard) error",
    EMCY_RPDO_TIMEOUT: "RPDO timeout",
    EMCY_SYNC_LOST: "SYNC lost",
    0x8400: "motor over-speed (beyond 0x6080)",
    0x8611: "following error",
    0x8612: "software position limit (0x607D)",
}


def describe_emcy(code: int) -> str:
    """Short text of an EMCY error code."""
    return EMCY_DESCRIPTIONS.get(code) or EMCY_DESCRIPTIONS.get(code & 0xFF00, "manufacturer-specific")


@dataclass
class FaultRecord:
    fault: Fault
    text: str
    since: float          # monotonic s when it latched
    count: int = 1


@dataclass
class FaultLatch:
    """The set of latched faults and a bounded history of fault events."""

    history_length: int = 50
    active: dict = field(default_factory=dict)            # Fault -> FaultRecord
    history: collections.deque = field(default=None)

    def __post_init__(self):
        self.history = collections.deque(maxlen=self.history_length)

    @property
    def flags(self) -> int:
        return int(sum(self.active))

    def __bool__(self):
        return bool(self.active)

    def latch(self, fault: Fault, text: str, now: float) -> bool:
        """Latch ``fault``; returns True if it was not latched before (a new event)."""
        record = self.active.get(fault)
        if record is not None:
            record.count += 1
            return False
        self.active[fault] = FaultRecord(fault, text, now)
        self.history.append((now, "latched", fault.name, text))
        return True

    def clear(self, fault: Fault, now: float):
        if self.active.pop(fault, None) is not None:
            self.history.append((now, "cleared", fault.name, ""))

    def texts(self) -> list[str]:
        return [f"{record.fault.name.lower()}: {record.text}" for record in self.active.values()]

    def reaction(self) -> Reaction | None:
        """The strongest reaction of the latched faults (DISABLE wins over QUICK_STOP)."""
        if not self.active:
            return None
        if all(REACTIONS.get(fault) == Reaction.QUICK_STOP for fault in self.active):
            return Reaction.QUICK_STOP
        return Reaction.DISABLE
