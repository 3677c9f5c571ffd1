"""The master's CANopen link to the drive: bring-up by NMT and SDO, then the cyclic exchange
(RPDO1, RPDO2 then SYNC out, TPDOs/EMCY/heartbeat in) with no SDO after the bring-up.

Received frames are decoded in canopen's notifier thread into latest-value slots; the cyclic
thread takes them once per cycle. A frame of the wrong length is counted as malformed and never
used.
"""
from __future__ import annotations

import collections
import logging
import math
import threading
import time
from dataclasses import dataclass

import can
import canopen
from canopen.sdo.exceptions import SdoError

from . import pdo
from .cia402 import MODE_CYCLIC_SYNCHRONOUS_TORQUE
from .drive_model import FOLLOWING_ERROR_OFF
from .pdo import NMT_OPERATIONAL
from .realtime import make_current_thread_realtime
from .sync_bus import drain, pause_notifier, resume_notifier
from .units import DriveScaling

logger = logging.getLogger(__name__)


class LinkError(RuntimeError):
    """The drive could not be brought up (no boot-up, SDO abort, wrong drive)."""


@dataclass(frozen=True)
class LinkSettings:
    """What the master configures on the drive (SI unless the name says otherwise)."""

    drive_node_id: int = 2
    master_node_id: int = 1
    cycle_period: float = 0.001            # s, SYNC period (0x1006)
    drive_heartbeat_period: float = 0.05   # s, drive's producer heartbeat (0x1017)
    master_heartbeat_period: float = 0.05  # s, the master's heartbeat
    heartbeat_timeout_factor: float = 3.0  # lost after this many periods (0x1016 = factor x period)
    rpdo_deadline: float = 0.02            # s, RPDO1 event timer (deadline) on the drive (0x1400:5)
    max_torque_per_mille: int = 2000       # 0x6072
    quick_stop_deceleration: float = 4.0   # rad/s^2 at the crank (0x6085)
    max_crank_speed_rpm: float = 24.0      # crank rpm (0x6080 = x gear ratio, motor rpm)
    bootup_timeout: float = 2.0            # s
    sdo_timeout: float = 0.3               # s per SDO request
    mode: int = MODE_CYCLIC_SYNCHRONOUS_TORQUE   # 0x6060: 8 CSP, 9 CSV, 10 CST
    position_gain: float = 20.0            # 1/s, the drive's position loop (0x60FB:1)
    velocity_gain: float = 15.0            # N*m/(rad/s) at the crank, the drive's velocity loop (0x60F9:1)
    velocity_integral_time: float = 0.05   # s, its integral time (0x60F9:2; 0 = no integral)
    following_error_window: float = 0.0    # rad at the crank, CSP (0x6065; 0 = supervision off)
    following_error_timeout: float = 0.01  # s (0x6066)
    # (min, max) rad at the crank (0x607D), None = off, or a callable crank_angle -> (min, max) | None
    # evaluated at configure on the drive's actual position (limits from the board envelope).
    position_limits: object = None


def interpolation_period(period: float) -> tuple[int, int]:
    """0x60C2 (value, index) with value x 10^index = ``period`` s (value 1..255)."""
    for index in (-3, -4, -5, -6, -2, -1, 0):
        value = period / 10.0 ** index
        if abs(value - round(value)) < 1e-6 and 1 <= round(value) <= 255:
            return round(value), index
    raise ValueError(f"interpolation period {period} s cannot be written to 0x60C2")


def drive_objects(settings: LinkSettings, scaling: DriveScaling,
                  crank_angle: float | None = None) -> list[tuple[int, int, int]]:
    """The drive-law objects the master configures, as (index, subindex, raw value): limits,
    loop gains, supervision, the interpolation period and, last, the mode of operation. The CAN
    link writes them by SDO, the plant link into the drive model directly. ``crank_angle`` (rad,
    the drive's actual position) is needed when ``settings.position_limits`` is a callable."""
    s = settings
    increments = scaling.increments_per_crank_rad
    limits = s.position_limits(crank_angle) if callable(s.position_limits) else s.position_limits
    low, high = (0, 0) if limits is None else (round(limits[0] * increments), round(limits[1] * increments))
    window = round(s.following_error_window * increments) if s.following_error_window > 0 else FOLLOWING_ERROR_OFF
    value, index = interpolation_period(s.cycle_period)
    return [
        (0x6072, 0, s.max_torque_per_mille),
        (0x6080, 0, round(scaling.crank_rpm_to_motor_rpm(s.max_crank_speed_rpm))),
        (0x6085, 0, round(scaling.crank_acceleration_to_increments(s.quick_stop_deceleration))),
        (0x60FB, 1, round(s.position_gain * 1e3)),
        (0x60F9, 1, round(s.velocity_gain / scaling.gear_ratio ** 2 * 1e6)),
        (0x60F9, 2, round(s.velocity_integral_time * 1e6)),
        (0x6065, 0, window),
        (0x6066, 0, round(s.following_error_timeout * 1e3)),
        (0x607D, 1, low),
        (0x607D, 2, high),
        (0x60FF, 0, 0),
        (0x60C2, 1, value),
        (0x60C2, 2, index),
        (0x6060, 0, s.mode),
    ]


@dataclass
class Feedback:
    """One cycle's TPDOs (both answering the same SYNC)."""

    tpdo1: pdo.Tpdo1
    tpdo2: pdo.Tpdo2
    received_at: float


class CanOpenLink:
    """CANopen master side of one drive on a python-can bus."""

    simulated = False

    def __init__(self, bus: can.BusABC, eds_path: str, settings: LinkSettings, scaling: DriveScaling,
                 realtime_priority: int = 0, realtime_cpu: int = -1):
        self.realtime_priority = realtime_priority
        self.realtime_cpu = realtime_cpu
        self.bus = bus
        self.eds_path = eds_path
        self.settings = settings
        self.scaling = scaling
        self.network = canopen.Network(bus)
        self.node = canopen.RemoteNode(settings.drive_node_id, eds_path)
        self.network.add_node(self.node)
        self.node.sdo.RESPONSE_TIMEOUT = settings.sdo_timeout
        self.heartbeat_enabled = True         # fault injection: False = the master's heartbeat stops
        self._lock = threading.Lock()
        self._tpdo1: pdo.Tpdo1 | None = None
        self._tpdo2: pdo.Tpdo2 | None = None
        self._fresh: Feedback | None = None
        self._events: collections.deque = collections.deque(maxlen=100)
        self._bootup = threading.Event()
        self.drive_heartbeat_at: float | None = None
        self.drive_nmt_state: int | None = None
        self._last_master_heartbeat = 0.0
        self._lockstep_now: float | None = None    # simulated time of the present cycle, in lockstep
        self.frames_sent = 0
        self.frames_received = 0
        self.bits = 0
        node_id = settings.drive_node_id
        self._handlers = {pdo.TPDO1_BASE + node_id: self._on_tpdo1, pdo.TPDO2_BASE + node_id: self._on_tpdo2,
                          pdo.EMCY_BASE + node_id: self._on_emcy, pdo.HEARTBEAT_BASE + node_id: self._on_heartbeat}

    # -- bring-up ---------------------------------------------------------------------------
    def open(self):
        self.network.connect()
        for can_id, handler in self._handlers.items():
            self.network.subscribe(can_id, handler)

    def close(self):
        try:
            self.network.disconnect()
        except Exception as error:  # closing must not raise over a broken bus
            logger.warning("closing the CAN link: %s", error)

    def configure(self):
        """NMT reset (boot-up wait armed first), SDO configuration, NMT start. Raises LinkError."""
        try:
            self._reset_node()
            self._check_identity()
            self._configure_objects()
            self._configure_pdos()
            self.node.nmt.send_command(0x01)                 # start: operational
            self._wait_operational()
            self._events.clear()                             # the reset's own boot-up is no fault
        except (SdoError, can.CanError) as error:
            raise LinkError(f"configuring drive {self.settings.drive_node_id}: {error}") from error

    def _reset_node(self):
        self._bootup.clear()                                 # arm the boot-up wait FIRST
        self.node.nmt.send_command(0x81)
        if not self._bootup.wait(self.settings.bootup_timeout):
            raise LinkError(f"no boot-up from drive {self.settings.drive_node_id} within "
                            f"{self.settings.bootup_timeout} s after NMT reset")

    def _check_identity(self):
        device_type = self.node.sdo[0x1000].raw
        if device_type & 0xFFFF != 402:
            raise LinkError(f"drive {self.settings.drive_node_id} is not a CiA 402 device (0x1000 = 0x{device_type:08X})")
        increments = self.node.sdo[0x608F][1].raw / self.node.sdo[0x608F][2].raw
        ratio = self.node.sdo[0x6091][1].raw / self.node.sdo[0x6091][2].raw
        rated = self.node.sdo[0x6076].raw / 1000.0
        expected = (self.scaling.encoder_increments_per_rev, self.scaling.gear_ratio, self.scaling.rated_torque)
        if abs(increments - expected[0]) > 1e-9 or abs(ratio - expected[1]) > 1e-9 or abs(rated - expected[2]) > 1e-9:
            raise LinkError(f"drive units differ from the parameters: drive has {increments:g} increments/rev, "
                            f"gear ratio {ratio:g}, rated torque {rated:g} N*m; parameters say "
                            f"{expected[0]:g}, {expected[1]:g}, {expected[2]:g}")

    def _configure_objects(self):
        s, sdo = self.settings, self.node.sdo
        consumer_ms = round(s.master_heartbeat_period * s.heartbeat_timeout_factor * 1000)
        sdo[0x1005].raw = pdo.SYNC_COB_ID
        sdo[0x1006].raw = round(s.cycle_period * 1e6)
        sdo[0x1017].raw = round(s.drive_heartbeat_period * 1000)
        sdo[0x1016][1].raw = s.master_node_id << 16 | consumer_ms
        sdo[0x6007].raw = 1                                  # fault when the master's heartbeat is lost
        sdo[0x605A].raw = 2                                  # quick stop: ramp, then switch on disabled
        sdo[0x605C].raw = 0                                  # disable operation: at once (Cat 0)
        crank_angle = self.scaling.crank_angle(sdo[0x6064].raw) if callable(s.position_limits) else None
        for index, subindex, value in drive_objects(s, self.scaling, crank_angle):
            (sdo[index][subindex] if subindex else sdo[index]).raw = value

    def _configure_pdos(self):
        self.node.rpdo.read()
        self.node.tpdo.read()
        for maps, layout, number in ((self.node.rpdo, pdo.RPDO1_MAP, 1), (self.node.rpdo, pdo.RPDO2_MAP, 2),
                                     (self.node.tpdo, pdo.TPDO1_MAP, 1), (self.node.tpdo, pdo.TPDO2_MAP, 2)):
            pdo_map = maps[number]
            pdo_map.clear()
            for index, subindex, _ in layout:
                pdo_map.add_variable(index, subindex)
            pdo_map.trans_type = 1                           # synchronous, every SYNC
            if maps is self.node.rpdo and number == 1:      # the deadline watches the controlword's PDO
                pdo_map.event_timer = round(self.settings.rpdo_deadline * 1000)
            pdo_map.enabled = True
            pdo_map.save()
        # Decoding is ours (struct, length-checked): drop canopen's own PDO subscriptions.
        for maps in (self.node.rpdo, self.node.tpdo):
            for pdo_map in maps.map.values():
                if pdo_map.cob_id in self.network.subscribers and pdo_map.on_message in self.network.subscribers[pdo_map.cob_id]:
                    self.network.unsubscribe(pdo_map.cob_id, pdo_map.on_message)

    def _wait_operational(self):
        deadline = time.monotonic() + max(3 * self.settings.drive_heartbeat_period, 0.5)
        while time.monotonic() < deadline:
            if self.drive_nmt_state == NMT_OPERATIONAL:
                return
            time.sleep(0.005)
        raise LinkError(f"drive {self.settings.drive_node_id} did not report OPERATIONAL in its heartbeat")

    # -- lockstep -----------------------------------------------------------------------------
    def _time(self) -> float:
        return time.monotonic() if self._lockstep_now is None else self._lockstep_now

    def begin_lockstep(self, now: float):
        """No receive thread from now on: :meth:`poll` takes the frames once per cycle, on simulated time."""
        pause_notifier(self.network)
        self._lockstep_now = now
        if self.drive_heartbeat_at is not None:
            self.drive_heartbeat_at = now
        self._last_master_heartbeat = -math.inf

    def end_lockstep(self):
        self._lockstep_now = None
        if self.drive_heartbeat_at is not None:
            self.drive_heartbeat_at = time.monotonic()
        self._last_master_heartbeat = 0.0
        resume_notifier(self.network)

    def poll(self, now: float):
        """Lockstep: decode the frames waiting on the bus (the drive's answers to this cycle)."""
        self._lockstep_now = now
        drain(self.network)

    # -- cyclic -----------------------------------------------------------------------------
    def exchange(self, controlword: int, command: pdo.RxCommand | int, now: float):
        """Send RPDO1, RPDO2, then SYNC (and the master's heartbeat when due). ``command`` is the
        cycle's :class:`~swingboard_driver.pdo.RxCommand` (an int: a CST target torque, per mille).
        Raises can.CanError."""
        s = self.settings
        if not isinstance(command, pdo.RxCommand):
            command = pdo.RxCommand(target_torque=command)
        self._send(pdo.RPDO1_BASE + s.drive_node_id,
                   pdo.pack_rpdo1(controlword, command.target_position, command.torque_offset))
        self._send(pdo.RPDO2_BASE + s.drive_node_id, pdo.pack_rpdo2(command.velocity_offset, command.target_torque))
        self._send(pdo.SYNC_COB_ID, b"")
        if self.heartbeat_enabled and now - self._last_master_heartbeat >= s.master_heartbeat_period:
            self._last_master_heartbeat = now
            self._send(pdo.HEARTBEAT_BASE + s.master_node_id, bytes([NMT_OPERATIONAL]))

    def take_feedback(self) -> Feedback | None:
        """The TPDO pair received since the last call, or None (stale)."""
        with self._lock:
            fresh, self._fresh = self._fresh, None
        return fresh

    def take_events(self) -> list:
        """Drained ("emcy", code, register) and ("malformed", text) events."""
        events = []
        while self._events:
            events.append(self._events.popleft())
        return events

    def drive_heartbeat_age(self, now: float) -> float:
        return float("inf") if self.drive_heartbeat_at is None else now - self.drive_heartbeat_at

    def _send(self, can_id: int, data: bytes):
        self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        self.frames_sent += 1
        self.bits += pdo.frame_bits(len(data))

    # -- receive (notifier thread) ---------------------------------------------------------------
    def _count(self, data):
        make_current_thread_realtime(self.realtime_priority, self.realtime_cpu)   # the notifier thread, once
        self.frames_received += 1
        self.bits += pdo.frame_bits(len(data))

    def _on_tpdo1(self, can_id, data, timestamp):
        self._count(data)
        try:
            value = pdo.unpack_tpdo1(bytes(data))
        except pdo.FrameError as error:
            self._events.append(("malformed", str(error)))
            return
        with self._lock:
            self._tpdo1, self._tpdo2 = value, None

    def _on_tpdo2(self, can_id, data, timestamp):
        self._count(data)
        try:
            value = pdo.unpack_tpdo2(bytes(data))
        except pdo.FrameError as error:
            self._events.append(("malformed", str(error)))
            return
        with self._lock:
            if self._tpdo1 is not None:                      # TPDO2 completes the pair of this SYNC
                self._fresh = Feedback(self._tpdo1, value, self._time())
                self._tpdo1 = None

    def _on_emcy(self, can_id, data, timestamp):
        self._count(data)
        try:
            code, register = pdo.unpack_emcy(bytes(data))
        except pdo.FrameError as error:
            self._events.append(("malformed", str(error)))
            return
        if code != 0:                                        # 0x0000 = error reset, not a fault
            self._events.append(("emcy", code, register))

    def _on_heartbeat(self, can_id, data, timestamp):
        self._count(data)
        if len(data) != 1:
            self._events.append(("malformed", f"malformed heartbeat: {len(data)} bytes, expected 1"))
            return
        state = data[0] & 0x7F
        if state == 0:
            self._bootup.set()
            if self.drive_nmt_state == NMT_OPERATIONAL:
                self._events.append(("bootup",))
        self.drive_nmt_state = state
        self.drive_heartbeat_at = self._time()
