"""The master's CANopen link to the drive: bring-up by NMT and SDO, then the cyclic exchange
(RPDO1, RPDO2 then SYNC out, TPDOs/EMCY/heartbeat in) with no SDO after the bring-up.

Received frames are decoded in canopen's notifier thread into latest-value slots; the cyclic
thread takes them once per cycle. A frame of the wrong length is counted as malformed and never
used. What is configured and how the PDOs are laid out comes from the drive description
(``drive_description.py``, applied by ``drive_config.py``). Bus error frames and the bus state
(error passive, bus off) are reported as events.
"""
from __future__ import annotations

import collections
import dataclasses
import logging
import math
import threading
import time
from dataclasses import dataclass

import can
import canopen
from canopen.sdo.exceptions import SdoError

from . import drive_config, pdo
from .cia402 import MODE_CYCLIC_SYNCHRONOUS_POSITION, MODE_CYCLIC_SYNCHRONOUS_TORQUE, MODE_CYCLIC_SYNCHRONOUS_VELOCITY
from .drive_description import DriveDescription, load_description, resolve_description
from .drive_model import FOLLOWING_ERROR_OFF
from .pdo import NMT_OPERATIONAL
from .pdo_layout import layouts
from .realtime import THREAD_MASTER_RX, make_current_thread_realtime
from .sync_bus import drain, pause_notifier, resume_notifier, short_cycle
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
    max_crank_speed_rpm: float = 24.0      # crank rpm (0x6080 in the description's max_motor_speed_unit)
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
    low, high = (0, 0) if limits is None else (round(scaling.position_increments(limits[0])),   # crank zero included
                                               round(scaling.position_increments(limits[1])))
    window = round(s.following_error_window * increments) if s.following_error_window > 0 else FOLLOWING_ERROR_OFF
    value, index = interpolation_period(s.cycle_period)
    return [
        (0x6072, 0, s.max_torque_per_mille),
        (0x6080, 0, round(scaling.max_speed_raw(s.max_crank_speed_rpm * 2.0 * math.pi / 60.0))),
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
    """One cycle's TPDOs (all answering the same SYNC)."""

    tpdo1: pdo.Tpdo1
    tpdo2: pdo.Tpdo2
    received_at: float


def feedback_of(values: dict, received_at: float) -> Feedback:
    """The feedback the master reads, from the mapped objects of one SYNC's TPDOs."""
    return Feedback(pdo.Tpdo1(values[(0x6041, 0)], values[(0x6064, 0)], values[(0x6077, 0)]),
                    pdo.Tpdo2(values[(0x606C, 0)], values[(0x603F, 0)], values[(0x6061, 0)]), received_at)


def derived_values(settings: LinkSettings, scaling: DriveScaling) -> dict:
    """Raw values of the description's derived SDO values (``drive_description.DERIVED_VALUES``)."""
    s = settings
    consumer_ms = round(s.master_heartbeat_period * s.heartbeat_timeout_factor * 1000)
    return {"sync_cob_id": pdo.SYNC_COB_ID, "sync_period": round(s.cycle_period * 1e6),
            "heartbeat_producer": round(s.drive_heartbeat_period * 1000),
            "heartbeat_consumer": s.master_node_id << 16 | consumer_ms,
            "max_torque": abs(s.max_torque_per_mille),
            "max_motor_speed": round(scaling.max_speed_raw(s.max_crank_speed_rpm * 2.0 * math.pi / 60.0)),
            "quick_stop_deceleration": round(scaling.crank_acceleration_to_increments(s.quick_stop_deceleration))}


def default_description(eds_path: str, node_id: int, scaling: DriveScaling | None = None) -> DriveDescription:
    """The shipped default description with this EDS, node id and (when given) the units of
    ``scaling`` as the expected ones (callers that give no description)."""
    description = load_description(resolve_description(""), node_id=node_id, eds_path=eds_path or None)
    if scaling is None:
        return description
    units = dataclasses.replace(description.units, encoder_increments_per_rev=scaling.encoder_increments_per_rev,
                                gear_ratio=scaling.gear_ratio, rated_torque=scaling.rated_torque)
    return dataclasses.replace(description, units=units)


# SocketCAN error frame classes (linux/can/error.h): arbitration id bits, controller status in data[1].
CAN_ERR_CRTL, CAN_ERR_BUSOFF, CAN_ERR_RESTARTED = 0x04, 0x40, 0x100
CAN_ERR_CRTL_PASSIVE = 0x10 | 0x20          # RX / TX error passive
CAN_ERR_CRTL_WARNING = 0x04 | 0x08          # RX / TX error warning
CAN_ERR_CRTL_ACTIVE = 0x40                  # back to error active


def decode_error_frame(arbitration_id: int, data: bytes) -> tuple[str, str]:
    """(bus state, text) of a CAN error frame: state "bus_off", "error_passive", "warning",
    "active" or "error" (another error class: bit, stuff, ACK...)."""
    status = data[1] if len(data) > 1 else 0
    if arbitration_id & CAN_ERR_BUSOFF:
        return "bus_off", "bus off (error frame)"
    if arbitration_id & CAN_ERR_RESTARTED:
        return "active", "controller restarted after bus off"
    if arbitration_id & CAN_ERR_CRTL:
        if status & CAN_ERR_CRTL_PASSIVE:
            return "error_passive", f"controller error passive (status 0x{status:02X})"
        if status & CAN_ERR_CRTL_WARNING:
            return "warning", f"controller error warning (status 0x{status:02X})"
        if status & CAN_ERR_CRTL_ACTIVE:
            return "active", "controller error active again"
    return "error", f"error frame 0x{arbitration_id:X} data {bytes(data).hex()}"


class _BusErrorListener(can.Listener):
    """Error frames on the bus (canopen's own listener drops them) into the link's events."""

    def __init__(self, link):
        self.link = link

    def on_message_received(self, msg):
        if msg.is_error_frame:
            self.link._on_error_frame(msg)

    def on_error(self, exc):
        self.link._events.append(("bus", "error", f"receive failed: {exc}"))


class CanOpenLink:
    """CANopen master side of one drive on a python-can bus, configured from a drive description."""

    simulated = False

    def __init__(self, bus: can.BusABC, eds_path: str, settings: LinkSettings, scaling: DriveScaling,
                 realtime_priority: int = 0, realtime_cpu: int = -1, description: DriveDescription | None = None):
        self.realtime_priority = realtime_priority
        self.realtime_cpu = realtime_cpu
        self.bus = bus
        self.description = description or default_description(eds_path, settings.drive_node_id, scaling)
        self.eds_path = self.description.eds_path
        self.settings = settings
        self.scaling = scaling
        self.configure_warnings: list[str] = []
        self.bus_state = "active"
        self._bus_state_checked = -math.inf
        self.network = canopen.Network(bus)
        short_cycle(self.network)      # lockstep pauses its receive thread promptly
        self.network.listeners.append(_BusErrorListener(self))
        self.node = canopen.RemoteNode(settings.drive_node_id, self.eds_path)
        self.network.add_node(self.node)
        self.node.sdo.RESPONSE_TIMEOUT = settings.sdo_timeout
        self.heartbeat_enabled = True         # fault injection: False = the master's heartbeat stops
        self._lock = threading.Lock()
        self._partial: dict = {}                 # COB-ID -> values of this SYNC's TPDOs so far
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
        self.rpdo_layouts = layouts(self.description.rpdo, "RPDO")
        self.tpdo_layouts = layouts(self.description.tpdo, "TPDO")
        self._handlers = {pdo.EMCY_BASE + node_id: self._on_emcy, pdo.HEARTBEAT_BASE + node_id: self._on_heartbeat}
        for layout in self.tpdo_layouts:
            self._handlers[layout.cob_id] = self._tpdo_handler(layout)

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
        except drive_config.ConfigureError as error:
            raise LinkError(f"configuring drive {self.settings.drive_node_id} from "
                            f"{self.description.path}: {error}; the drive stays pre-operational and "
                            "disabled") from error
        except (SdoError, can.CanError) as error:
            raise LinkError(f"configuring drive {self.settings.drive_node_id}: {error}") from error

    def _reset_node(self):
        self._bootup.clear()                                 # arm the boot-up wait FIRST
        self.node.nmt.send_command(0x81)
        if not self._bootup.wait(self.settings.bootup_timeout):
            raise LinkError(f"no boot-up from drive {self.settings.drive_node_id} within "
                            f"{self.settings.bootup_timeout} s after NMT reset")

    def _check_identity(self):
        device_type = drive_config.read(self.node, 0x1000, 0, "device type")
        if device_type & 0xFFFF != 402:
            raise LinkError(f"drive {self.settings.drive_node_id} is not a CiA 402 device (0x1000 = 0x{device_type:08X})")
        period = self.description.interpolation_period
        if period is not None and not math.isclose(period, self.settings.cycle_period, rel_tol=1e-9):
            raise drive_config.ConfigureError(
                f"drive.interpolation_period {period} s (0x60C2) differs from the SYNC period cycle_period "
                f"{self.settings.cycle_period} s: the master updates the target every SYNC")
        homing = (drive_config.HOMING_MODE,) if self.description.crank_zero.method == "homing" else ()
        drive_config.check_modes(self.node, self.description, (self.settings.mode,) + homing)
        drive_config.check_mode_mapping(self.description, self.settings.mode)
        self.scaling = drive_config.read_units(self.node, self.description)

    def _configure_objects(self):
        """Homing when the description's crank zero says so (before the mode of operation is
        written), the description's SDO writes (read back), then the drive-law objects the driver derives
        from its parameters (:func:`drive_objects`, those the description does not write itself),
        then the polarity 0x607E."""
        s = self.settings
        if self.description.crank_zero.method == "homing":
            drive_config.run_homing(self.node, self.description)
        crank_angle = None
        if callable(s.position_limits):
            crank_angle = self.scaling.crank_angle(drive_config.read(self.node, 0x6064, 0, "position actual value"))
        described = {(w.index, w.subindex) for w in self.description.sdo}
        cyclic_loops = s.mode in (MODE_CYCLIC_SYNCHRONOUS_POSITION, MODE_CYCLIC_SYNCHRONOUS_VELOCITY)
        extra = [(index, subindex, value, index in (0x6060, 0x6072) or cyclic_loops, "")
                 for index, subindex, value in drive_objects(s, self.scaling, crank_angle)
                 if (index, subindex) not in described]
        warnings = drive_config.write_objects(self.node, self.description, derived_values(s, self.scaling), extra)
        warnings += drive_config.write_polarity(self.node, self.description)
        for text in warnings:
            logger.warning("drive %d: %s", s.drive_node_id, text)
        self.configure_warnings = warnings

    def _configure_pdos(self):
        drive_config.configure_pdos(self.node, self.network, self.description, self.settings.rpdo_deadline)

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
        """Send the description's RPDOs, then SYNC (and the master's heartbeat when due). ``command``
        is the cycle's :class:`~swingboard_driver.pdo.RxCommand` (an int: a CST target torque, per
        mille); an object the RPDOs do not map is not sent. Raises can.CanError."""
        s = self.settings
        if not isinstance(command, pdo.RxCommand):
            command = pdo.RxCommand(target_torque=command)
        values = {(0x6040, 0): controlword, (0x607A, 0): command.target_position, (0x60B1, 0): command.velocity_offset,
                  (0x60B2, 0): command.torque_offset, (0x6071, 0): command.target_torque}
        for layout in self.rpdo_layouts:
            self._send(layout.cob_id, layout.pack(values))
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
        """Drained ("emcy", code, register), ("malformed", text), ("bootup",) and ("bus", state, text)
        events (bus state from error frames, and from the interface's own state where it has one)."""
        self._poll_bus_state()
        events = []
        while self._events:
            events.append(self._events.popleft())
        return events

    def _poll_bus_state(self):
        now = time.monotonic()
        if now - self._bus_state_checked < 0.1:              # at most 10 reads a second
            return
        self._bus_state_checked = now
        try:
            state = self.bus.state
        except (NotImplementedError, AttributeError, can.CanError):
            return
        name = {can.BusState.ACTIVE: "active", can.BusState.PASSIVE: "error_passive",
                can.BusState.ERROR: "bus_off"}.get(state)
        if name and name != self.bus_state:
            self._set_bus_state(name, f"interface reports bus state {state.name}")

    def _set_bus_state(self, state: str, text: str):
        if state in ("active", "warning", "error_passive", "bus_off"):
            self.bus_state = state
        self._events.append(("bus", state, text))

    def _on_error_frame(self, msg):
        self._count(msg.data)
        state, text = decode_error_frame(msg.arbitration_id, bytes(msg.data))
        self._set_bus_state(state, text)

    def drive_heartbeat_age(self, now: float) -> float:
        return float("inf") if self.drive_heartbeat_at is None else now - self.drive_heartbeat_at

    def _send(self, can_id: int, data: bytes):
        self.bus.send(pdo.frame(can_id, data))
        self.frames_sent += 1
        self.bits += pdo.frame_bits(len(data))

    # -- receive (notifier thread) ---------------------------------------------------------------
    def _count(self, data):
        make_current_thread_realtime(self.realtime_priority, self.realtime_cpu, THREAD_MASTER_RX)   # the notifier thread, once
        self.frames_received += 1
        self.bits += pdo.frame_bits(len(data))

    def _tpdo_handler(self, layout):
        count = len(self.tpdo_layouts)

        def on_tpdo(can_id, data, timestamp):
            self._count(data)
            try:
                values = layout.unpack(bytes(data))
            except pdo.FrameError as error:
                self._events.append(("malformed", str(error)))
                return
            with self._lock:
                if can_id in self._partial:                  # a new SYNC began before the set completed
                    self._partial.clear()
                self._partial[can_id] = values
                if len(self._partial) == count:              # every TPDO of this SYNC is in
                    merged = {}
                    for part in self._partial.values():
                        merged.update(part)
                    self._partial.clear()
                    self._fresh = feedback_of(merged, self._time())
        return on_tpdo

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
