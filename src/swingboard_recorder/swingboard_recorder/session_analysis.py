"""What a recorded session says: cycles, ranges, board-point motion, tracking, torque, events.

Pure numpy over the decoded messages of a :class:`~swingboard_recorder.bag_reader.Bag`
(field names and units from swingboard_msgs). Times are seconds from the bag's first message;
a signal's own header stamps are used where they are valid (the driver stamps BoardState at the
cycle it was measured), receive times otherwise.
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
TOPICS = (names.BOARD_STATE, names.SETPOINT, names.TORQUE_COMMAND, names.CONTROLLER_STATE,
          names.SAFETY_STATUS, names.SESSION_STATUS, names.EVENTS)
_PARTS = ("inertial_torque", "gravity_torque", "damping_torque", "spring_torque",
          "friction_torque", "coulomb_torque", "proportional_torque", "integral_torque",
          "derivative_torque", "interaction_torque")


@dataclasses.dataclass
class Series:
    """Samples of one topic: ``time`` (s) and named float arrays."""

    time: np.ndarray
    values: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.time)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[name]


@dataclasses.dataclass
class Session:
    """Everything extracted from one bag, ready for the summary and the plots."""

    start_ns: int
    duration: float
    topic_counts: dict[str, int]
    board: Series | None
    setpoint: Series | None
    torque: Series | None
    controller: Series | None
    events: list[dict[str, Any]]
    safety_levels: Series | None
    parameters: dict[str, dict[str, Any]]
    session_record: dict[str, str]
    problems: list[str]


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


def extract(bag: Bag) -> Session:
    """Decode the swingboard topics of ``bag`` into a :class:`Session`.

    Raises BagReadError (from the bag) when nothing of it can be read.
    """
    counts: dict[str, int] = {}
    board, board_stamps, setpoint, torque, controller = [], [], [], [], []
    safety, events = [], []
    start_ns = None
    last_safety = None
    last_session: tuple | None = None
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
            setpoint.append((t, msg.board_angle, msg.crank_angle, msg.cycle_index, msg.phase))
        elif topic == names.TORQUE_COMMAND:
            torque.append((t, msg.torque, msg.feedforward_torque, msg.feedback_torque,
                           float(msg.saturated)))
        elif topic == names.CONTROLLER_STATE:
            controller.append((t, msg.crank_angle_error, msg.board_angle_error,
                               float(msg.zero_torque_reason == ""),
                               *(getattr(msg, part) for part in _PARTS)))
        elif topic == names.SAFETY_STATUS:
            safety.append((t, msg.level))
            # a new event when the verdict or the set of faults changes, not their measured values
            state = (msg.level, msg.stop_category, msg.latched,
                     tuple(sorted(f.name for f in msg.active_faults)))
            if state != last_safety:
                text = "; ".join(sorted(f"{f.name}: {f.text}" for f in msg.active_faults))
                events.append({"time": t, "source": "safety", "level": LEVEL_NAMES.get(msg.level, str(msg.level)),
                               "stop_category": msg.stop_category, "latched": bool(msg.latched),
                               "text": text or "no active fault"})
                last_safety = state
        elif topic == names.SESSION_STATUS:
            state = (msg.state_name, msg.last_event)
            if state != last_session:
                text = msg.state_name + (f" ({msg.last_event})" if msg.last_event else "")
                events.append({"time": t, "source": "session", "text": text, "cycle": msg.cycle})
                last_session = state
        elif topic == names.EVENTS:
            events.append({"time": t, "source": "event", "text": msg.data})
    if board:
        times = _header_or_log_times([row[0] for row in board], board_stamps)
        board = [(times[i],) + row[1:] for i, row in enumerate(board)]
    if start_ns is None:
        start_ns = 0
    end = max((rows[-1][0] for rows in (board, setpoint, torque, controller, safety) if rows), default=0.0)
    events.sort(key=lambda e: e["time"])
    return Session(
        start_ns=start_ns, duration=end, topic_counts=counts,
        board=_series(board, ("board_angle", "crank_angle", "crank_velocity", "speed", "ax", "ay", "az",
                              "acceleration", "measured_torque", "commanded_torque", "drive_state")),
        setpoint=_series(setpoint, ("board_angle", "crank_angle", "cycle_index", "phase")),
        torque=_series(torque, ("torque", "feedforward_torque", "feedback_torque", "saturated")),
        controller=_series(controller, ("crank_angle_error", "board_angle_error", "torque_given") + _PARTS),
        events=events, safety_levels=_series(safety, ("level",)), parameters=_parameters(bag),
        session_record=dict(bag.records.get("swingboard/session", {})), problems=bag.problems)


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


def cycles(session: Session) -> list[dict[str, float]]:
    """Per therapy cycle (setpoint ``cycle_index`` >= 1): time span and board range reached."""
    if session.setpoint is None:
        return []
    out = []
    index = session.setpoint["cycle_index"]
    for number in np.unique(index[index >= 1]).astype(int):
        times = session.setpoint.time[index == number]
        row = {"cycle": int(number), "start": float(times[0]), "end": float(times[-1])}
        if session.board is not None:
            inside = (session.board.time >= times[0]) & (session.board.time <= times[-1])
            if inside.any():
                angles = session.board["board_angle"][inside]
                row["flexion_deg"] = math.degrees(float(angles.max()))
                row["extension_deg"] = math.degrees(float(angles.min()))
        out.append(row)
    return out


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


def summarize(session: Session) -> dict[str, Any]:
    """The session summary as plain data (what --json prints and the text report shows)."""
    limits = motion_limits(session.parameters)
    summary: dict[str, Any] = {
        "session": session.session_record.get("session_id", ""),
        "started": session.session_record.get("started", ""),
        "duration": session.duration,
        "topic_counts": dict(sorted(session.topic_counts.items())),
        "limits": {k: {"value": v, "source": s} for k, (v, s) in limits.items()},
        "cycles": cycles(session),
        "events": session.events,
        "problems": list(session.problems),
    }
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
    return summary
