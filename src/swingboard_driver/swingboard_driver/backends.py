"""Building the driver's link for a backend: ``socketcan`` (the bed), ``sim_can`` (the real master
over a python-can ``virtual`` bus to an emulated drive in this process) or ``plant`` (no CAN).

A socketcan interface that cannot be opened falls back to the plant when ``allow_sim_fallback``
is true (the caller says so loudly: log, diagnostics, BoardState.simulated); otherwise
:class:`BackendError` says why and what to do.
"""
from __future__ import annotations

import logging
import threading
import uuid
from dataclasses import dataclass, field, replace

import can

from .can_link import CanOpenLink, LinkSettings
from .drive_model import DriveModel
from .emulator import EmulatedDrive
from .plant_backend import PlantLink
from .units import DriveScaling

logger = logging.getLogger(__name__)

BACKENDS = ("socketcan", "sim_can", "plant")


class BackendError(RuntimeError):
    """The configured backend cannot be used (one clear message)."""


class InstrumentedBus(can.BusABC):
    """Wraps a python-can bus: optional candump-format log of every frame (both directions) and
    an injectable send failure (``fail_sends``, raises can.CanOperationError like a bus-off)."""

    def __init__(self, inner: can.BusABC, log_path: str = "", log_channel: str = "can0"):
        self.inner = inner
        self.fail_sends = False
        self._log_lock = threading.Lock()
        self._log = can.CanutilsLogWriter(log_path, channel=log_channel) if log_path else None
        super().__init__(channel=getattr(inner, "channel_info", "wrapped"))
        self.channel_info = f"instrumented {inner.channel_info}"

    def send(self, msg: can.Message, timeout: float | None = None):
        if self.fail_sends:
            raise can.CanOperationError("injected send failure (bus off)")
        self.inner.send(msg, timeout)
        self._write(msg)

    def _recv_internal(self, timeout):
        msg = self.inner.recv(timeout)
        if msg is not None:
            self._write(msg)
        return msg, False

    def _write(self, msg):
        if self._log is not None:
            with self._log_lock:
                self._log.on_message_received(msg)

    def shutdown(self):
        super().shutdown()
        self.inner.shutdown()
        if self._log is not None:
            with self._log_lock:
                self._log.stop()


@dataclass
class Stack:
    """What a backend provides: the link the master talks to, and what must be closed."""

    link: object
    backend: str
    simulated: bool
    bus: InstrumentedBus | None = None
    emulator: EmulatedDrive | None = None
    fallback_reason: str | None = None
    closers: list = field(default_factory=list)

    # Lockstep (simulated time): on sim_can the master's cycle steps the emulated drive and then
    # takes its answers, so the frames of a cycle are exchanged in that cycle (no receive threads).
    def begin_lockstep(self, now: float):
        if self.emulator is not None:
            self.emulator.begin_lockstep(now)
            self.link.begin_lockstep(now)

    def after_cycle(self, now: float):
        """After the master's cycle at ``now`` (RPDO1 and SYNC sent): the drive answers, the master reads."""
        if self.emulator is not None:
            self.emulator.step(now)
            self.link.poll(now)

    def end_lockstep(self):
        if self.emulator is not None:
            self.emulator.end_lockstep()
            self.link.end_lockstep()

    def close(self):
        for close in reversed(self.closers):
            try:
                close()
            except Exception as error:  # release everything even if one part fails
                logger.warning("closing the %s backend: %s", self.backend, error)
        self.closers.clear()


@dataclass(frozen=True)
class BackendOptions:
    backend: str = "sim_can"
    can_interface: str = "socketcan"
    can_channel: str = "can0"
    can_bitrate: int = 1_000_000
    allow_sim_fallback: bool = False
    eds_path: str = ""
    candump_log: str = ""
    initial_crank_angle: float = 0.0
    realtime_priority: int = 0        # SCHED_FIFO priority of the CAN receive threads (0 = normal)
    realtime_cpu: int = -1            # CPU they are pinned to (-1 = none)
    can_host: str = "127.0.0.1"       # socketcand: the server's host (loopback) ...
    can_port: int = 29536             # ... and TCP port (no longer only python-can's environment)
    description: object = None        # the DriveDescription (None: the shipped default with eds_path)
    emulated_description: object = None   # sim_can: the description the emulated drive is built from
                                          # (None: the same; tests build a drive that differs)


def open_stack(options: BackendOptions, settings: LinkSettings, scaling: DriveScaling, make_plant) -> Stack:
    """Open the backend, falling back to the plant if allowed. Raises BackendError."""
    if options.backend not in BACKENDS:
        raise BackendError(f"backend {options.backend!r} is not one of {', '.join(BACKENDS)}")
    if options.backend == "plant":
        return _plant_stack(options, settings, scaling, make_plant)
    if options.backend == "sim_can":
        return _sim_can_stack(options, settings, scaling, make_plant)
    try:
        extra = dict(host=options.can_host, port=options.can_port) if options.can_interface == "socketcand" else {}
        inner = can.Bus(interface=options.can_interface, channel=options.can_channel, bitrate=options.can_bitrate,
                        **extra)
    except (OSError, can.CanError, ImportError, ValueError) as error:
        reason = f"cannot open CAN interface {options.can_interface}:{options.can_channel} ({error})"
        if not options.allow_sim_fallback:
            raise BackendError(reason + "; check the interface (ip link set can0 up type can bitrate 1000000) "
                               "or set allow_sim_fallback:=true to run on the simulated plant") from error
        stack = _plant_stack(options, settings, scaling, make_plant)
        stack.fallback_reason = reason + "; FALLING BACK TO THE SIMULATED PLANT"
        return stack
    return _can_stack("socketcan", inner, options, settings, scaling, simulated=False)


def _plant_stack(options, settings, scaling, make_plant) -> Stack:
    model = DriveModel(make_plant, scaling, initial_crank_angle=options.initial_crank_angle)
    return Stack(PlantLink(model, settings), "plant", simulated=True)


def _sim_can_stack(options, settings, scaling, make_plant) -> Stack:
    channel = f"swingboard-{uuid.uuid4().hex}"         # private to this stack: no cross-talk
    drive_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    emulator = EmulatedDrive(drive_bus, settings.drive_node_id, options.eds_path, make_plant, scaling,
                             initial_crank_angle=options.initial_crank_angle,
                             description=options.emulated_description or options.description,
                             realtime_priority=options.realtime_priority, realtime_cpu=options.realtime_cpu)
    emulator.start()
    master_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    try:
        stack = _can_stack("sim_can", master_bus, options, settings, scaling, simulated=True)
    except Exception:
        emulator.stop()
        raise
    stack.emulator = emulator
    stack.closers.insert(0, emulator.stop)
    return stack


def _can_stack(backend, inner, options, settings, scaling, simulated) -> Stack:
    bus = InstrumentedBus(inner, options.candump_log, options.can_channel)
    link = CanOpenLink(bus, options.eds_path, settings, scaling, options.realtime_priority,
                       options.realtime_cpu, description=options.description)
    link.open()
    return Stack(link, backend, simulated, bus=bus, closers=[link.close])


def dynamics_plant_factory(linkage_config: str, load_mass: float, load_distance: float):
    """``make_plant(crank_angle, crank_velocity)`` building swingboard_dynamics.Plant for the bed
    (linkage + patient load + rotor inertia through the reducer + friction).

    ``load_mass`` kg: < 0 = the design's load, 0 = no load, > 0 = that mass at ``load_distance`` m.
    """
    from swingboard_dynamics import LinkageDynamics, PatientLoad, Plant, default_config, load_config

    config = load_config(linkage_config) if linkage_config else default_config()
    if load_mass < 0:
        dynamics = LinkageDynamics(config)                  # the design's own patient load
    else:
        load = replace(config.load, mass=load_mass, distance=load_distance) if config.load else \
            PatientLoad(mass=load_mass, distance=load_distance, offset=0.0, inertia=0.0)
        dynamics = LinkageDynamics(config, load=load if load_mass > 0 else None)

    def make_plant(crank_angle: float, crank_velocity: float):
        return Plant(dynamics, crank_angle=crank_angle, crank_velocity=crank_velocity)

    make_plant.dynamics = dynamics
    return make_plant
