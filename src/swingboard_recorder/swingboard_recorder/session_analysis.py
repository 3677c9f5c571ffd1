"""What a recorded session says: cycles, ranges, board-point motion, tracking, torque, events, timing.

Pure numpy over the decoded messages of a :class:`~swingboard_recorder.bag_reader.Bag`
(field names and units from swingboard_msgs). Times are seconds on the **session's own axis**:
0 is the session start (the first sign of therapy motion: the generator's first active
SessionStatus, its first moving setpoint or its "session started" event); what was recorded
before it has negative times. A bag without a session start keeps its first message as 0.
A signal's own header stamps are used where they are valid (the driver stamps BoardState at the
cycle it was measured), receive times otherwise.

The therapist's figures (outcome, prescription, load, resistance) are in
:mod:`swingboard_recorder.session_sheet`, the grouping of events in
:mod:`swingboard_recorder.event_groups`.
"""
from __future__ import annotations

import dataclasses
import json
import math
import re
from typing import Any

import numpy as np

from swingboard_common import names

from .bag_reader import Bag

# Motion limits of the board point E when the bag has no safety monitor parameters
# (the paper's margins: speed < 1.0 m/s, acceleration < 0.5 g, jerk < 100 m/s^3).
DEFAULT_LIMITS = {"speed": 1.0, "acceleration": 0.5 * 9.80665, "jerk": 100.0}
# The safety monitor's parameter names of these limits (max_board_speed, max_board_acceleration).
_LIMIT_PATTERNS = {key: rf"^max_board_(point_)?{key}$" for key in DEFAULT_LIMITS}
JERK_SMOOTHING = 0.010  # s, moving average of the acceleration before differentiating it
LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "STOP"}
DIAGNOSTIC_LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
TOPICS = (names.BOARD_STATE, names.SETPOINT, names.TORQUE_COMMAND, names.CONTROLLER_STATE,
          names.SAFETY_STATUS, names.SESSION_STATUS, names.EVENTS, names.LOAD_ESTIMATE,
          names.DIAGNOSTICS)
_PARTS = ("inertial_torque", "gravity_torque", "damping_torque", "spring_torque",
          "friction_torque", "coulomb_torque", "proportional_torque", "integral_torque",
          "derivative_torque", "interaction_torque")
NODES = (names.TRAJECTORY_GENERATOR, names.CONTROLLER, names.SAFETY_MONITOR, names.DRIVER, names.RECORDER)

# TherapySetpoint.phase and SessionStatus.state values (swingboard_msgs).
PHASE_TO_START, PHASE_TO_FLEXION, PHASE_HOLD_FLEXION = 1, 2, 3
PHASE_TO_EXTENSION, PHASE_HOLD_EXTENSION, PHASE_RETURN_TO_REST, PHASE_FROZEN = 4, 5, 6, 9
MOVE_PHASES = (PHASE_TO_FLEXION, PHASE_TO_EXTENSION)
CYCLE_PHASES = (PHASE_TO_FLEXION, PHASE_HOLD_FLEXION, PHASE_TO_EXTENSION, PHASE_HOLD_EXTENSION)
MOVING_PHASES = tuple(range(1, 9))           # to start .. paused: a session is on
STATE_IDLE, STATE_FAULTED = 0, 6
SESSION_STATES = (1, 2, 3, 4, 5)             # WARMUP .. RETURNING
STATE_NAMES = ("IDLE", "WARMUP", "RUNNING", "PAUSING", "PAUSED", "RETURNING", "FAULTED")


@dataclasses.dataclass
class Series:
    """Samples of one topic: ``time`` (s) and named float arrays."""

    time: np.ndarray
    values: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.time)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[name]

    def shifted(self, offset: float) -> "Series":
        return Series(self.time - offset, self.values)


@dataclasses.dataclass
class Session:
    """Everything extracted from one bag, ready for the summary and the plots.

    Times are on the session's axis (0 = session start, see the module docstring).
    """

    start_ns: int                 # bag log time (ns since the epoch) of time 0
    started: bool                 # a session start was found
    end: float                    # s, end of the session (back to IDLE/FAULTED, else the last message)
    recording: tuple[float, float]  # s, first and last message
    topic_counts: dict[str, int]
    board: Series | None
    setpoint: Series | None
    torque: Series | None
    controller: Series | None
    status: Series | None         # SessionStatus: state, cycle, cycles_total, range_flexion/_extension
    load: Series | None           # LoadEstimate
    events: list[dict[str, Any]]
    safety_levels: Series | None
    diagnostics: dict[str, list[tuple[float, int, str, dict[str, str]]]]
    parameters: dict[str, dict[str, Any]]
    session_record: dict[str, str]
    problems: list[str]

    @property
    def duration(self) -> float:
        """s from the session start to its end (or the recording's end when it never started)."""
        return max(self.end - (0.0 if self.started else self.recording[0]), 0.0)


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _norm(vector) -> float:
    return math.sqrt(vector.x * vector.x + vector.y * vector.y + vector.z * vector.z)


def _series(rows: list[tuple], fields: tuple[str, ...]) -> Series | None:
    if not rows:
        return None
    data = np.asarray(rows, dtype=float)
    order = np.argsort(data[:, 0], kind="stable")
    data = data[order]
    return Series(data[:, 0], {name: data[:, i + 1] for i, name in enumerate(fields)})


def _header_or_log_times(log_times: list[float], stamps: list[float]) -> list[float]:
    """Header stamps on the bag's time axis when they are all set and increasing, else log times."""
    if len(stamps) > 1 and min(stamps) > 0 and np.all(np.diff(stamps) > 0):
        offset = float(np.median(np.asarray(log_times) - np.asarray(stamps)))
        if abs(offset) < 5.0:   # same clock (not simulated time): use the more precise stamps
            return [s + offset for s in stamps]
    return log_times


def _parameters(bag: Bag) -> dict[str, dict[str, Any]]:
    out = {}
    for name, record in bag.records.items():
        if name.startswith("swingboard/parameters/"):
            node = name.rsplit("/", 1)[1]
            values = {}
            for key, text in record.items():
                try:
                    values[key] = json.loads(text)
                except ValueError:
                    values[key] = text
            out[node] = values
    return out


def _byte(value) -> int:
    """A ROS ``byte`` field as decoded (int, a one-byte bytes object, or mcap_ros2's digit string)."""
    if isinstance(value, (bytes, bytearray)):
        return value[0] if value else 0
    try:
        return int(value)
    except ValueError:
        return ord(value[0]) if value else 0


def _event_node(text: str) -> tuple[str, str]:
    """``"node: text"`` (how the nodes publish /swingboard/events) -> (node, text)."""
    node, sep, rest = text.partition(": ")
    if sep and node in NODES:
        return node, rest
    return "", text


def _session_start(setpoint: list[tuple], status: list[tuple], events: list[dict]) -> float | None:
    candidates = []
    first = next((row[0] for row in setpoint if int(row[4]) in MOVING_PHASES), None)
    if first is not None:
        candidates.append(first)
    first = next((row[0] for row in status if int(row[1]) in SESSION_STATES), None)
    if first is not None:
        candidates.append(first)
    candidates += [e["time"] for e in events if e["source"] == "event"
                   and e.get("node") == names.TRAJECTORY_GENERATOR and e["text"].startswith("session started")]
    return min(candidates) if candidates else None


def _session_end(start: float, status: list[tuple], last: float) -> float:
    """First time after ``start`` the generator is IDLE or FAULTED again, else ``last``."""
    left = False
    for row in status:
        if row[0] < start:
            continue
        state = int(row[1])
        if state in SESSION_STATES:
            left = True
        elif left and state in (STATE_IDLE, STATE_FAULTED):
            return row[0]
    return last


def extract(bag: Bag) -> Session:
    """Decode the swingboard topics of ``bag`` into a :class:`Session`.

    Raises BagReadError (from the bag) when nothing of it can be read.
    """
    counts: dict[str, int] = {}
    board, board_stamps, setpoint, torque, controller, status, load = [], [], [], [], [], [], []
    safety, events = [], []
    diagnostics: dict[str, list] = {}
    start_ns = None
    last_safety = None
    last_session: str | None = None
    for raw, msg in bag.decoded(TOPICS):
        counts[raw.topic] = counts.get(raw.topic, 0) + 1
        if start_ns is None:
            start_ns = raw.log_time
        t = (raw.log_time - start_ns) * 1e-9
        topic = raw.topic
        if topic == names.BOARD_STATE:
            board.append((t, msg.board_angle, msg.crank_angle, msg.crank_velocity,
                          _norm(msg.board_point_velocity), msg.board_point_acceleration.x,
                          msg.board_point_acceleration.y, msg.board_point_acceleration.z,
                          _norm(msg.board_point_acceleration), msg.measured_torque,
                          msg.commanded_torque, msg.drive_state))
            board_stamps.append(_stamp(msg) - start_ns * 1e-9)
        elif topic == names.SETPOINT:
            setpoint.append((t, msg.board_angle, msg.crank_angle, msg.cycle_index, msg.phase,
                             msg.board_velocity))
        elif topic == names.TORQUE_COMMAND:
            torque.append((t, msg.torque, msg.feedforward_torque, msg.feedback_torque,
                           float(msg.saturated)))
        elif topic == names.CONTROLLER_STATE:
            controller.append((t, msg.crank_angle_error, msg.board_angle_error,
                               float(msg.zero_torque_reason == ""),
                               *(getattr(msg, part) for part in _PARTS)))
        elif topic == names.LOAD_ESTIMATE:
            load.append((t, float(msg.enabled), float(msg.excited), msg.mass, msg.mass_stddev,
                         msg.com_distance, msg.com_distance_stddev, msg.residual_rms))
        elif topic == names.SAFETY_STATUS:
            safety.append((t, msg.level))
            # a new event when the verdict or the set of faults changes, not their measured values
            state = (msg.level, msg.stop_category, msg.latched,
                     tuple(sorted(f.name for f in msg.active_faults)))
            if state != last_safety:
                text = "; ".join(sorted(f"{f.name}: {f.text}" for f in msg.active_faults))
                faults = [{"code": int(f.code), "name": f.name, "text": f.text,
                           "level": LEVEL_NAMES.get(f.level, str(f.level)),
                           "stop_category": int(f.stop_category)} for f in msg.active_faults]
                events.append({"time": t, "source": "safety", "node": names.SAFETY_MONITOR,
                               "level": LEVEL_NAMES.get(msg.level, str(msg.level)),
                               "stop_category": msg.stop_category, "latched": bool(msg.latched),
                               "faults": faults, "text": text or "no active fault"})
                last_safety = state
        elif topic == names.SESSION_STATUS:
            status.append((t, msg.state, msg.cycle, msg.cycles_total, msg.range_flexion,
                           msg.range_extension, msg.elapsed))
            # a new event when the state changes (the generator's event texts are on /swingboard/events)
            if msg.state_name != last_session:
                events.append({"time": t, "source": "session", "node": names.TRAJECTORY_GENERATOR,
                               "text": msg.state_name, "state": msg.state_name, "cycle": msg.cycle,
                               "last_event": msg.last_event})
                last_session = msg.state_name
        elif topic == names.EVENTS:
            node, text = _event_node(msg.data)
            events.append({"time": t, "source": "event", "node": node, "text": text})
        elif topic == names.DIAGNOSTICS:
            for entry in msg.status:
                values = {kv.key: kv.value for kv in entry.values}
                diagnostics.setdefault(entry.name, []).append((t, _byte(entry.level), entry.message, values))
    if board:
        times = _header_or_log_times([row[0] for row in board], board_stamps)
        board = [(times[i],) + row[1:] for i, row in enumerate(board)]
    if start_ns is None:
        start_ns = 0
    status.sort(key=lambda row: row[0])
    setpoint.sort(key=lambda row: row[0])
    events.sort(key=lambda e: e["time"])
    everything = [rows for rows in (board, setpoint, torque, controller, safety, status, load) if rows]
    first = min((rows[0][0] for rows in everything), default=0.0)
    first = min([first] + [e["time"] for e in events[:1]])
    last = max((max(row[0] for row in rows) for rows in everything), default=0.0)
    last = max([last] + [e["time"] for e in events[-1:]])
    start = _session_start(setpoint, status, events)
    origin = start if start is not None else 0.0
    end = _session_end(origin, status, last) if start is not None else last
    for event in events:
        event["time"] -= origin
    for samples in diagnostics.values():
        samples[:] = [(sample[0] - origin,) + tuple(sample[1:]) for sample in samples]

    def make(rows, fields):
        series = _series(rows, fields)
        return series.shifted(origin) if series is not None else None

    return Session(
        start_ns=start_ns + int(round(origin * 1e9)), started=start is not None, end=end - origin,
        recording=(first - origin, last - origin), topic_counts=counts,
        board=make(board, ("board_angle", "crank_angle", "crank_velocity", "speed", "ax", "ay", "az",
                           "acceleration", "measured_torque", "commanded_torque", "drive_state")),
        setpoint=make(setpoint, ("board_angle", "crank_angle", "cycle_index", "phase", "board_velocity")),
        torque=make(torque, ("torque", "feedforward_torque", "feedback_torque", "saturated")),
        controller=make(controller, ("crank_angle_error", "board_angle_error", "torque_given") + _PARTS),
        status=make(status, ("state", "cycle", "cycles_total", "range_flexion", "range_extension", "elapsed")),
        load=make(load, ("enabled", "excited", "mass", "mass_stddev", "com_distance", "com_distance_stddev",
                         "residual_rms")),
        events=events, safety_levels=make(safety, ("level",)), diagnostics=diagnostics,
        parameters=_parameters(bag), session_record=dict(bag.records.get("swingboard/session", {})),
        problems=bag.problems)


def motion_limits(parameters: dict[str, dict[str, Any]]) -> dict[str, tuple[float, str]]:
    """E speed/acceleration/jerk limits: (value, where it came from)."""
    monitor = parameters.get(names.SAFETY_MONITOR, {})
    limits = {}
    for key, default in DEFAULT_LIMITS.items():
        found = [(name, value) for name, value in sorted(monitor.items())
                 if re.match(_LIMIT_PATTERNS[key], name) and isinstance(value, (int, float))
                 and not isinstance(value, bool) and value > 0]
        limits[key] = ((float(found[0][1]), f"safety_monitor {found[0][0]}") if found
                       else (default, "default (paper margin)"))
    return limits


def jerk(board: Series) -> np.ndarray:
    """|d a_E / dt| in m/s^3 from the recorded acceleration vector, smoothed over JERK_SMOOTHING."""
    t = board.time
    if len(t) < 3:
        return np.zeros(len(t))
    step = float(np.median(np.diff(t))) or 1e-3
    width = max(1, int(round(JERK_SMOOTHING / step)))
    kernel = np.ones(width) / width
    parts = []
    for axis in ("ax", "ay", "az"):
        smooth = np.convolve(board[axis], kernel, mode="same")
        parts.append(np.gradient(smooth, t))
    return np.sqrt(sum(p * p for p in parts))


def _sample_spans(time: np.ndarray, end: float | None = None) -> np.ndarray:
    """How long each sample stands for: the time to the next one (the last: the median step)."""
    if len(time) < 2:
        return np.zeros(len(time))
    spans = np.diff(time, append=time[-1] + float(np.median(np.diff(time))))
    return np.minimum(spans, 10 * float(np.median(np.diff(time))))   # a gap is no hold


def _runs(mask: np.ndarray, phase: np.ndarray) -> list[tuple[int, int]]:
    """``(first, last)`` sample indexes of each run of consecutive ``mask`` samples of one phase."""
    out = []
    start = None
    for i in np.flatnonzero(mask):
        if start is not None and i == last + 1 and phase[i] == phase[last]:
            last = i
            continue
        if start is not None and last > start:
            out.append((start, last))
        start = last = i
    if start is not None and last > start:
        out.append((start, last))
    return out


def _cycles_done_time(session: Session) -> float | None:
    """When the generator said its prescribed cycles were done ("N cycles done: ...")."""
    for event in session.events:
        if (event["source"] == "event" and event.get("node") == names.TRAJECTORY_GENERATOR
                and re.match(r"\d+ cycles done", event["text"])):
            return event["time"]
    return None


def cycles(session: Session) -> list[dict[str, Any]]:
    """Per therapy cycle (setpoint ``cycle_index`` >= 1): prescribed and achieved range and timing.

    ``prescribed_*`` come from the reference the generator gave in the cycle (warm-up and
    reduced ranges included), the achieved ones from the measured board angle over the same time.
    Speeds are the mean speed of the moves: the angle travelled from the start to the end of each
    move, over the moves' time (reference and measured angle at the same instants).
    Extension is the magnitude of the most negative board angle (the therapy settings'
    convention: the extension end is at ``-extension_deg``). A cycle is ``completed`` when a later
    cycle began or the generator reported its prescribed cycles done after it.
    """
    setpoint = session.setpoint
    if setpoint is None:
        return []
    index, phase = setpoint["cycle_index"].astype(int), setpoint["phase"].astype(int)
    spans = _sample_spans(setpoint.time)
    done = _cycles_done_time(session)
    numbers = np.unique(index[index >= 1])
    board, controller = session.board, session.controller
    out = []
    for number in numbers:
        selected = (index == number) & np.isin(phase, CYCLE_PHASES)
        if not selected.any():
            selected = index == number
        times = setpoint.time[selected]
        row: dict[str, Any] = {"cycle": int(number), "start": float(times[0]), "end": float(times[-1]),
                               "duration": float(times[-1] - times[0])}
        reference = setpoint["board_angle"][selected]
        row["prescribed_flexion_deg"] = math.degrees(float(reference.max()))
        row["prescribed_extension_deg"] = -math.degrees(float(reference.min()))
        moves = _runs(selected & np.isin(phase, MOVE_PHASES), phase)
        move_time = sum(float(setpoint.time[b] - setpoint.time[a]) for a, b in moves)
        reference_angle = setpoint["board_angle"]
        row["prescribed_speed_deg_s"] = (math.degrees(sum(abs(float(reference_angle[b] - reference_angle[a]))
                                                          for a, b in moves) / move_time) if move_time > 0 else None)
        for name, hold_phase in (("hold_flexion", PHASE_HOLD_FLEXION), ("hold_extension", PHASE_HOLD_EXTENSION)):
            row[name] = float(np.sum(spans[selected & (phase == hold_phase)]))
        row["completed"] = bool(np.any(index > number)) or (done is not None and times[-1] <= done + 0.5)
        if board is not None and len(board):
            inside = (board.time >= times[0]) & (board.time <= times[-1])
            if inside.any():
                angles = board["board_angle"][inside]
                row["flexion_deg"] = math.degrees(float(angles.max()))
                row["extension_deg"] = -math.degrees(float(angles.min()))
            if move_time > 0:
                travel = sum(abs(float(np.interp(setpoint.time[b], board.time, board["board_angle"])
                                       - np.interp(setpoint.time[a], board.time, board["board_angle"])))
                             for a, b in moves)
                row["speed_deg_s"] = math.degrees(travel / move_time)
        if controller is not None and len(controller):
            inside = (controller.time >= times[0]) & (controller.time <= times[-1])
            if inside.any():
                row["peak_interaction_torque"] = float(np.max(np.abs(controller["interaction_torque"][inside])))
        out.append(row)
    return out


def cycle_at(session: Session, time: float) -> int:
    """The setpoint's cycle index at ``time`` (0 before the first cycle or without setpoints)."""
    setpoint = session.setpoint
    if setpoint is None or not len(setpoint):
        return 0
    at = int(np.searchsorted(setpoint.time, time, side="right")) - 1
    return int(setpoint["cycle_index"][max(at, 0)]) if at >= 0 else 0


_TIMING_KEY = re.compile(r"(^|_)(rate|gap|late|lateness|overrun|overruns|jitter|latency|on_time)(_|$)")


def timing_health(session: Session) -> list[dict[str, Any]]:
    """Per /diagnostics status of the nodes: samples, worst level, share not OK, last message, values.

    Numeric values get their last and largest value (``longest_gap_s``, ``late_ticks``, ...).
    The safety monitor's one-status-per-check entries are left out (the safety events have them).
    """
    rows = []
    for name, samples in sorted(session.diagnostics.items()):
        if name.startswith(f"{names.SAFETY_MONITOR}: ") and name != f"{names.SAFETY_MONITOR}: verdict":
            continue
        levels = np.asarray([s[1] for s in samples])
        values: dict[str, dict[str, Any]] = {}
        for _, _, _, entry in samples:
            for key, text in entry.items():
                slot = values.setdefault(key, {"last": text, "max": None})
                slot["last"] = text
                try:
                    number = float(text)
                except ValueError:
                    continue
                if math.isfinite(number):
                    slot["max"] = number if slot["max"] is None else max(slot["max"], number)
        worst = int(levels.max())
        rows.append({"name": name, "node": name.split(": ")[0], "samples": len(samples),
                     "worst_level": DIAGNOSTIC_LEVELS.get(worst, str(worst)),
                     "not_ok_fraction": float(np.mean(levels > 0)), "last_message": samples[-1][2],
                     "timing": "timing" in name or any(_TIMING_KEY.search(k) for k in values),
                     "values": values})
    return rows


def _stats(values: np.ndarray) -> dict[str, float]:
    values = np.abs(values)
    return {"rms": float(np.sqrt(np.mean(values ** 2))), "p95": float(np.percentile(values, 95)),
            "max": float(values.max())}


def _work(power: np.ndarray, t: np.ndarray) -> dict[str, float]:
    dt = np.diff(t)
    mid = 0.5 * (power[1:] + power[:-1])
    return {"positive": float(np.sum(np.clip(mid, 0, None) * dt)),
            "negative": float(np.sum(np.clip(mid, None, 0) * dt)),
            "net": float(np.sum(mid * dt))}


def engineering(session: Session) -> dict[str, Any]:
    """The engineer's figures: E motion against its limits, angle range, tracking, torque, work."""
    limits = motion_limits(session.parameters)
    summary: dict[str, Any] = {"limits": {k: {"value": v, "source": s} for k, (v, s) in limits.items()}}
    board = session.board
    if board is not None and len(board):
        board_jerk = jerk(board)
        motion = {}
        for key, values in (("speed", board["speed"]), ("acceleration", board["acceleration"]),
                            ("jerk", board_jerk)):
            peak = int(np.argmax(values))
            motion[key] = {"peak": float(values[peak]), "at": float(board.time[peak]),
                           "limit": limits[key][0],
                           "time_over_limit": float(np.sum(np.diff(board.time, prepend=board.time[0])
                                                           [values > limits[key][0]]))}
        summary["board_point"] = motion
        summary["board_angle_deg"] = {"max": math.degrees(float(board["board_angle"].max())),
                                      "min": math.degrees(float(board["board_angle"].min()))}
        power = board["commanded_torque"] * board["crank_velocity"]
        summary["energy"] = {"commanded": _work(power, board.time),
                             "measured": _work(board["measured_torque"] * board["crank_velocity"], board.time)}
    controller = session.controller
    if controller is not None and len(controller):
        given = controller["torque_given"] > 0.5
        if given.any():
            summary["tracking"] = {"board_angle_error_deg": {k: math.degrees(v) for k, v in
                                                            _stats(controller["board_angle_error"][given]).items()},
                                   "crank_angle_error_deg": {k: math.degrees(v) for k, v in
                                                            _stats(controller["crank_angle_error"][given]).items()},
                                   "samples": int(given.sum())}
        summary["torque_parts"] = {part: _stats(controller[part]) for part in _PARTS}
    if session.torque is not None and len(session.torque):
        summary["torque_command"] = {name: _stats(session.torque[name])
                                     for name in ("torque", "feedforward_torque", "feedback_torque")}
        summary["torque_command"]["saturated_fraction"] = float(np.mean(session.torque["saturated"]))
    summary["timing"] = timing_health(session)
    return summary


def summarize(session: Session) -> dict[str, Any]:
    """The session summary as plain data (``summary.json``; schema in :mod:`.summary_schema`)."""
    from . import event_groups, session_sheet
    from .summary_schema import SCHEMA_ID, SCHEMA_VERSION

    table = cycles(session)
    summary: dict[str, Any] = {
        "schema": SCHEMA_ID,
        "schema_version": SCHEMA_VERSION,
        "session": session.session_record.get("session_id", ""),
        "started": session.session_record.get("started", ""),
        "course_id": session_sheet.course_id(session),
        "profile": session_sheet.profile(session),
        "time_origin_ns": session.start_ns,
        "session_started": session.started,
        "duration": session.duration,
        "recording": {"start": session.recording[0], "end": session.recording[1]},
        "topic_counts": dict(sorted(session.topic_counts.items())),
    }
    summary["outcome"] = session_sheet.outcome(session, table)
    summary["prescription"] = session_sheet.prescription(session)
    summary["achieved"] = session_sheet.achieved(session, table)
    summary["cycles"] = table
    summary["load"] = session_sheet.load(session)
    summary["resistance"] = session_sheet.resistance(session)
    summary.update(engineering(session))
    summary["event_groups"] = event_groups.group(session.events)
    summary["events"] = session.events
    summary["problems"] = list(session.problems)
    return summary
