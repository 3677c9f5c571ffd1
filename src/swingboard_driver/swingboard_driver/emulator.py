"""An emulated CiA 402 servo drive on a python-can bus: canopen ``LocalNode`` with the drive's
EDS plus what LocalNode does not do by itself.

* NMT: reset (sends the boot-up message, then pre-operational), start, stop.
* TPDO1/TPDO2 on every SYNC; RPDO1/RPDO2 applied at the next SYNC (synchronous PDOs).
* Heartbeat producer (0x1017) and consumer of the master's heartbeat (0x1016); with 0x6007 = 1
  a lost master heartbeat faults the drive with EMCY 0x8130 (the motor must not keep moving
  when the host dies).
* RPDO deadline (0x1400:5 event timer) and SYNC loss (no SYNC for the same deadline, or for
  ``sync_loss_cycles`` x 0x1006 without one): fault with EMCY 0x8250 / 0x8700, so the drive never
  holds the last torque.
* The drive itself (:class:`DriveModel`): power state machine, CSP/CSV/CST with the drive's own
  loops and limits (configured through its objects by SDO), quick stop, brake, plant; the faults
  it raises by itself (following error, position limit, over-speed) are sent as EMCY.
* Fault injection for tests: drop or delay frames, inject an EMCY, stop the heartbeat, patient
  resistance torque, raw frames.
* Its object dictionary rules (issue 14, ``emulated_od.py``): unsupported 0x6060 or option codes
  are refused with an SDO abort; the PDOs are whatever its mapping objects say at NMT start (any
  layout, any COB-ID, disabled ones silent); its units, polarity and encoder zero come from the
  drive description it is built for; an NMT stop or pre-operational while powered reacts as
  0x6007 says (1 fault, 2 disable voltage, 3 quick stop) and the crank keeps moving meanwhile.
* EMCY only in NMT Pre-operational and Operational (CiA 301): a fault while Stopped (the 0x6007
  fault on NMT stop, a limit while the crank runs on, an injected one) is raised without its EMCY.

Deadlines run on the emulator's own clock: if the emulator's supervision thread itself was not
scheduled (the whole process stalled), that time does not count, and while frames wait in its
receive queue unprocessed nothing is judged, because the emulated drive stalls with the process
it lives in; a master that stalls alone still trips them.

Lockstep (the simulated bed on simulated time): :meth:`EmulatedDrive.begin_lockstep` stops the
drive's own threads; from then on the master's cycle steps it (:meth:`EmulatedDrive.step`, after
the master has sent RPDO1 and SYNC): it takes the frames waiting on its bus, answers the SYNC with
its TPDOs and runs its heartbeat and deadlines, all on the simulated time of that cycle. The frames
of cycle k are exchanged in cycle k; nothing depends on the host's scheduler.
"""
from __future__ import annotations

import dataclasses
import logging
import threading
import time

import can
import canopen

from . import pdo
from .cia402 import DriveState
from .drive_model import POWERED, DriveModel, DriveModelConfig
from .emulated_od import check_write, emulated_units, read_layouts
from .sync_bus import drain, pause_notifier, resume_notifier, short_cycle
from .faults import EMCY_HEARTBEAT, EMCY_PDO_LENGTH, EMCY_RPDO_TIMEOUT, EMCY_SYNC_LOST
from .realtime import THREAD_DRIVE_RX, THREAD_DRIVE_SUPERVISION, make_current_thread_realtime
from .units import DriveScaling

logger = logging.getLogger(__name__)

from .pdo import NMT_INITIALISING, NMT_OPERATIONAL, NMT_PRE_OPERATIONAL, NMT_STOPPED
EMCY_NMT_ABORT = 0x8100            # communication: the NMT master stopped the drive while powered


class EmulatedDrive:
    """A CiA 402 drive answering on ``bus`` as CANopen node ``node_id``.

    Parameters
    ----------
    bus : can.BusABC
        The drive's own bus handle (e.g. a ``virtual`` bus on the master's channel).
    node_id : int
    eds_path : str
        The drive's EDS (config/eds/swingboard_drive.eds).
    make_plant : callable
        ``make_plant(crank_angle, crank_velocity)`` -> plant (see :class:`DriveModel`).
    scaling : DriveScaling
        Must match the EDS's 0x608F/0x6091/0x6076.
    sync_loss_cycles : int
        SYNC periods without a SYNC before the drive faults (EMCY 0x8700) when no RPDO deadline
        is configured (with one, SYNC loss uses the same deadline).
    description : DriveDescription, optional
        The drive description it is built for: its units (factor group), motor mounting and
        encoder zero (``emulation``), objects it lacks (``emulation.lacks``) and objects that
        report other values (``emulation.objects``). None: the EDS as it is, ``scaling``.
    """

    def __init__(self, bus: can.BusABC, node_id: int, eds_path: str, make_plant, scaling: DriveScaling,
                 initial_crank_angle: float = 0.0, position_offset: int = 0, sync_loss_cycles: int = 20,
                 tick: float = 0.002, model_config: DriveModelConfig | None = None, realtime_priority: int = 0,
                 realtime_cpu: int = -1, description=None):
        self.bus = bus
        self.realtime_priority = realtime_priority
        self.realtime_cpu = realtime_cpu
        self.node_id = node_id
        self.sync_loss_cycles = sync_loss_cycles
        self.tick = tick
        self.network = canopen.Network(bus)
        short_cycle(self.network)      # lockstep pauses its receive thread promptly
        self.node = canopen.LocalNode(node_id, eds_path)
        self.description = description
        self._emulated = emulated_units(description, scaling)
        for index in (description.emulation.get("lacks", []) if description else []):
            del self.node.object_dictionary[index]           # a drive without this object
        self.network.add_node(self.node)
        # This emulator runs NMT and the heartbeat itself (LocalNode's NmtSlave sends no boot-up
        # on reset and starts an unsupervised periodic task on 0x1017 writes).
        self.network.unsubscribe(pdo.NMT_COB_ID, self.node.nmt.on_command)
        self.node._write_callbacks.remove(self.node.nmt.on_write)
        self.node.add_write_callback(self._on_write)
        self.node.add_read_callback(self._on_read)
        self.network.subscribe(pdo.NMT_COB_ID, self._on_nmt)
        self.network.subscribe(pdo.SYNC_COB_ID, self._on_sync)
        self._make_plant = make_plant
        self._scaling = self._emulated.scaling
        self._initial_crank_angle = initial_crank_angle
        self._position_offset = position_offset
        self._model_config = model_config
        self.model = self._new_model()
        self.nmt_state = NMT_INITIALISING
        self._lock = threading.RLock()
        self._rpdo_layouts: dict = {}   # COB-ID -> PdoLayout, from the mapping objects at NMT start
        self._tpdo_layouts: tuple = ()
        self._rx_values: dict = {}      # (index, subindex) -> latest RPDO value, applied at the next SYNC
        self._was_operational = False
        self._master_heartbeat_cob: int | None = None
        self._last = {}                 # "sync" / "rpdo" / "master_heartbeat" / "heartbeat_sent" -> time
        self._sync_count = 0
        self._last_step: float | None = None       # when the model last advanced
        self._delayed: list[tuple[float, int, bytes]] = []
        self._running = False
        self._thread: threading.Thread | None = None
        self._lockstep_now: float | None = None    # simulated time of the present step, in lockstep
        # Fault injection (tests): COB-IDs to drop on reception / transmission, delays, heartbeat.
        self.drop_rx: set[int] = set()
        self.drop_tx: set[int] = set()
        self.delay_tx: dict[int, float] = {}
        self.heartbeat_enabled = True
        self.frames_sent = 0

    # -- lifecycle --------------------------------------------------------------------------
    def start(self):
        """Connect, power up (boot-up message, pre-operational) and start supervision."""
        self.network.connect()
        self._running = True
        self._boot()
        self._thread = threading.Thread(target=self._supervise, name="emulated-drive", daemon=True)
        self._thread.start()

    def stop(self):
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.network.disconnect()

    # -- lockstep -----------------------------------------------------------------------------
    def _time(self) -> float:
        return time.monotonic() if self._lockstep_now is None else self._lockstep_now

    def begin_lockstep(self, now: float):
        """Stop the drive's own threads; from now on :meth:`step` advances it, on simulated time."""
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        pause_notifier(self.network)
        with self._lock:
            for key in list(self._last):
                self._last[key] = now                 # deadlines restart on the simulated clock
            if self._last_step is not None:
                self._last_step = now
            self._delayed = [(now, can_id, data) for _, can_id, data in self._delayed]
            self._lockstep_now = now

    def end_lockstep(self):
        """Back to the drive's own threads on the monotonic clock (e.g. for an SDO bring-up)."""
        with self._lock:
            self._lockstep_now = None
            now = time.monotonic()
            for key in list(self._last):
                self._last[key] = now
            if self._last_step is not None:
                self._last_step = now
        resume_notifier(self.network)
        self._running = True
        self._thread = threading.Thread(target=self._supervise, name="emulated-drive", daemon=True)
        self._thread.start()

    def step(self, now: float):
        """One lockstep cycle at simulated time ``now``: take the frames on the bus, then heartbeat,
        delayed frames and deadlines."""
        with self._lock:
            self._lockstep_now = now
            drain(self.network)
            try:
                self._send_due(now)
                if self.nmt_state == NMT_OPERATIONAL:
                    self._check_deadlines(now)
                if self._was_operational:            # stopped by NMT, the crank still moves
                    self._free_run(now)
            except can.CanError as error:
                logger.warning("emulated drive: send failed: %s", error)

    # -- fault injection ----------------------------------------------------------------------
    def inject_emcy(self, error_code: int, persistent: bool = False):
        """Fault the drive with ``error_code`` and send the EMCY (as a real drive fault would)."""
        with self._lock:
            self.model.raise_fault(error_code, persistent)
            self._send_emcy(error_code)

    def clear_fault_cause(self):
        with self._lock:
            self.model.clear_fault_cause()

    def inject_warning(self, error_code: int, register: int = 0x08, active: bool = True):
        """A warning (statusword bit 7, EMCY with ``register``): the drive keeps operating."""
        with self._lock:
            self.model.raise_warning(active)
            if self._emcy_allowed():
                self._send(pdo.EMCY_BASE + self.node_id,
                           pdo.pack_emcy(error_code if active else 0, register if active else 0))

    def set_patient_torque(self, torque: float):
        """External torque at the crank, N*m (patient resistance; + = counter-clockwise)."""
        self.model.external_torque = torque

    def send_raw(self, can_id: int, data: bytes):
        self._send(can_id, bytes(data))

    # -- NMT ----------------------------------------------------------------------------------
    def _new_model(self, crank_angle: float | None = None) -> DriveModel:
        angle = self._initial_crank_angle if crank_angle is None else crank_angle
        config = dataclasses.replace(self._model_config) if self._model_config else DriveModelConfig()
        return DriveModel(self._make_plant, self._scaling, config, angle, self._position_offset)

    def _boot(self):
        with self._lock:
            self.nmt_state = NMT_INITIALISING
            self._last.clear()
            self._last_step = None
            self._was_operational = False
            self._load_hardware_objects()
            self._load_settings()
            self._send(pdo.HEARTBEAT_BASE + self.node_id, b"\x00")
            self.nmt_state = NMT_PRE_OPERATIONAL

    def _on_nmt(self, can_id, data, timestamp):
        if len(data) != 2 or data[1] not in (0, self.node_id):
            return
        command = data[0]
        with self._lock:
            if command in (0x81, 0x82):                  # reset node / reset communication
                if command == 0x81:                      # reset node: application objects too
                    self.node.data_store.clear()
                    self.model = self._new_model(self.model.crank_angle)   # the crank stays put
                self._boot()
            elif command == 0x01:
                self._go_operational()
            elif command in (0x02, 0x80):
                was = self.nmt_state
                self.nmt_state = NMT_STOPPED if command == 0x02 else NMT_PRE_OPERATIONAL
                if was == NMT_OPERATIONAL:
                    self._abort_connection()

    def _go_operational(self):
        """NMT start: the PDOs as the drive's own communication and mapping objects say."""
        def value(index, subindex):
            return self.node.sdo[index][subindex].raw
        od = self.node.object_dictionary
        try:
            rpdos = read_layouts(value, od, "RPDO", self.node_id)
            tpdos = read_layouts(value, od, "TPDO", self.node_id)
        except ValueError as error:
            logger.error("emulated drive: unsupported PDO mapping: %s", error)
            self._send_emcy(EMCY_PDO_LENGTH)
            return
        for cob in self._rpdo_layouts:
            self.network.unsubscribe(cob, self._on_rpdo)
        self._rpdo_layouts = {layout.cob_id: layout for layout in rpdos}
        self._tpdo_layouts = tpdos
        for cob in self._rpdo_layouts:
            self.network.subscribe(cob, self._on_rpdo)
        self._was_operational = True
        self.nmt_state = NMT_OPERATIONAL

    def _abort_connection(self):
        """Leaving OPERATIONAL while powered: the reaction of 0x6007 (0 none: the last torque holds)."""
        option = self._od(0x6007)
        if self.model.state not in POWERED:
            return
        if option == 1:
            self._fault(EMCY_NMT_ABORT)
        elif option == 2:
            self.model.write_rpdo(0x00, self.model.command)                 # disable voltage
        elif option == 3:
            self.model.write_rpdo(0x02, self.model.command)                 # quick stop

    def _load_hardware_objects(self):
        """The values this drive answers for its factor group (from the description it is built for)."""
        od = self.node.object_dictionary
        for (index, subindex), raw in self._emulated.objects.items():
            if index not in od:
                continue
            entry = od[index]
            variable = entry[subindex] if hasattr(entry, "subindices") else entry
            self.node.data_store.setdefault(index, {})[subindex] = variable.encode_raw(raw)
        self._supported_modes = self.node.sdo[0x6502].raw if 0x6502 in od else 0
        polarity = self.node.sdo[0x607E].raw if 0x607E in od else 0
        self.model.polarity_reversed = bool(polarity & 0x80) != self._emulated.motor_reversed

    # -- object dictionary hooks --------------------------------------------------------------
    def _on_read(self, index, subindex, od):
        return self.model.read_object(index, subindex)

    def _on_write(self, index, subindex, od, data):
        value = od.decode_raw(data)
        check_write(index, subindex, value, self._supported_modes)   # SdoAbortedError: refused, not stored
        if index == 0x607E:
            self.model.polarity_reversed = bool(value & 0x80) != self._emulated.motor_reversed
        elif index == 0x6040:                              # a controlword by SDO (homing at configure)
            with self._lock:
                self.model.write_rpdo(value, self.model.command)
                self.model.step_state()
        elif self.model.write_object(index, subindex, value):
            pass                                           # a drive-law object (DriveModel)
        elif index == 0x1016 and subindex == 1:
            master_id = (value >> 16) & 0x7F
            if self._master_heartbeat_cob is not None:
                self.network.unsubscribe(self._master_heartbeat_cob, self._on_master_heartbeat)
            self._master_heartbeat_cob = pdo.HEARTBEAT_BASE + master_id if value & 0xFFFF else None
            if self._master_heartbeat_cob is not None:
                self.network.subscribe(self._master_heartbeat_cob, self._on_master_heartbeat)
        self._settings[(index, subindex)] = value

    def _load_settings(self):
        """Cache the objects the cyclic path and supervision read (no SDO lookups per frame)."""
        self._settings = {key: (self.node.sdo[key[0]][key[1]].raw if key[1] else self.node.sdo[key[0]].raw)
                          for key in ((0x1006, 0), (0x1016, 1), (0x1017, 0), (0x1400, 5), (0x6007, 0))}

    def _od(self, index, subindex=0) -> int:
        return self._settings[(index, subindex)]

    # -- cyclic -------------------------------------------------------------------------------
    def _on_sync(self, can_id, data, timestamp):
        make_current_thread_realtime(self.realtime_priority, self.realtime_cpu, THREAD_DRIVE_RX)   # the receive thread, once
        if pdo.SYNC_COB_ID in self.drop_rx or self.nmt_state != NMT_OPERATIONAL:
            return
        with self._lock:
            now = self._time()
            self._last["sync"] = now
            self._last_step = now
            self._sync_count += 1
            tpdo1, tpdo2 = self.model.sync(self._sync_period())
            self._send_model_emcy()
            values = {(0x6041, 0): tpdo1.statusword, (0x6064, 0): tpdo1.position, (0x6077, 0): tpdo1.torque,
                      (0x606C, 0): tpdo2.velocity, (0x603F, 0): tpdo2.error_code, (0x6061, 0): tpdo2.mode_display,
                      (0x60F4, 0): self.model.following_error}
            for layout in self._tpdo_layouts:
                self._send(layout.cob_id, layout.pack(values))

    def _sync_period(self) -> float:
        return self._od(0x1006) * 1e-6 or 0.001

    def _free_run(self, now: float):
        """Without SYNC the drive and the bed still move on the drive's own clock (holding the
        last torque until a deadline faults the drive): advance the model, send no TPDOs."""
        period = self._sync_period()
        if self._last_step is not None and now - self._last_step > 3 * period:
            self.model.sync(now - self._last_step)
            self._send_model_emcy()
            self._last_step = now

    def _on_rpdo(self, can_id, data, timestamp):
        """Any RPDO of the present mapping: its values are applied at the next SYNC. The RPDO
        deadline watches the one that carries the controlword; a malformed RPDO faults the drive."""
        if can_id in self.drop_rx or self.nmt_state != NMT_OPERATIONAL:
            return
        with self._lock:
            layout = self._rpdo_layouts.get(can_id)
            if layout is None:
                return
            try:
                self._rx_values.update(layout.unpack(bytes(data)))
            except pdo.FrameError:
                self.model.raise_fault(EMCY_PDO_LENGTH)
                self._send_emcy(EMCY_PDO_LENGTH)
                return
            values = self._rx_values
            if (0x6040, 0) in layout.objects:
                self._last["rpdo"] = self._time()
                self.model.clear_fault_cause(EMCY_RPDO_TIMEOUT)
            self.model.write_rpdo(values.get((0x6040, 0), 0), pdo.RxCommand(
                values.get((0x607A, 0), 0), values.get((0x60B1, 0), 0), values.get((0x60B2, 0), 0),
                values.get((0x6071, 0), 0)))

    def _on_master_heartbeat(self, can_id, data, timestamp):
        if can_id in self.drop_rx:
            return
        with self._lock:
            self._last["master_heartbeat"] = self._time()
            self.model.clear_fault_cause(EMCY_HEARTBEAT)

    # -- supervision thread ---------------------------------------------------------------------
    def _supervise(self):
        make_current_thread_realtime(self.realtime_priority, self.realtime_cpu, THREAD_DRIVE_SUPERVISION)
        previous = time.monotonic()
        while self._running:
            time.sleep(self.tick)
            now = time.monotonic()
            stalled = now - previous - self.tick
            previous = now
            with self._lock:
                if stalled > 5 * self.tick:               # the emulator itself did not run
                    for key in ("sync", "rpdo", "master_heartbeat"):
                        if key in self._last:
                            self._last[key] += stalled
                    if self._last_step is not None:
                        self._last_step += stalled
                try:
                    self._send_due(now)
                    if self._was_operational and not self._receive_backlog():
                        if self.nmt_state == NMT_OPERATIONAL:
                            self._check_deadlines(now)
                        self._free_run(now)
                except can.CanError as error:
                    logger.warning("emulated drive: send failed: %s", error)

    def _receive_backlog(self) -> bool:
        """Frames on the bus this emulator has not processed yet (its receive thread was not
        scheduled): the master's frames did arrive, so no deadline is judged on stale bookkeeping."""
        pending = getattr(self.bus, "queue", None)
        return pending is not None and not pending.empty()

    def _send_due(self, now: float):
        period = self._od(0x1017) * 1e-3
        if period and self.heartbeat_enabled and now - self._last.get("heartbeat_sent", 0.0) >= period:
            self._last["heartbeat_sent"] = now
            self._send(pdo.HEARTBEAT_BASE + self.node_id, bytes([self.nmt_state]))
        due = [item for item in self._delayed if item[0] <= now]
        self._delayed = [item for item in self._delayed if item[0] > now]
        for _, can_id, data in due:
            self._transmit(can_id, data)

    def _check_deadlines(self, now: float):
        consumer = self._od(0x1016, 1) & 0xFFFF
        last_heartbeat = self._last.get("master_heartbeat")
        if consumer and last_heartbeat is not None and now - last_heartbeat > consumer * 1e-3:
            self._last.pop("master_heartbeat")            # monitoring restarts on the next heartbeat
            if self._od(0x6007) == 1:
                self._fault(EMCY_HEARTBEAT)
        deadline = self._od(0x1400, 5)
        last_rpdo = self._last.get("rpdo")
        if deadline and last_rpdo is not None and now - last_rpdo > deadline * 1e-3:
            self._last.pop("rpdo")
            self._fault(EMCY_RPDO_TIMEOUT)
        period = self._od(0x1006) * 1e-6
        sync_timeout = deadline * 1e-3 if deadline else self.sync_loss_cycles * period
        last_sync = self._last.get("sync")
        if period and last_sync is not None and now - last_sync > sync_timeout:
            self._last.pop("sync")
            self._fault(EMCY_SYNC_LOST)

    def _fault(self, code: int):
        logger.info("emulated drive: fault 0x%04X", code)
        self.model.raise_fault(code, persistent=code in (EMCY_HEARTBEAT, EMCY_RPDO_TIMEOUT))
        self._send_emcy(code)

    def _send_model_emcy(self):
        for code in self.model.take_emcy():
            logger.info("emulated drive: fault 0x%04X", code)
            self._send_emcy(code)

    def _send_emcy(self, code: int):
        if self._emcy_allowed():
            self._send(pdo.EMCY_BASE + self.node_id, pdo.pack_emcy(code, self.model.error_register or 0x01))

    def _emcy_allowed(self) -> bool:
        """CiA 301: the EMCY service exists in NMT Pre-operational and Operational only; in Stopped
        (and while initialising) the drive sends none. The fault itself still happens: 0x603F,
        0x1001 and the statusword carry it, read once the master takes the drive out of Stopped."""
        return self.nmt_state in (NMT_PRE_OPERATIONAL, NMT_OPERATIONAL)

    def _send(self, can_id: int, data: bytes):
        if can_id in self.drop_tx:
            return
        delay = self.delay_tx.get(can_id)
        if delay:
            self._delayed.append((self._time() + delay, can_id, data))
            return
        self._transmit(can_id, data)

    def _transmit(self, can_id: int, data: bytes):
        self.bus.send(pdo.frame(can_id, data))
        self.frames_sent += 1
