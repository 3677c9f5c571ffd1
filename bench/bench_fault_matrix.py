"""Fault matrix: each fault caused on the simulated bed, one bed per fault, and what became of it.

Every row brings the whole bed up as real node processes (``swingboard_bringup.bringup.Session``,
the code of ``swingboard-session``: config/<node>.yaml, sim_can backend = the CiA 402 master and
the emulated drive on a virtual CAN bus, lockstep on simulated time, the per-bed safety key) on a
ROS domain of its own, starts a short head session, lets the board move for ``--settle`` s of
simulated time, causes the fault the way it happens in the field (a process killed or stopped, a
second publisher on a topic, a service call, a CAN fault injected into the emulated drive, a
parameter request), watches for ``--observe`` s of simulated time and shuts the bed down in
order. The two supervisor rows run ``swingboard-session`` itself as a process and kill it; the
bad-params row runs it with a broken params file.

Per fault it prints, from the session's own bag read back with the ``mcap`` library (indexed
reader, not the project's reader):
  * detection: the first reaction after the fault on simulated time (s after the fault) and who
    reacted: a SafetyStatus STOP (its fault codes), the driver (BoardState fault or inhibit
    flags), a refusal (parameter service, bring-up) with its reason;
  * torque zero: whether the applied torque (BoardState.commanded_torque) went to 0 and stayed 0
    to the end of the record, and when (s after the fault); for faults that must not stop the
    therapy (refused widening, a spoof that is ignored) whether torque was ever applied when it
    must not have been;
  * record: the bag opens with the indexed reader and counts what metadata.yaml says (after
    ``swingboard-bag reindex`` for a killed recorder), and the largest gap between consecutive
    BoardState stamps (simulated time) against the control period.
Plus the load average before and after. Usage:

    .venv/bin/python bench/bench_fault_matrix.py [--only NAME,...] [--json OUT] [--table FILE...]

``--only`` runs some rows (``--list`` names them); ``--json`` appends each row as one JSON line;
``--table`` prints the markdown table of JSON-line files (in the order above; a fault found in
several files takes its last row). A benchmark: its figures depend on the
host; the liveness assertions live in tests/test_system_faults.py and the node tests.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from typing import Callable

from session_runner import reexec_under_env_sh

ROOT = pathlib.Path(__file__).resolve().parents[1]
ENV_MARKER = "SWINGBOARD_BENCH_FAULT_MATRIX_ENV"
DOMAIN_IDS = range(60, 100)
FAST_SESSION = ["--set", "trajectory_generator:board_speed_deg_s:=6.0",
                "--set", "trajectory_generator:flexion_deg:=10.0",
                "--set", "trajectory_generator:extension_deg:=10.0",
                "--set", "trajectory_generator:hold_flexion:=0.3",
                "--set", "trajectory_generator:hold_extension:=0.3",
                "--set", "trajectory_generator:warmup_start_fraction:=0.8"]
BED_ARGS = ["--cycles", "20", "--backend", "sim_can", "--set", "driver:fault_injection:=true", "--no-report"]


# --- reading the record (mcap library) ------------------------------------------------------------
def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@dataclass
class Record:
    """What the bag holds, read with mcap's indexed reader; ``error`` when it could not be read so."""

    boards: list = field(default_factory=list)     # (stamp ns, torque, drive state, fault, inhibit, board angle)
    safety: list = field(default_factory=list)     # (stamp ns, level, category, latched, codes)
    counts: dict = field(default_factory=dict)
    metadata_counts: dict = field(default_factory=dict)
    error: str = ""


def read_record(run_dir: pathlib.Path) -> Record:
    """Board states and safety statuses of a bag, by the mcap library's indexed reader."""
    import yaml
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from swingboard_msgs.msg import BoardState, SafetyStatus

    record = Record()
    files = sorted(run_dir.glob("*.mcap"))
    if not files:
        record.error = "no .mcap file"
        return record
    try:
        info = yaml.safe_load((run_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        record.metadata_counts = {t["topic_metadata"]["name"]: t["message_count"]
                                  for t in info["topics_with_message_count"] if t["message_count"]}
    except (OSError, KeyError, TypeError, yaml.YAMLError) as error:
        record.error = f"metadata.yaml: {error}"
    types = {"/swingboard/board_state": BoardState, "/swingboard/safety_status": SafetyStatus}
    try:
        for path in files:
            with open(path, "rb") as stream:
                reader = make_reader(stream)
                if reader.get_summary() is None:
                    raise ValueError(f"{path.name}: no summary (indexed reading impossible)")
                for _, channel, message in reader.iter_messages():
                    record.counts[channel.topic] = record.counts.get(channel.topic, 0) + 1
                    kind = types.get(channel.topic)
                    if kind is None:
                        continue
                    decoded = deserialize_message(message.data, kind)
                    if kind is BoardState:
                        record.boards.append((_ns(decoded.header.stamp), decoded.commanded_torque,
                                              decoded.drive_state, decoded.fault_flags, decoded.inhibit_flags,
                                              decoded.board_angle))
                    else:
                        record.safety.append((_ns(decoded.header.stamp), decoded.level, decoded.stop_category,
                                              decoded.latched, tuple(f.code for f in decoded.active_faults)))
    except Exception as error:   # what the independent reader refuses is the finding
        record.error = (record.error + "; " if record.error else "") + f"{type(error).__name__}: {error}"
    record.boards.sort()
    record.safety.sort()
    return record


def record_verdict(record: Record) -> tuple[str, float]:
    """``(text, largest BoardState gap s)``: intact = indexed reading works, counts agree, no gap."""
    if record.error:
        return f"NOT readable: {record.error}", math.nan
    if record.counts != record.metadata_counts:
        differing = {t: (record.counts.get(t, 0), record.metadata_counts.get(t, 0))
                     for t in set(record.counts) | set(record.metadata_counts)
                     if record.counts.get(t, 0) != record.metadata_counts.get(t, 0)}
        return f"counts differ from metadata.yaml: {differing}", math.nan
    stamps = [b[0] for b in record.boards]
    gaps = sorted(b - a for a, b in zip(stamps, stamps[1:]))
    if not gaps:
        return "no board state", math.nan
    period, largest = gaps[len(gaps) // 2], gaps[-1]
    intact = largest <= 2.5 * period
    return (("intact" if intact else "GAP") + f" ({sum(record.counts.values())} msgs, max BoardState gap "
            f"{largest * 1e-6:.1f} ms, period {period * 1e-6:.1f} ms)"), largest * 1e-9


def torque_off_after(record: Record, after_ns: int) -> float | None:
    """Stamp (ns) from which the applied torque stays 0 to the end of the record, None if it does not."""
    off = None
    for stamp, torque, *_ in record.boards:
        if stamp < after_ns:
            continue
        if torque != 0.0:
            off = None
        elif off is None:
            off = stamp
    return off


def first_reaction(record: Record, after_ns: int) -> tuple[float | None, str]:
    """Earliest STOP or driver fault/inhibit after ``after_ns``: (stamp ns, who and what)."""
    from swingboard_msgs.msg import BoardState

    candidates = []
    for stamp, level, category, latched, codes in record.safety:
        if stamp >= after_ns and level == 2:
            candidates.append((stamp, f"monitor STOP Cat {category} {','.join(map(str, codes))}"))
            break
    for stamp, _, _, faults, inhibit, _ in record.boards:
        if stamp >= after_ns and (faults or inhibit & BoardState.INHIBIT_SAFETY_NOT_OK):
            what = f"driver fault flags 0x{faults:x}" if faults else "driver: safety heartbeat not OK"
            candidates.append((stamp, what))
            break
    return min(candidates) if candidates else (None, "none")


# --- the bed ------------------------------------------------------------------------------------
class Bed:
    """One brought-up bed on a reserved domain (the bench process is its supervisor)."""

    def __init__(self, base: pathlib.Path, extra_args=()):
        from swingboard_bringup import bringup

        self.run_dir = base / "run"
        self.run_dir.mkdir(parents=True)
        args = bringup.parse_args(["--runs-dir", str(base), *FAST_SESSION, *BED_ARGS, *extra_args])
        self.session = bringup.Session(args, self.run_dir)
        try:
            self.session.bring_up(ROOT / "config")
        except BaseException:
            self.session.close()     # never leave a bed running
            raise

    @property
    def client(self):
        return self.session.client

    def pid(self, node: str) -> int:
        return self.session.processes.get(node).process.pid

    def start_moving(self, settle: float) -> None:
        from swingboard_common import names

        self.session.command(names.SESSION_START, "fault matrix")
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            self.client.spin_for(0.1)
            status = self.session.latest.get("session")
            if status is not None and status.state_name in ("WARMUP", "RUNNING"):
                break
        self.session.spin_until_time(self.session.now() + settle)

    def spin_for_sim(self, seconds: float, wall_limit: float = 60.0) -> None:
        self.session.spin_until_time(self.session.now() + seconds, timeout_sec=wall_limit)

    def close(self) -> dict:
        return self.session.close()


def _publish_for(bed: Bed, seconds: float, period: float, publish: Callable[[], None]) -> int:
    count = 0
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        publish()
        count += 1
        bed.client.spin_for(period)
    return count


def _stamp_now(bed: Bed, message, offset: float = 0.0) -> None:
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(
        int(round((bed.session.now() + offset) * 1e9)), 1_000_000_000)


# --- the faults -----------------------------------------------------------------------------------
@dataclass
class Outcome:
    notes: list = field(default_factory=list)
    refused: str = ""                 # a refusal that is the reaction (parameter service, bring-up)
    must_keep_torque: bool = False    # the therapy must go on (the fault is refused or ignored)
    guard_from: float | None = None   # sim s from which no torque may be applied (spoofed OK)
    guard_until: float | None = None
    envelope_deg: float | None = None  # report the largest board angle after the fault against it


def fault_spoof_safety_ok(bed: Bed, out: Outcome) -> None:
    from swingboard_common import names, qos
    from swingboard_msgs.msg import SafetyStatus
    from swingboard_msgs.srv import Command

    response = bed.client.call(Command, names.EMERGENCY_STOP, Command.Request(reason="fault matrix"))
    out.notes.append(f"e-stop: {response.message}")
    bed.spin_for_sim(3.0)        # the Category 1 ramp and the disable are over
    publisher = bed.client.node.create_publisher(SafetyStatus, names.SAFETY_STATUS, qos.STATUS)
    sequence = [10 ** 9]
    out.guard_from = bed.session.now()

    def spoof():
        message = SafetyStatus(level=SafetyStatus.LEVEL_OK, stop_category=SafetyStatus.STOP_CATEGORY_NONE,
                               latched=False, sequence=sequence[0])
        sequence[0] += 1
        message.header.frame_id = names.SAFETY_MONITOR
        _stamp_now(bed, message)
        publisher.publish(message)

    sent = _publish_for(bed, 3.0, 0.01, spoof)
    out.guard_until = bed.session.now()
    out.notes.append(f"{sent} unsigned SafetyStatus OK sent over 3 s wall during the latched STOP")


def fault_spoof_session_idle(bed: Bed, out: Outcome) -> None:
    from swingboard_bringup.parameter_tool import ParameterRefused, set_value
    from swingboard_common import names, qos
    from swingboard_msgs.msg import SessionStatus

    publisher = bed.client.node.create_publisher(SessionStatus, names.SESSION_STATUS, qos.LATCHED)
    sequence = [10 ** 9]

    def spoof():
        message = SessionStatus(state=SessionStatus.STATE_IDLE, state_name="IDLE", sequence=sequence[0])
        sequence[0] += 1
        _stamp_now(bed, message)
        publisher.publish(message)

    sent = _publish_for(bed, 1.0, 0.05, spoof)
    out.must_keep_torque = True
    try:
        set_value(bed.client, names.SAFETY_MONITOR, "board_state_timeout", "0.2")
        out.notes.append(f"{sent} unsigned IDLE sent; widening board_state_timeout 0.1 -> 0.2 ACCEPTED")
    except ParameterRefused as error:
        out.refused = f"widening refused: {error}"
        out.notes.append(f"{sent} unsigned SessionStatus IDLE sent first")


def _signal(node: str, sig: int, resume_after: float | None = None):
    def cause(bed: Bed, out: Outcome) -> None:
        pid = bed.pid(node)
        before = bed.session.now()
        os.kill(pid, sig)
        if resume_after is not None:
            deadline = time.monotonic() + resume_after
            while time.monotonic() < deadline:
                bed.client.spin_for(0.05)
            os.kill(pid, signal.SIGCONT)
            out.notes.append(f"{node} stopped {resume_after:g} s wall, then continued; simulated time went on "
                             f"{bed.session.now() - before:.3f} s meanwhile")
        else:
            out.notes.append(f"{node} {signal.Signals(sig).name}")
    return cause


def _inject(**request_fields):
    def cause(bed: Bed, out: Outcome) -> None:
        from swingboard_common import names
        from swingboard_msgs.srv import InjectFault

        response = bed.client.call(InjectFault, f"/{names.DRIVER}/inject_fault", InjectFault.Request(**request_fields))
        out.notes.append(f"inject_fault: {response.message}")
    return cause


def _torque_commands(torque: float, stamp_offset: float, count: int = 20):
    def cause(bed: Bed, out: Outcome) -> None:
        from swingboard_common import names, qos
        from swingboard_msgs.msg import TorqueCommand

        publisher = bed.client.node.create_publisher(TorqueCommand, names.TORQUE_COMMAND, qos.CONTROL)

        def send():
            message = TorqueCommand(torque=torque, feedforward_torque=torque, source="fault matrix")
            _stamp_now(bed, message, stamp_offset)
            publisher.publish(message)

        sent = _publish_for(bed, count * 0.005, 0.005, send)
        out.notes.append(f"{sent} TorqueCommand torque={torque} stamped now{stamp_offset:+g} s")
    return cause


def fault_over_speed(bed: Bed, out: Outcome) -> None:
    from swingboard_bringup.parameter_tool import set_value
    from swingboard_common import names

    out.notes.append(set_value(bed.client, names.SAFETY_MONITOR, "max_board_speed", "0.02")
                     + " (narrowing: the board moves faster than that)")


def fault_widen_limit(bed: Bed, out: Outcome) -> None:
    from swingboard_bringup.parameter_tool import ParameterRefused, set_value
    from swingboard_common import names

    out.must_keep_torque = True
    try:
        set_value(bed.client, names.CONTROLLER, "safety_timeout", "1.0")
        out.notes.append("controller safety_timeout 0.1 -> 1.0 ACCEPTED")
    except ParameterRefused as error:
        out.refused = f"refused: {error}"


ENVELOPE_DEG = (20.0, 22.0)   # 0x607D of the runaway row (flexion, extension): the shipped session range


def fault_runaway(bed: Bed, out: Outcome) -> None:
    """The controller replaced by a stand-in commanding a constant +20 N*m (a runaway host)."""
    from swingboard_common import names, qos
    from swingboard_msgs.msg import TorqueCommand

    os.kill(bed.pid("controller"), signal.SIGKILL)
    publisher = bed.client.node.create_publisher(TorqueCommand, names.TORQUE_COMMAND, qos.CONTROL)

    def send():
        message = TorqueCommand(torque=20.0, feedforward_torque=20.0, source="runaway stand-in")
        _stamp_now(bed, message)
        publisher.publish(message)

    sent = _publish_for(bed, 3.0, 0.002, send)
    out.notes.append(f"controller SIGKILL, {sent} stand-in TorqueCommand +20 N*m over 3 s wall")
    out.envelope_deg = ENVELOPE_DEG


DRIFT_RATE = 0.15        # rad/s at the crank: how fast the drifting stand-in's target leaves the setpoint


def fault_drifting_target(bed: Bed, out: Outcome) -> None:
    """The controller replaced by a stand-in whose CSP target leaves the generator's setpoint
    slowly (``DRIFT_RATE`` at the crank), with the model's torque feed-forward of that target: a
    smooth motion the drive follows exactly (no drive following error, no acceleration or
    interaction torque to speak of). Only the setpoint checks can see it: the master's following
    window (0.2 rad at the crank for 0.1 s) and the monitor's tracking error 105 (5 deg of board
    angle for 0.05 s); which is first depends on d(board)/d(crank) where the board is."""
    from swingboard_common import names, qos
    from swingboard_dynamics import Linkage, LinkageDynamics, default_config
    from swingboard_msgs.msg import TherapySetpoint, TorqueCommand

    config = default_config()
    dynamics, linkage = LinkageDynamics(config), Linkage(config)
    latest = {}
    bed.client.node.create_subscription(TherapySetpoint, names.SETPOINT,
                                        lambda message: latest.__setitem__("setpoint", message), qos.CONTROL)
    deadline = time.monotonic() + 10.0
    while "setpoint" not in latest and time.monotonic() < deadline:
        bed.client.spin_for(0.01)
    os.kill(bed.pid("controller"), signal.SIGKILL)
    publisher = bed.client.node.create_publisher(TorqueCommand, names.TORQUE_COMMAND, qos.CONTROL)
    start = bed.session.now()
    ratio = None

    def send():
        nonlocal ratio
        setpoint = latest["setpoint"]
        drift = DRIFT_RATE * max(0.0, bed.session.now() - start)
        q, qd = setpoint.crank_angle + drift, setpoint.crank_velocity + DRIFT_RATE
        if ratio is None:
            step = 1e-4
            ratio = abs(linkage.board_angle(q + step) - linkage.board_angle(q - step)) / (2 * step)
        torque = dynamics.feedforward_torque(q, qd, setpoint.crank_acceleration)
        message = TorqueCommand(torque=torque, feedforward_torque=torque, source="drifting stand-in",
                                crank_angle_target=q, crank_velocity_feedforward=qd)
        _stamp_now(bed, message)
        publisher.publish(message)

    sent = 0
    wall_limit = time.monotonic() + 30.0
    while bed.session.now() - start < 2.5 and time.monotonic() < wall_limit:
        send()
        sent += 1
        bed.client.spin_for(0.002)
    out.notes.append(f"controller SIGKILL, {sent} stand-in TorqueCommands, CSP target = setpoint + "
                     f"{DRIFT_RATE:g} rad/s x t at the crank for {bed.session.now() - start:.2f} s simulated; "
                     f"d(board)/d(crank) {ratio:.3f} at the start: 5 deg of board = "
                     f"{math.radians(5.0) / ratio:.3f} rad of crank (the master's window 0.2 rad)")


@dataclass(frozen=True)
class Fault:
    name: str
    what: str
    cause: Callable | None = None
    observe: float = 2.5
    kind: str = "bed"          # bed | supervisor | params
    keeps_torque: bool = False  # not in the safety chain: the therapy goes on (the recorder)
    bed_args: tuple = ()        # extra swingboard-session options of this row's bed


FAULTS = [
    Fault("spoof_safety_ok", "spoofed SafetyStatus OK (unsigned, 100 Hz) during a latched e-stop",
          fault_spoof_safety_ok, observe=0.5),
    Fault("spoof_session_idle", "spoofed SessionStatus IDLE, then widening board_state_timeout",
          fault_spoof_session_idle, observe=1.0),
    Fault("supervisor_sigkill", "swingboard-session (the supervisor) SIGKILL", kind="supervisor"),
    Fault("supervisor_sighup", "swingboard-session (the supervisor) SIGHUP", kind="supervisor"),
    Fault("recorder_sigkill", "recorder SIGKILL", _signal("recorder", signal.SIGKILL), observe=1.0,
          keeps_torque=True),
    Fault("controller_sigkill", "controller SIGKILL", _signal("controller", signal.SIGKILL)),
    Fault("controller_sigstop", "controller SIGSTOP 4 s wall, then SIGCONT",
          _signal("controller", signal.SIGSTOP, resume_after=4.0)),
    Fault("generator_sigkill", "trajectory generator SIGKILL", _signal("trajectory_generator", signal.SIGKILL)),
    Fault("monitor_sigkill", "safety monitor SIGKILL", _signal("safety_monitor", signal.SIGKILL)),
    Fault("monitor_sigstop", "safety monitor SIGSTOP 4 s wall, then SIGCONT",
          _signal("safety_monitor", signal.SIGSTOP, resume_after=4.0)),
    Fault("drive_emcy", "drive EMCY 0x8611 (following error)", _inject(fault=1, emcy_code=0x8611)),
    Fault("drive_heartbeat_lost", "drive heartbeat stops", _inject(fault=2)),
    Fault("nan_torque", "NaN TorqueCommand (second publisher)", _torque_commands(math.nan, 0.0)),
    Fault("future_command", "TorqueCommand 3 N*m stamped +1 h", _torque_commands(3.0, 3600.0)),
    Fault("patient_resists", "patient resists with 60 N*m at the crank (FAULT_PATIENT_TORQUE)",
          _inject(fault=5, patient_torque=60.0)),
    Fault("tracking_error", "tracking lost: patient resists with 25 N*m at the crank (FAULT_PATIENT_TORQUE)",
          _inject(fault=5, patient_torque=25.0)),
    Fault("over_speed", "over-speed: max_board_speed narrowed to 0.02 m/s mid-motion", fault_over_speed),
    Fault("widen_limit", "widening controller safety_timeout 0.1 -> 1.0 s mid-session", fault_widen_limit,
          observe=1.0),
    Fault("runaway_envelope", "runaway: controller replaced by a stand-in commanding +20 N*m, drive-side "
          f"0x607D at -{ENVELOPE_DEG[1]:g} .. +{ENVELOPE_DEG[0]:g} deg", fault_runaway,
          bed_args=("--set", f"driver:board_limit_flexion_deg:={ENVELOPE_DEG[0]}",
                    "--set", f"driver:board_limit_extension_deg:={ENVELOPE_DEG[1]}")),
    Fault("drifting_target", f"tracking lost smoothly: controller replaced by a stand-in whose CSP target "
          f"drifts off the setpoint at {DRIFT_RATE:g} rad/s (crank)", fault_drifting_target, observe=0.5),
    Fault("bad_params_file", "params file with a misspelt parameter (proportional_gainn)", kind="params"),
]


# --- running the rows -----------------------------------------------------------------------------
def _row(fault: Fault, **values) -> dict:
    return {"fault": fault.name, "what": fault.what, **values}


def run_bed_fault(fault: Fault, base: pathlib.Path, settle: float) -> dict:
    """One bed, one fault; the row of the matrix."""
    out = Outcome(must_keep_torque=fault.keeps_torque)
    bed = Bed(base, fault.bed_args)
    try:
        bed.start_moving(settle)
        t_fault = bed.session.now()
        fault.cause(bed, out)
        bed.spin_for_sim(fault.observe)
        t_end = bed.session.now()
    finally:
        exit_codes = bed.close()
    unclean = {k: v for k, v in exit_codes.items() if v != 0}
    out.notes.append("exit codes " + (", ".join(f"{k}={v}" for k, v in unclean.items()) if unclean else "all 0"))
    if fault.name == "recorder_sigkill":
        before = read_record(bed.run_dir)
        result = subprocess.run([str(pathlib.Path(sys.prefix) / "bin" / "swingboard-bag"), "reindex",
                                 str(bed.run_dir)], capture_output=True, text=True, timeout=300)
        out.notes.append(f"before reindex: {before.error or 'readable'}; swingboard-bag reindex exit "
                         f"{result.returncode}")
    record = read_record(bed.run_dir)
    if fault.name == "recorder_sigkill" and record.boards:
        out.notes.append(f"record ends {t_fault - record.boards[-1][0] * 1e-9:+.3f} s before the kill "
                         "(+: before)")
    return summarize(fault, out, record, t_fault, t_end)


def summarize(fault: Fault, out: Outcome, record: Record, t_fault: float, t_end: float) -> dict:
    """The matrix row from the record (times in simulated s after the fault)."""
    after_ns = int(t_fault * 1e9)
    reaction_ns, who = first_reaction(record, after_ns)
    off_ns = torque_off_after(record, after_ns)
    intact, largest_gap = record_verdict(record)
    row = _row(fault, t_fault=t_fault, observed_until=t_end, record=intact, largest_gap_s=largest_gap,
               notes=out.notes)
    if out.refused:
        row["detection"] = out.refused
        row["detection_s"] = 0.0
    else:
        row["detection"] = who
        row["detection_s"] = None if reaction_ns is None else reaction_ns * 1e-9 - t_fault
    if fault.keeps_torque:
        row["torque_zero"] = "n/a: not in the safety chain (the bed goes on, unrecorded)"
        row["torque_zero_s"] = None
    elif out.must_keep_torque:
        applied = [b for b in record.boards if b[0] >= after_ns and b[1] != 0.0]
        row["torque_zero"] = "not needed: therapy goes on" + (f" ({len(applied)} cycles with torque after)"
                                                             if applied else " (NO torque after)")
        row["torque_zero_s"] = None
    elif off_ns is None:
        row["torque_zero"] = "NO"
        row["torque_zero_s"] = None
    else:
        row["torque_zero"] = "yes"
        row["torque_zero_s"] = off_ns * 1e-9 - t_fault
    stop_codes = sorted({code for stamp, level, _, _, codes in record.safety if stamp >= after_ns and level == 2
                         for code in codes})
    if stop_codes:
        out.notes.append("STOP codes after the fault: " + ",".join(map(str, stop_codes)))
    if out.envelope_deg is not None:
        angles = [abs(b[5]) for b in record.boards if b[0] >= after_ns]
        if angles:
            high = max(b[5] for b in record.boards if b[0] >= after_ns)
            low = min(b[5] for b in record.boards if b[0] >= after_ns)
            out.notes.append(f"board angle after the fault {math.degrees(low):.2f} .. {math.degrees(high):.2f} deg "
                             f"(0x607D envelope -{out.envelope_deg[1]:g} .. +{out.envelope_deg[0]:g} deg)")
    if out.guard_from is not None:
        from swingboard_msgs.msg import BoardState

        enabled = [b for b in record.boards if out.guard_from * 1e9 <= b[0] <= out.guard_until * 1e9
                   and (b[1] != 0.0 or b[2] == BoardState.DRIVE_OPERATION_ENABLED)]
        out.notes.append(f"{len(enabled)} board states with torque or drive enabled during the spoof")
    return row


def _children(pid: int) -> dict[int, str]:
    """``{pid: executable name}`` of the direct children of ``pid``."""
    found = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            children = pathlib.Path(f"/proc/{pid}/task/{tid}/children").read_text().split()
        except OSError:
            continue
        for child in map(int, children):
            try:
                argv = pathlib.Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
                found[child] = pathlib.Path(argv[0].decode()).name
            except OSError:
                pass
    return found


def _alive(pid: int) -> bool:
    try:
        state = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def run_supervisor_fault(fault: Fault, base: pathlib.Path, settle: float, domain: int) -> dict:
    """``swingboard-session`` as its own process, killed (SIGKILL) or hung up (SIGHUP) mid-session."""
    from rosgraph_msgs.msg import Clock
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from swingboard_bringup.ros_client import RosClient
    from swingboard_common import names, qos
    from swingboard_msgs.msg import SessionStatus

    sig = signal.SIGKILL if fault.name.endswith("sigkill") else signal.SIGHUP
    out = Outcome()
    runs = base / "runs"
    runs.mkdir()
    log = open(base / "session.log", "w")
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    session = subprocess.Popen([str(pathlib.Path(sys.prefix) / "bin" / "swingboard-session"), "--runs-dir", str(runs),
                                *FAST_SESSION, *BED_ARGS, "--domain", str(domain)],
                               stdout=log, stderr=subprocess.STDOUT, env=env)
    latest = {}
    with RosClient("fault_matrix", own_signals=True) as client:
        client.node.create_subscription(SessionStatus, names.SESSION_STATUS, lambda m: latest.update(session=m),
                                        qos.LATCHED)
        client.node.create_subscription(Clock, "/clock", lambda m: latest.update(clock=_ns(m.clock) * 1e-9),
                                        QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and session.poll() is None:
            client.spin_for(0.1)
            status = latest.get("session")
            if status is not None and status.state_name in ("WARMUP", "RUNNING"):
                break
        start = latest.get("clock", 0.0)
        while time.monotonic() < deadline and latest.get("clock", 0.0) < start + settle:
            client.spin_for(0.05)
        nodes = _children(session.pid)
        t_fault = latest.get("clock", math.nan)
        killed_at = time.monotonic()
        session.send_signal(sig)
        gone_at = None
        while time.monotonic() - killed_at < 30.0:
            client.spin_for(0.05)
            if not any(_alive(pid) for pid in nodes):
                gone_at = time.monotonic()
                break
    session.wait(timeout=30)
    log.close()
    survivors = [name for pid, name in nodes.items() if _alive(pid)]
    for pid in [pid for pid, _ in nodes.items() if _alive(pid)]:   # never leave a bed running
        os.kill(pid, signal.SIGKILL)
    run_dir = next(p for p in runs.iterdir() if p.is_dir())
    driver_log = (run_dir / "logs" / "driver.log").read_text() if (run_dir / "logs" / "driver.log").exists() else ""
    out.notes.append(f"supervisor exit {session.returncode}; {len(nodes)} nodes "
                     + (f"all exited {gone_at - killed_at:.2f} s wall after the signal" if gone_at else
                        f"STILL RUNNING: {', '.join(survivors)}"))
    said = [line.split("]: ", 1)[-1] for line in driver_log.splitlines()
            if "torque off" in line or "did not leave Operation enabled" in line]
    out.notes.append("driver log: " + ("; ".join(said) if said else "neither 'torque off' nor a quick-stop error"))
    record = read_record(run_dir)
    row = summarize(fault, out, record, t_fault, latest.get("clock", math.nan))
    if gone_at is not None and row["detection"] == "none":
        row["detection"] = "every node got SIGTERM (PR_SET_PDEATHSIG), shut down"
    return row


def run_params_fault(fault: Fault, base: pathlib.Path, domain: int) -> dict:
    """``swingboard-session`` with a params file naming a parameter that does not exist."""
    bad = base / "preset.yaml"
    bad.write_text("controller:\n  ros__parameters:\n    proportional_gainn: 50.0\n")
    runs = base / "runs"
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    result = subprocess.run([str(pathlib.Path(sys.prefix) / "bin" / "swingboard-session"), "--runs-dir", str(runs),
                             *BED_ARGS, "--params-file", str(bad), "--domain", str(domain)],
                            capture_output=True, text=True, timeout=120, env=env)
    line = (result.stderr.strip().splitlines() or ["(nothing on stderr)"])[-1].replace(str(base), "<tmp>")
    started = runs.exists() and any(runs.iterdir())
    return _row(fault, t_fault=0.0, observed_until=0.0, detection=f"refused before start (exit {result.returncode}): "
                f"{line}", detection_s=0.0, torque_zero="never given (no node started)" if not started else
                "NODES STARTED", torque_zero_s=None, record="no bag (nothing started)" if not started else
                "a run directory was made", largest_gap_s=math.nan, notes=[])


def load_average() -> str:
    return "/".join(f"{value:.2f}" for value in os.getloadavg())


def format_table(rows: list[dict]) -> str:
    lines = ["| fault | detection (sim s after the fault) | torque zero (sim s) | record | notes |",
             "|---|---|---|---|---|"]
    for row in rows:
        detection = row["detection"] if row.get("detection_s") in (None, 0.0) and "refused" in row["detection"] \
            else (f"{row['detection_s']:.3f}: {row['detection']}" if row.get("detection_s") is not None
                  else row["detection"])
        torque = row["torque_zero"] + (f" at {row['torque_zero_s']:.3f}" if row.get("torque_zero_s") is not None
                                       else "")
        notes = "; ".join(row.get("notes", []))
        lines.append(f"| {row['what']} | {detection} | {torque} | {row['record']} | {notes} |".replace("\n", " "))
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", help="comma-separated fault names (default: all)")
    parser.add_argument("--list", action="store_true", help="list the faults and exit")
    parser.add_argument("--settle", type=float, default=3.0, help="simulated s of motion before the fault")
    parser.add_argument("--json", type=pathlib.Path, help="append each row as a JSON line to this file")
    parser.add_argument("--table", type=pathlib.Path, nargs="+", help="print the table of JSON-line files and exit")
    parser.add_argument("--keep", action="store_true", help="keep the run directories")
    args = parser.parse_args(argv)
    if args.list:
        for fault in FAULTS:
            print(f"{fault.name:22s} {fault.what}")
        return 0
    if args.table:
        latest = {}          # a fault run again in a later file replaces its earlier row
        for path in args.table:
            for line in path.read_text().splitlines():
                if line.strip():
                    row = json.loads(line)
                    latest[row["fault"]] = row
        order = [f.name for f in FAULTS]
        rows = sorted(latest.values(), key=lambda r: order.index(r["fault"]) if r["fault"] in order else len(order))
        print(format_table(rows))
        loads = sorted((row["load_average"] for row in rows if "load_average" in row),
                       key=lambda text: float(text.split("/")[0]))
        if loads:
            print(f"\nload average (1/5/15 min) after each row: lowest {loads[0]}, highest {loads[-1]}")
        return 0
    reexec_under_env_sh(__file__, ENV_MARKER, argv)
    from swingboard_common.domains import reserve_domain_id

    wanted = set(args.only.split(",")) if args.only else None
    selected = [f for f in FAULTS if wanted is None or f.name in wanted]
    unknown = (wanted or set()) - {f.name for f in FAULTS}
    if unknown:
        print(f"bench_fault_matrix: unknown fault(s): {', '.join(sorted(unknown))}", file=sys.stderr)
        return 2
    print(f"load average before: {load_average()}", flush=True)
    rows = []
    for fault in selected:
        base = pathlib.Path(tempfile.mkdtemp(prefix=f"fault-{fault.name}-"))
        started = time.monotonic()
        try:
            if fault.kind == "bed":
                with reserve_domain_id(DOMAIN_IDS, os.getpid()) as domain:
                    os.environ["ROS_DOMAIN_ID"] = str(domain)
                    row = run_bed_fault(fault, base, args.settle)
            else:   # swingboard-session holds its own domain: find a free one, leave it to the session
                with reserve_domain_id(DOMAIN_IDS, os.getpid()) as domain:
                    pass
                os.environ["ROS_DOMAIN_ID"] = str(domain)
                if fault.kind == "supervisor":
                    row = run_supervisor_fault(fault, base, args.settle, domain)
                else:
                    row = run_params_fault(fault, base, domain)
        except Exception as error:   # one row failing must not lose the others
            import traceback
            traceback.print_exc()
            row = _row(fault, detection=f"BENCH ERROR {type(error).__name__}: {error}", detection_s=None,
                       torque_zero="?", torque_zero_s=None, record="?", largest_gap_s=math.nan, notes=[])
        row["wall_s"] = time.monotonic() - started
        row["load_average"] = load_average()
        rows.append(row)
        print(json.dumps(row), flush=True)
        if args.json:
            with open(args.json, "a") as stream:
                stream.write(json.dumps(row) + "\n")
        if not args.keep:
            import shutil
            shutil.rmtree(base, ignore_errors=True)
        else:
            print(f"  kept {base}", flush=True)
    print(f"load average after: {load_average()}", flush=True)
    print(format_table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
