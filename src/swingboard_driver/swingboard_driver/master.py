"""The CiA 402 master's cycle: read the drive's feedback, supervise, step the power state
machine toward the target, apply the torque (or not), and send - without ever blocking.

One :meth:`DriveMaster.cycle` per SYNC period, called by the cyclic thread.

Modes (``mode``, written to 0x6060 at configure; 0x6061 is checked before enabling and before
every command):

* CST (10): the host's torque goes to 0x6071 (clamped to ``max_torque``).
* CSP (8): the host sends, once per host control period, a crank position target, its velocity
  and a torque feed-forward. At every SYNC the master sends ``0x607A = q + v * (j * period)``
  (``j`` SYNCs since that command arrived: linear in position with the velocity given, as the
  interpolated modes of CiA 402 do), ``0x60B1 = v`` and ``0x60B2 = torque`` (clamped to
  ``max_torque``); the drive closes the position and velocity loops. ``j`` starts at the
  command's age in SYNCs (its stamp is the time its target is for, at most 20 cycles), so the
  transport latency from the host does not lag the target. A new target farther than
  ``following_window`` from the measured crank angle is refused (FOLLOWING_ERROR, quick stop).
  When the command goes stale
  while everything else is fine, the target comes to rest from where it was at
  ``hold_deceleration`` (a smooth stop, the last torque feed-forward) and is held there for up to
  ``command_hold_time`` from the last fresh command, then the brake takes over. The first command
  after a stale spell or after not commanding (enable) is joined without a jump: the difference
  between the target sent and the new command's decays critically damped with ``join_time``
  (position and velocity continuous), so a late host never makes the drive lunge. (A host stall on
  wall time stopped the target dead and then jumped it to the reference: a velocity step of the
  drive's loop at both ends, which on a loaded host tripped the monitor's board acceleration limit.)
* CSV (9): ``0x60B1 = v`` and ``0x60B2 = torque``; the drive closes the velocity loop.

While the drive is not enabled the target position is the actual one, so enabling is bumpless. Requests from other
threads (enable, halt, recover) are queued and answered through futures. Every fault latches
with its code and text; the reaction (zero torque with the power stage off, or a quick stop)
follows at once; only a recover request clears it, and only once its cause is gone.

CiA 402 conformance (issue 14): a recover is judged over ``recover_window`` s (a cause that goes
within it does not refuse it); a drive in Fault is reset from Fault only (Fault reaction active is
waited out, at most ``fault_reaction_timeout`` s) and the recover answers once the drive has left
Fault, or refuses after ``reset_check_time`` s. An EMCY is a fault only when the drive says so
(error register set and statusword fault bit, or no statusword deciding within
``emcy_decision_time`` s; torque is held at zero meanwhile); a warning is reported, not latched.
Bus error frames and the bus state are reported; bus off latches BUS_ERROR.
"""
from __future__ import annotations

import collections
import concurrent.futures
import enum
import math
import queue
from dataclasses import dataclass, field, replace

import can

from .cia402 import (MODE_CYCLIC_SYNCHRONOUS_POSITION, MODE_CYCLIC_SYNCHRONOUS_TORQUE, MODE_NAMES, DriveState,
                     EmcyClass, PowerStateMachine, ResetOutcome, Target, classify_emcy, state_from_statusword)
from .faults import (EMCY_HEARTBEAT, EMCY_RPDO_TIMEOUT, EMCY_SYNC_LOST, Fault, FaultLatch, Reaction,
                     describe_emcy)
from .pdo import NMT_OPERATIONAL, RxCommand
from .units import DriveScaling, PositionUnwrapper, wrap_int32

INHIBIT_COMMAND_STALE = 1
INHIBIT_SAFETY_NOT_OK = 2
INHIBIT_NOT_ENABLED = 4
INHIBIT_TORQUE_OFF = 8
INHIBIT_EMCY_UNDECIDED = 16      # an EMCY with its error register set, not yet judged fault or warning

POWERED = (DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE)
# A cycle later than this many periods (0.1 s at 1 kHz) means this master itself was not scheduled
# (host stall; shorter stalls are common on a shared host and must not hide a lost heartbeat).
# The drive's heartbeat is judged only over time the master was running to watch it; a stall long
# enough to matter trips the drive's own RPDO deadline, which the master latches from its EMCY.
STALL_CYCLES = 100
STALE_REACTIONS = ("halt", "quick_stop")
# Longest transport latency a CSP command's interpolation compensates (its age at arrival), cycles.
MAX_LEAD_CYCLES = 20


@dataclass(frozen=True)
class Supervision:
    """Limits the master supervises (SI at the crank).

    Attributes
    ----------
    max_torque : float
        N*m, commands are clamped to +-max_torque.
    over_torque : float
        N*m, |measured torque| above this latches OVER_TORQUE.
    over_speed : float
        rad/s, |crank velocity| above this latches OVER_SPEED.
    following_window : float
        rad, |setpoint - measured| crank angle allowed ...
    following_time : float
        s, ... for at most this long while torque is given.
    stale_hold_cycles : int
        Cycles without fresh TPDOs during which the last feedback and command are held.
    stale_fault_cycles : int
        Cycles without fresh TPDOs before STALE_FEEDBACK latches (torque is zero before).
    enable_timeout : float
        s, from the start of the walk to Operation enabled.
    heartbeat_timeout : float
        s without the drive's heartbeat before DRIVE_HEARTBEAT_LOST latches.
    acceleration_cutoff : float
        Hz, low-pass of the crank acceleration estimated from the velocity.
    command_hold_time : float
        s, CSP only: how long the drive holds the last target after the command went stale
        (0 = the brake at once, as in CST).
    fault_reaction_timeout : float
        s a fault reset waits for the drive to leave Fault reaction active.
    quick_stop_timeout : float
        s, the floor of the time in Quick stop active after which disable voltage is sent even if
        the drive has not reported the quick stop finished (statusword bit 10, 0x605A options
        5/6); the bound is the ramp from the crank speed at the link's 0x6085 deceleration plus
        ``quick_stop_margin`` when that is longer (``PowerStateMachine.quick_stop_bound``).
    quick_stop_margin : float
        s added to that ramp's duration.
    reset_check_time : float
        s after the fault reset during which the drive must leave Fault.
    recover_window : float
        s over which a recover request is judged: refused only if a cause stays present that long.
    emcy_decision_time : float
        s an EMCY with its error register set waits for a statusword saying fault or warning;
        then it is a fault.
    stale_reaction : str
        A stale (or torque-off) command while enabled: "halt" (bit 8, the drive holds powered)
        or "quick_stop" (0x605A).
    hold_deceleration : float
        rad/s^2 at the crank, CSP: the target's velocity ramps down at this rate while the command
        is stale (the quick-stop deceleration by default).
    join_time : float
        s, CSP: time constant of the critically damped join of a new command's target to the
        target sent (after a stale spell or on enable); 0 = jump to it.
    """

    max_torque: float = 34.0
    over_torque: float = 38.0
    over_speed: float = 2.5
    following_window: float = 0.2
    following_time: float = 0.1
    stale_hold_cycles: int = 2
    stale_fault_cycles: int = 20
    enable_timeout: float = 1.0
    heartbeat_timeout: float = 0.15
    acceleration_cutoff: float = 30.0
    command_hold_time: float = 0.0
    fault_reaction_timeout: float = 1.0
    quick_stop_timeout: float = 2.0
    quick_stop_margin: float = 0.5
    reset_check_time: float = 0.1
    recover_window: float = 0.1
    emcy_decision_time: float = 0.01
    stale_reaction: str = "halt"
    hold_deceleration: float = 4.0
    join_time: float = 0.1

    def __post_init__(self):
        if self.stale_reaction not in STALE_REACTIONS:
            raise ValueError(f"stale_reaction {self.stale_reaction!r} is not one of {', '.join(STALE_REACTIONS)}")


@dataclass
class CycleInput:
    """What the ROS side wants this cycle (already judged fresh or not by the command gate)."""

    torque: float = 0.0                  # N*m at the crank requested
    torque_allowed: bool = False         # fresh command and fresh OK/WARN safety status
    inhibit_flags: int = INHIBIT_SAFETY_NOT_OK
    stop_category: int | None = 0        # None = no stop; 0 = torque off now; 1 = quick stop
    setpoint_crank_angle: float | None = None   # rad, fresh reference for the following window
    target_crank_angle: float | None = None     # rad, CSP position target of the host command
    target_crank_velocity: float = 0.0          # rad/s, its velocity (feed-forward; CSV command)
    command_serial: int = 0                     # changes with every new host command
    command_age: float = 0.0                    # s since its stamp (the time its target is for)


@dataclass
class CycleOutput:
    now: float
    drive_state: DriveState
    crank_angle: float
    crank_velocity: float
    crank_acceleration: float
    measured_torque: float
    commanded_torque: float
    fault_flags: int
    inhibit_flags: int
    last_emcy_code: int
    feedback_fresh: bool
    stale_cycles: int
    controlword: int
    statusword: int
    has_feedback: bool
    target_crank_angle: float = math.nan        # rad, the position target sent (CSP), NaN if none
    target_crank_velocity: float = 0.0          # rad/s, the velocity offset sent (CSP/CSV)
    mode_display: int = 0                       # 0x6061


class Intent(enum.Enum):
    DISABLED = "disabled"
    ENABLED = "enabled"
    STOPPING = "stopping"        # quick stop, then disabled


@dataclass
class _Request:
    kind: str
    future: concurrent.futures.Future = field(default_factory=concurrent.futures.Future)


class DriveMaster:
    """Cycle logic over a link (:class:`~swingboard_driver.can_link.CanOpenLink` or the plant link)."""

    def __init__(self, link, scaling: DriveScaling, supervision: Supervision, cycle_period: float,
                 mode: int = MODE_CYCLIC_SYNCHRONOUS_TORQUE):
        if mode not in MODE_NAMES:
            raise ValueError(f"mode {mode} is not one of the cyclic synchronous modes {sorted(MODE_NAMES)}")
        self.mode = mode
        self.link = link
        self.scaling = scaling
        self.supervision = supervision
        self.cycle_period = cycle_period
        self.faults = FaultLatch()
        self.events: queue.SimpleQueue = queue.SimpleQueue()   # (text) for logs / /swingboard/events
        self.intent = Intent.DISABLED
        # The quick-stop ramp bound: the 0x6085 the master wrote (the link's settings), else the
        # supervision's stale-command deceleration (its default is the quick-stop deceleration).
        settings = getattr(link, "settings", None)
        self._psm = PowerStateMachine(fault_reaction_timeout=supervision.fault_reaction_timeout,
                                      quick_stop_timeout=supervision.quick_stop_timeout,
                                      quick_stop_deceleration=getattr(settings, "quick_stop_deceleration",
                                                                      supervision.hold_deceleration),
                                      quick_stop_margin=supervision.quick_stop_margin)
        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        self._unwrapper = PositionUnwrapper()
        self._state = DriveState.UNKNOWN
        self._statusword = 0
        self._mode_display = 0
        self._error_code = 0
        self._crank_angle = 0.0
        self._position = 0                       # increments, unwrapped 0x6064
        self._serial: int | None = None          # host command being interpolated
        self._base = (0.0, 0.0, 0.0)             # its position, velocity, torque
        self._since_command = 0                  # SYNCs since it arrived
        self._last_given: float | None = None    # when a fresh command was last applied (CSP hold)
        self._hold: tuple[float, float] | None = None   # (position, torque) to hold on a stale command
        self._sent: tuple[float, float] | None = None   # CSP target (rad) and velocity (rad/s) last sent
        self._join = (0.0, 0.0)                  # CSP: (offset rad, its rate rad/s) still to decay
        self._joining = True                     # the next new command joins from the target sent
        self._crank_velocity = 0.0
        self._crank_acceleration = 0.0
        self._measured_torque = 0.0
        self._has_feedback = False
        self._stale_cycles = 0
        self._cycles = 0
        self._last_emcy = 0
        self._last_send_error_cycle: int | None = None
        self._following_since: float | None = None
        self._following_error = 0.0
        self._enable_started: float | None = None
        self._waiting_for_mode = False
        self._pending_emcy: list = []          # [code, register, received at, feedback count then]
        self._feedback_count = 0
        self._recover: dict | None = None      # the recover request being judged / waiting for the reset
        self.warnings: collections.deque = collections.deque(maxlen=50)   # (now, text) reported, not latched
        self.bus_state = "active"
        self._last_cycle: float | None = None
        self._resumed_at = 0.0
        self.last_output: CycleOutput | None = None

    # -- requests from other threads --------------------------------------------------------------
    def request(self, kind: str) -> concurrent.futures.Future:
        """Queue "enable", "disable" (controlled stop), "halt" (quick stop) or "recover".

        The future resolves to (success, message) within a cycle or two.
        """
        request = _Request(kind)
        self._requests.put(request)
        return request.future

    # -- the cycle --------------------------------------------------------------------------------
    def cycle(self, now: float, inputs: CycleInput) -> CycleOutput:
        if (self.mode == MODE_CYCLIC_SYNCHRONOUS_POSITION and inputs.target_crank_angle is None
                and not inputs.inhibit_flags & INHIBIT_COMMAND_STALE):
            # A CSP command without a position target is no command: as if it were stale.
            inputs = replace(inputs, torque=0.0, torque_allowed=False,
                             inhibit_flags=inputs.inhibit_flags | INHIBIT_COMMAND_STALE)
        self._cycles += 1
        if self._last_cycle is None or now - self._last_cycle > STALL_CYCLES * self.cycle_period:
            self._resumed_at = now        # this master was not running: time it did not watch
        self._last_cycle = now
        self._read(now)
        self._supervise(now, inputs)
        while not self._requests.empty():
            request = self._requests.get_nowait()
            if request.kind == "recover":
                self._start_recover(request, now)
            else:
                request.future.set_result(self._handle(request.kind, now))
        self._step_recover(now)
        self._waiting_for_mode = False
        target = self._target(inputs, now)
        self._track_enable(now, target)
        controlword = self._psm.step(self._state, target, now, self._statusword, self._crank_velocity)
        inhibit = inputs.inhibit_flags
        if self._pending_emcy:
            inhibit |= INHIBIT_EMCY_UNDECIDED
        enabled = self._state == DriveState.OPERATION_ENABLED and target == Target.OPERATION_ENABLED
        if not enabled:
            inhibit |= INHIBIT_NOT_ENABLED
        give = (not inhibit and inputs.torque_allowed and not self.faults
                and self._stale_cycles <= self.supervision.stale_hold_cycles)
        command, torque, target_angle, target_velocity = self._command(now, inputs, give, enabled)
        try:
            self.link.exchange(controlword, command, now)
        except can.CanError as error:
            self._last_send_error_cycle = self._cycles
            self._latch(Fault.BUS_ERROR, f"send failed: {error}", now)
            torque = 0.0
        output = CycleOutput(now, self._state, self._crank_angle, self._crank_velocity, self._crank_acceleration,
                             self._measured_torque, torque, self.faults.flags, inhibit, self._last_emcy,
                             self._stale_cycles == 0, self._stale_cycles, controlword, self._statusword,
                             self._has_feedback, target_angle, target_velocity, self._mode_display)
        self.last_output = output
        return output

    # -- the command of this SYNC ---------------------------------------------------------------
    def _command(self, now: float, inputs: CycleInput, give: bool, enabled: bool):
        """(RxCommand, torque N*m sent, position target rad or NaN, velocity rad/s) of this SYNC."""
        scaling, limit = self.scaling, self.supervision.max_torque
        actual = wrap_int32(self._position)
        if self.mode == MODE_CYCLIC_SYNCHRONOUS_TORQUE:
            torque = max(-limit, min(limit, inputs.torque)) if give else 0.0
            raw = scaling.torque_per_mille(torque)
            return RxCommand(target_position=actual, target_torque=raw), scaling.crank_torque(raw) if give else 0.0, \
                math.nan, 0.0
        csp = self.mode == MODE_CYCLIC_SYNCHRONOUS_POSITION
        period = self.cycle_period
        if give and (inputs.target_crank_angle is not None or not csp):
            if inputs.command_serial != self._serial:       # a new host command: interpolate from it
                self._serial = inputs.command_serial
                if csp and abs(inputs.target_crank_angle - self._crank_angle) > self.supervision.following_window:
                    self._latch(Fault.FOLLOWING_ERROR, f"CSP target {inputs.target_crank_angle:.3f} rad is "
                                f"{inputs.target_crank_angle - self._crank_angle:+.3f} rad from the measured crank "
                                f"angle, beyond the window {self.supervision.following_window:.3f} rad", now)
                    self._forget()
                    return RxCommand(target_position=actual), 0.0, math.nan, 0.0
                self._base = (inputs.target_crank_angle if csp else self._crank_angle,
                              inputs.target_crank_velocity, max(-limit, min(limit, inputs.torque)))
                # The target is the reference at the command's stamp: start the interpolation
                # where it is now (transport latency compensated, at most the command timeout).
                self._since_command = min(round(inputs.command_age / period), MAX_LEAD_CYCLES)
                if csp and self._joining and self._sent is not None:
                    base, velocity, _ = self._base
                    position = base + velocity * self._since_command * period
                    sent, sent_velocity = self._sent
                    self._join = (sent + sent_velocity * period - position, sent_velocity - velocity)
                self._joining = False
            else:
                self._since_command += 1
            position, velocity, torque = self._base
            position += velocity * self._since_command * period
            if csp:
                offset, rate = self._decay_join()
                position, velocity = position + offset, velocity + rate
            self._hold, self._last_given = (position, torque), now
        elif enabled and self._holding(now, inputs):
            # A stale command: the target comes to rest smoothly from where it was, then stays.
            position, velocity = self._sent
            speed = max(0.0, abs(velocity) - self.supervision.hold_deceleration * period)
            velocity = math.copysign(speed, velocity)
            position += velocity * period
            torque = self._hold[1]
            self._hold, self._joining, self._join = (position, torque), True, (0.0, 0.0)
        else:
            # Not commanding: the target is where the drive is (enabling is bumpless), with the
            # host's torque as the feed-forward the drive starts from.
            self._forget()
            self._sent = (self._crank_angle, 0.0)
            torque = max(-limit, min(limit, inputs.torque)) if not self.faults else 0.0
            raw = RxCommand(target_position=actual, torque_offset=scaling.torque_per_mille(torque))
            return raw, 0.0, math.nan, 0.0
        if csp:
            self._sent = (position, velocity)
        raw_torque = scaling.torque_per_mille(torque)
        command = RxCommand(target_position=wrap_int32(round(scaling.position_increments(position))) if csp else actual,
                            velocity_offset=round(scaling.velocity_increments(velocity)),
                            torque_offset=raw_torque)
        return command, scaling.crank_torque(raw_torque), position if csp else math.nan, velocity

    def _forget(self):
        """No command being interpolated: the next one joins from the target sent."""
        self._hold, self._serial, self._joining, self._join = None, None, True, (0.0, 0.0)

    def _decay_join(self) -> tuple[float, float]:
        """One SYNC of the critically damped decay of the join offset; returns (offset, rate)."""
        offset, rate = self._join
        tau, dt = self.supervision.join_time, self.cycle_period
        if tau <= 0.0 or (offset == 0.0 and rate == 0.0):
            self._join = (0.0, 0.0)
            return self._join
        # Exact step of x'' = -x/tau^2 - 2x'/tau (stable for any dt).
        decay = math.exp(-dt / tau)
        a, b = offset, rate + offset / tau                 # x(t) = (a + b t) e^(-t/tau)
        offset = (a + b * dt) * decay
        rate = (b - (a + b * dt) / tau) * decay
        if abs(offset) < 1e-9 and abs(rate) < 1e-9:
            offset = rate = 0.0
        self._join = (offset, rate)
        return self._join

    def _holding(self, now: float, inputs: CycleInput) -> bool:
        """CSP: a stale host command (and nothing else wrong) is bridged by holding the last target."""
        return (self.mode == MODE_CYCLIC_SYNCHRONOUS_POSITION and self._hold is not None
                and self._last_given is not None and now - self._last_given <= self.supervision.command_hold_time
                and inputs.inhibit_flags in (INHIBIT_COMMAND_STALE, 0) and inputs.stop_category is None
                and not self.faults and self._stale_cycles <= self.supervision.stale_hold_cycles)

    # -- feedback ---------------------------------------------------------------------------------
    def _read(self, now: float):
        for event in self.link.take_events():
            if event[0] == "emcy":
                self._pending_emcy.append([event[1], event[2], now, self._feedback_count])
            elif event[0] == "bus":
                self._on_bus_state(event[1], event[2], now)
            elif event[0] == "malformed":
                self._latch(Fault.BUS_ERROR, event[1], now)
            elif event[0] == "bootup":
                self._latch(Fault.DRIVE_HEARTBEAT_LOST, "drive sent a boot-up message while operational (reset)", now)
        feedback = self.link.take_feedback()
        if feedback is None:
            if self._cycles > 1:
                self._stale_cycles += 1
            self._decide_emcys(now)
            return
        self._stale_cycles = 0
        tpdo1, tpdo2 = feedback.tpdo1, feedback.tpdo2
        self._statusword = tpdo1.statusword
        self._state = state_from_statusword(tpdo1.statusword)
        self._mode_display = tpdo2.mode_display
        self._error_code = tpdo2.error_code
        velocity = self.scaling.crank_velocity(tpdo2.velocity)
        if self._has_feedback:
            alpha = 1.0 - math.exp(-2.0 * math.pi * self.supervision.acceleration_cutoff * self.cycle_period)
            derivative = (velocity - self._crank_velocity) / self.cycle_period
            self._crank_acceleration += alpha * (derivative - self._crank_acceleration)
        self._crank_velocity = velocity
        self._position = self._unwrapper.update(tpdo1.position)
        self._crank_angle = self.scaling.crank_angle(self._position)
        self._measured_torque = self.scaling.crank_torque(tpdo1.torque)
        self._has_feedback = True
        self._decide_emcys(now)
        self._feedback_count += 1

    def _decide_emcys(self, now: float):
        """Judge the waiting EMCYs by the statusword sampled after them (see :func:`classify_emcy`)."""
        waiting = []
        for entry in self._pending_emcy:
            code, register, received, count = entry
            statusword = self._statusword if self._feedback_count > count else None
            kind = classify_emcy(code, register, statusword)
            if kind == EmcyClass.UNDECIDED and now - received >= self.supervision.emcy_decision_time:
                kind = EmcyClass.FAULT                     # nothing said warning in time: a fault
            if kind == EmcyClass.FAULT:
                self._on_emcy(code, register, now)
            elif kind == EmcyClass.WARNING:
                self._on_warning(code, register, now)
            elif kind == EmcyClass.UNDECIDED:
                waiting.append(entry)
        self._pending_emcy = waiting

    def _on_warning(self, code: int, register: int, now: float):
        self._last_emcy = code
        text = (f"EMCY 0x{code:04X} ({describe_emcy(code)}), error register 0x{register:02X}: "
                "a warning, the drive keeps operating")
        self.warnings.append((now, text))
        self.events.put(f"driver warning: {text}")

    def _on_bus_state(self, state: str, text: str, now: float):
        previous, self.bus_state = self.bus_state, state if state != "error" else self.bus_state
        if state == "bus_off":
            self._last_send_error_cycle = self._cycles
            self._latch(Fault.BUS_ERROR, f"CAN bus off ({text})", now)
        elif state != previous or state == "error":
            self.warnings.append((now, f"CAN bus: {text}"))
            self.events.put(f"driver bus: {text}")

    def _on_emcy(self, code: int, register: int, now: float):
        self._last_emcy = code
        text = f"EMCY 0x{code:04X} ({describe_emcy(code)}), error register 0x{register:02X}"
        self._latch(Fault.EMCY, text, now)
        if code == EMCY_HEARTBEAT:
            self._latch(Fault.MASTER_HEARTBEAT_LOST, "the drive lost the master's heartbeat (EMCY 0x8130)", now)
        elif code in (EMCY_RPDO_TIMEOUT, EMCY_SYNC_LOST):
            self._latch(Fault.SYNC_LOST, f"the drive missed RPDO/SYNC ({text})", now)

    # -- supervision ------------------------------------------------------------------------------
    def _supervise(self, now: float, inputs: CycleInput):
        s = self.supervision
        if self._stale_cycles >= s.stale_fault_cycles:
            self._latch(Fault.STALE_FEEDBACK, f"no TPDOs for {self._stale_cycles} cycles "
                        f"(limit {s.stale_fault_cycles})", now)
        age = self._heartbeat_age(now)
        if age > s.heartbeat_timeout:
            self._latch(Fault.DRIVE_HEARTBEAT_LOST, f"no drive heartbeat for {age:.3f} s "
                        f"(limit {s.heartbeat_timeout:.3f} s)", now)
        elif self.link.drive_nmt_state != NMT_OPERATIONAL:
            self._latch(Fault.DRIVE_HEARTBEAT_LOST, f"drive heartbeat reports NMT state {self.link.drive_nmt_state}, "
                        "not OPERATIONAL", now)
        resetting = self._recover is not None and self._recover["phase"] == "reset"
        if (self._state in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE) and self._stale_cycles == 0
                and not self._psm.fault_reset_pending and not resetting):
            self._latch(Fault.DRIVE_FAULT, f"drive in {self._state.name} (0x603F = 0x{self._error_code:04X}, "
                        f"{describe_emcy(self._error_code)})", now)
        if self._stale_cycles or not self._has_feedback:
            return                                           # never judge motion on stale data
        if abs(self._crank_velocity) > s.over_speed:
            self._latch(Fault.OVER_SPEED, f"crank velocity {self._crank_velocity:.3f} rad/s "
                        f"beyond {s.over_speed:.3f} rad/s", now)
        if abs(self._measured_torque) > s.over_torque:
            self._latch(Fault.OVER_TORQUE, f"measured torque {self._measured_torque:.2f} N*m "
                        f"beyond {s.over_torque:.2f} N*m", now)
        self._supervise_following(now, inputs)

    def _heartbeat_age(self, now: float) -> float:
        return min(self.link.drive_heartbeat_age(now), now - self._resumed_at)

    def _supervise_following(self, now: float, inputs: CycleInput):
        s = self.supervision
        tracking = (inputs.setpoint_crank_angle is not None and inputs.torque_allowed
                    and self._state == DriveState.OPERATION_ENABLED)
        self._following_error = (inputs.setpoint_crank_angle - self._crank_angle) if tracking else 0.0
        if not tracking or abs(self._following_error) <= s.following_window:
            self._following_since = None
            return
        if self._following_since is None:
            self._following_since = now
        if now - self._following_since >= s.following_time:
            self._latch(Fault.FOLLOWING_ERROR, f"following error {self._following_error:.3f} rad beyond "
                        f"{s.following_window:.3f} rad for {now - self._following_since:.3f} s", now)

    def _latch(self, fault: Fault, text: str, now: float):
        if self.faults.latch(fault, text, now):
            self.events.put(f"driver fault {fault.name.lower()}: {text}")

    def _cause_present(self, fault: Fault, now: float) -> str | None:
        """Why ``fault`` cannot be cleared yet, or None."""
        s = self.supervision
        if fault == Fault.DRIVE_HEARTBEAT_LOST and (self._heartbeat_age(now) > s.heartbeat_timeout
                                                    or self.link.drive_nmt_state != NMT_OPERATIONAL):
            return "the drive's heartbeat is still missing or not OPERATIONAL"
        if fault == Fault.MASTER_HEARTBEAT_LOST and not getattr(self.link, "heartbeat_enabled", True):
            return "the master's heartbeat is not being sent"
        if fault == Fault.BUS_ERROR and self._last_send_error_cycle is not None \
                and self._cycles - self._last_send_error_cycle < 10:
            return "sending on the bus still fails"
        if fault == Fault.BUS_ERROR and self.bus_state == "bus_off":
            return "the CAN bus is off"
        if fault == Fault.STALE_FEEDBACK and self._stale_cycles > 0:
            return "TPDOs still missing"
        if fault == Fault.OVER_SPEED and abs(self._crank_velocity) > s.over_speed:
            return f"crank velocity {self._crank_velocity:.3f} rad/s still beyond the limit"
        if fault == Fault.OVER_TORQUE and abs(self._measured_torque) > s.over_torque:
            return f"measured torque {self._measured_torque:.2f} N*m still beyond the limit"
        if fault == Fault.FOLLOWING_ERROR and abs(self._following_error) > s.following_window:
            return f"following error {self._following_error:.3f} rad still beyond the window"
        return None

    # -- requests and targets -----------------------------------------------------------------------
    def _handle(self, kind: str, now: float) -> tuple[bool, str]:
        if kind == "enable":
            if self.faults:
                return False, "faults latched, recover first: " + "; ".join(self.faults.texts())
            self.intent = Intent.ENABLED
            self._enable_started = None
            return True, "enabling: walking to Operation enabled"
        if kind in ("disable", "halt"):
            self.intent = Intent.STOPPING if self._state in POWERED else Intent.DISABLED
            return True, "quick stop, then disabled" if self.intent == Intent.STOPPING else "disabled"
        return False, f"unknown request {kind!r}"

    # -- recover: judged over a window, then the drive's fault reset from Fault ----------------------
    def _causes(self, now: float) -> list[str]:
        return [f"{fault.name.lower()}: {cause}" for fault in list(self.faults.active)
                if (cause := self._cause_present(fault, now))]

    def _start_recover(self, request: _Request, now: float):
        if self._recover is not None:                     # one at a time: the new one answers with the old
            self._recover["futures"].append(request.future)
            return
        self._recover = dict(futures=[request.future], since=now, phase="judge")
        self.intent = Intent.DISABLED                     # never re-enable by itself

    def _answer_recover(self, result: tuple[bool, str]):
        for future in self._recover["futures"]:
            future.set_result(result)
        self._recover = None

    def _step_recover(self, now: float):
        recover = self._recover
        if recover is None:
            return
        s = self.supervision
        if recover["phase"] == "judge":
            causes = self._causes(now)
            if self._stale_cycles and self._state in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
                causes.append("no fresh statusword from the drive in Fault")
            if causes:
                if now - recover["since"] >= s.recover_window:
                    self._answer_recover((False, "cause still present: " + "; ".join(causes)))
                return
            if self._state in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE) and self._stale_cycles == 0:
                self._psm.request_fault_reset(now)
                recover.update(phase="reset", since=now)
                return
            self._clear_all(now)
            return
        outcome = self._psm.reset_outcome
        if self._psm.fault_reset_pending:
            return
        if outcome == ResetOutcome.TIMEOUT:
            self._latch(Fault.DRIVE_FAULT, f"drive still in Fault reaction active {s.fault_reaction_timeout:.3f} s "
                        "after the recover: no fault reset sent", now)
            self._answer_recover((False, f"the drive stayed in Fault reaction active for "
                                         f"{s.fault_reaction_timeout:.3f} s (fault_reaction_timeout)"))
            return
        if recover.get("sent_at") is None:
            recover["sent_at"] = now
        if self._state not in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
            self._clear_all(now)
        elif now - recover["sent_at"] > s.reset_check_time:
            self._answer_recover((False, f"the drive stays in Fault {s.reset_check_time:.3f} s after the fault "
                                         f"reset (0x603F = 0x{self._error_code:04X}, {describe_emcy(self._error_code)})"))

    def _clear_all(self, now: float):
        cleared = ", ".join(fault.name.lower() for fault in self.faults.active) or "nothing"
        for fault in list(self.faults.active):
            self.faults.clear(fault, now)
        self._last_emcy = 0
        self.intent = Intent.DISABLED
        self.events.put(f"driver recovered (cleared {cleared})")
        self._answer_recover((True, f"cleared {cleared}; drive disabled, call enable to give torque"))

    def _target(self, inputs: CycleInput, now: float) -> Target:
        powered = self._state in POWERED
        if self.faults:
            quick = self.faults.reaction() == Reaction.QUICK_STOP and powered
            return Target.QUICK_STOP if quick else Target.SWITCH_ON_DISABLED
        if self.intent == Intent.STOPPING:
            if powered:
                return Target.QUICK_STOP
            self.intent = Intent.DISABLED
        if self.intent == Intent.DISABLED:
            return Target.SWITCH_ON_DISABLED
        if inputs.stop_category == 1:
            return Target.QUICK_STOP if powered else Target.SWITCHED_ON
        if inputs.stop_category is not None or inputs.inhibit_flags & INHIBIT_SAFETY_NOT_OK:
            return Target.SWITCHED_ON                      # power stage off, brake holds
        if inputs.inhibit_flags & (INHIBIT_COMMAND_STALE | INHIBIT_TORQUE_OFF) and not (
                self._state == DriveState.OPERATION_ENABLED and self._holding(now, inputs)):
            # No torque to give: the drive stops the crank itself and holds it, with the power stage
            # on (halt, bit 8, on its 0x605D ramp), or quick-stops (0x605A), as configured; never a
            # power-stage and brake cycle at every controller hiccup. A drive not yet powered stays
            # off (the brake holds) until a fresh command arrives.
            # (CSP bridges a short stale spell by holding the last target: see _holding.)
            if self._state == DriveState.OPERATION_ENABLED:
                return Target.HALT if self.supervision.stale_reaction == "halt" else Target.QUICK_STOP
            if self._state == DriveState.QUICK_STOP_ACTIVE and self.supervision.stale_reaction == "quick_stop":
                return Target.QUICK_STOP
            return Target.SWITCHED_ON
        if self._mode_display != self.mode:
            self._waiting_for_mode = True                  # never enable before 0x6061 shows the mode
            return Target.SWITCHED_ON
        return Target.OPERATION_ENABLED

    def _track_enable(self, now: float, target: Target):
        wanted = target == Target.OPERATION_ENABLED or self._waiting_for_mode
        if not wanted or self._state == DriveState.OPERATION_ENABLED:
            self._enable_started = None
            return
        if self._enable_started is None:
            self._enable_started = now
        elif now - self._enable_started > self.supervision.enable_timeout:
            self._latch(Fault.ENABLE_TIMEOUT, f"drive not in Operation enabled after {now - self._enable_started:.3f} s "
                        f"(limit {self.supervision.enable_timeout:.3f} s), stuck in {self._state.name}, "
                        f"mode display {self._mode_display}", now)

    @property
    def drive_state(self) -> DriveState:
        return self._state
