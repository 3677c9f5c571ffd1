"""The therapist's figures of a session: outcome in words, prescription, what was achieved, load.

Works on a :class:`~swingboard_recorder.session_analysis.Session` (times on the session's axis,
0 = session start). The prescription is what the trajectory generator's parameters said when
the recorder stored them (the bag's ``swingboard/parameters/trajectory_generator`` record); the
per-cycle reference the generator then gave is in the cycle table.
"""
from __future__ import annotations

import math
import re
from typing import Any

import numpy as np

from swingboard_common import names

from .session_analysis import STATE_NAMES, Session, cycle_at

# Settings of the trajectory generator the report shows as the prescription.
PRESCRIPTION_KEYS = ("profile", "flexion_deg", "extension_deg", "rest_deg", "speed_mode", "board_speed_deg_s",
                     "cycle_period", "hold_flexion", "hold_extension", "cycles", "session_duration",
                     "warmup_start_fraction", "range_step_deg", "reversal_range_fraction", "reversal_cycles")
COURSE_ID_PARAMETER = "course_id"


def _generator_parameters(session: Session) -> dict[str, Any]:
    return session.parameters.get(names.TRAJECTORY_GENERATOR, {})


def course_id(session: Session) -> str:
    """The patient/course id the session ran under (trajectory_generator ``course_id``), or ""."""
    value = _generator_parameters(session).get(COURSE_ID_PARAMETER, "")
    return str(value) if value not in (None, "") else ""


def profile(session: Session) -> str:
    value = _generator_parameters(session).get("profile", "")
    return str(value) if value else ""


def format_duration(seconds: float | None) -> str:
    """``42.3 s``, ``3 min 05 s``, ``1 h 02 min``."""
    if seconds is None or not math.isfinite(seconds):
        return "unknown"
    if seconds < 60:
        return f"{seconds:.1f} s"
    minutes, secs = divmod(int(round(seconds)), 60)
    if minutes < 60:
        return f"{minutes} min {secs:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


def trigger_of(fault: dict[str, Any]) -> str:
    """Who or what a safety fault stands for, in words (codes as in docs/safety.md)."""
    code, name = fault.get("code", 0), fault.get("name", "")
    if name == "hand_switch" or code == 500:
        return "the patient (hand switch)"
    if name == "emergency_stop" or code == 501:
        return "the therapist or operator (emergency stop)"
    if 300 <= code < 400:
        return "the drive (a drive or driver fault)"
    if 400 <= code < 500:
        return "the safety monitor: an input stopped arriving (watchdog)"
    if 200 <= code < 300:
        return "the safety monitor: implausible measurement"
    if 100 <= code < 200:
        return "the safety monitor: a motion or torque limit"
    if code == 900:
        return "the safety monitor: its own internal error"
    if code == 901:
        return "the safety monitor: it did not run within its bound (starved or stopped)"
    return "the safety monitor"


def _primary_fault(faults: list[dict[str, Any]]) -> dict[str, Any] | None:
    stops = [f for f in faults if f.get("level") == "STOP"] or list(faults)
    if not stops:
        return None
    human = [f for f in stops if f.get("name") in ("hand_switch", "emergency_stop")]
    return (human or sorted(stops, key=lambda f: (f.get("stop_category", 255), f.get("code", 0))))[0]


def _generator_events(session: Session) -> list[dict[str, Any]]:
    return [e for e in session.events if e["source"] == "event" and e.get("node") == names.TRAJECTORY_GENERATOR]


def cycles_prescribed(session: Session) -> int | None:
    """The prescribed number of cycles (SessionStatus.cycles_total in effect, else the parameter); None = not bounded."""
    if session.status is not None and len(session.status):
        totals = session.status["cycles_total"][session.status.time >= 0]
        if len(totals) and totals.max() > 0:
            return int(totals[totals > 0][-1])
    value = _generator_parameters(session).get("cycles")
    return int(value) if isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0 else None


def outcome(session: Session, table: list[dict[str, Any]]) -> dict[str, Any]:
    """How the session ended, with the one-line text the report opens with.

    ``status`` is ``completed`` (the prescribed cycles or duration done), ``stopped`` (a safety
    STOP, a stop request, a generator fault or an unplannable cycle ended it early),
    ``incomplete`` (the recording ends while the session runs) or ``not_started``.
    """
    total = cycles_prescribed(session)
    completed = sum(1 for row in table if row.get("completed"))
    of_total = f" of {total}" if total else ""
    result: dict[str, Any] = {"status": "", "line": "", "cycles_completed": completed,
                              "cycles_prescribed": total, "cycle": 0, "time": None, "cause": "",
                              "triggered_by": "", "stop_category": None, "faults": []}
    if not session.started:
        result.update(status="not_started", cause="no session start was recorded",
                      line="Not started: no therapy session was recorded in this bag.")
        return result
    end = session.end
    stop = next((e for e in session.events if e["source"] == "safety" and e["level"] == "STOP"
                 and 0.0 <= e["time"] <= end + 1e-6), None)
    generator = [e for e in _generator_events(session) if 0.0 <= e["time"] <= end + 1e-6]
    finished = next((e for e in generator if re.match(r"\d+ cycles done|session duration reached", e["text"])),
                    None)
    requested = next((e for e in generator if e["text"].startswith("stopping, returning to rest")), None)
    faulted = next((e for e in generator if e["text"].startswith("FAULTED")), None)
    unplannable = next((e for e in generator if e["text"].startswith("cycle cannot be planned")), None)
    candidates = [e for e in (stop, requested, faulted, unplannable) if e is not None
                  and (finished is None or e["time"] < finished["time"])]
    first = min(candidates, key=lambda e: e["time"]) if candidates else None
    if first is None and finished is not None:
        duration_bound = finished["text"].startswith("session duration")
        line = (f"Completed {completed} cycles: the session duration was reached after "
                f"{format_duration(session.duration)}." if duration_bound else
                f"Completed {completed}{of_total} cycles in {format_duration(session.duration)}.")
        result.update(status="completed", line=line, cycle=max((r["cycle"] for r in table), default=0),
                      time=finished["time"], cause=finished["text"])
        return result
    if first is None:
        state = STATE_NAMES[int(session.status["state"][-1])] if session.status is not None and len(session.status) \
            and int(session.status["state"][-1]) < len(STATE_NAMES) else "unknown"
        cycle = cycle_at(session, session.recording[1])
        result.update(status="incomplete", cycle=cycle, time=session.recording[1],
                      cause=f"the recording ends while the session is {state}",
                      line=f"Incomplete: the recording ends during cycle {cycle}{of_total} "
                           f"({format_duration(session.duration)} into the session, state {state}).")
        return result
    cycle = cycle_at(session, first["time"])
    result.update(status="stopped", cycle=cycle, time=first["time"])
    if first is stop:
        faults = stop.get("faults", [])
        primary = _primary_fault(faults)
        cause = (primary["text"] or primary["name"]) if primary else stop["text"]
        who = trigger_of(primary) if primary else "the safety monitor"
        category = stop.get("stop_category")
        result.update(cause=cause, triggered_by=who, faults=faults,
                      stop_category=category if category in (0, 1, 2) else None)
        how = f"; Category {category} stop" if category in (0, 1, 2) else ""
    elif first is requested:
        reason = first["text"].partition(": ")[2] or "no reason given"
        result.update(cause=f"session stop requested ({reason})", triggered_by="the operator (session stop)")
        how = ""
    elif first is faulted:
        reason = re.match(r"FAULTED \((.*)\)(: reference frozen.*)?$", first["text"])
        result.update(cause=reason.group(1) if reason else first["text"],
                      triggered_by="the trajectory generator (fault)")
        how = ""
    else:
        result.update(cause=first["text"], triggered_by="the trajectory generator (planning)")
        how = ""
    result["line"] = (f"Stopped at cycle {cycle}{of_total} after {format_duration(first['time'])}: "
                      f"{result['cause']}. Triggered by {result['triggered_by']}{how}.")
    return result


def prescription(session: Session) -> dict[str, Any]:
    """The therapy settings in effect at the start (trajectory_generator parameters; None = not recorded)."""
    parameters = _generator_parameters(session)
    out = {key: parameters.get(key) for key in PRESCRIPTION_KEYS}
    out["cycles"] = cycles_prescribed(session) if out["cycles"] is None else out["cycles"]
    return out


def _mean(rows, key) -> float | None:
    values = [row[key] for row in rows if row.get(key) is not None]
    return float(np.mean(values)) if values else None


def _largest(rows, key) -> float | None:
    values = [row[key] for row in rows if row.get(key) is not None]
    return float(max(values)) if values else None


def achieved(session: Session, table: list[dict[str, Any]]) -> dict[str, Any]:
    """What the session reached: cycles, largest flexion/extension, mean speed and holds, duration."""
    return {"cycles_started": len(table), "cycles_completed": sum(1 for r in table if r.get("completed")),
            "flexion_deg": _largest(table, "flexion_deg"), "extension_deg": _largest(table, "extension_deg"),
            "prescribed_flexion_deg": _largest(table, "prescribed_flexion_deg"),
            "prescribed_extension_deg": _largest(table, "prescribed_extension_deg"),
            "speed_deg_s": _mean(table, "speed_deg_s"), "hold_flexion": _mean(table, "hold_flexion"),
            "hold_extension": _mean(table, "hold_extension"), "duration": session.duration}


def load(session: Session) -> dict[str, Any] | None:
    """The patient load the controller identified last (an excited estimate preferred); None without one."""
    estimate = session.load
    if estimate is None or not len(estimate):
        return None
    finite = np.isfinite(estimate["mass"])
    if not finite.any():
        return None
    excited = finite & (estimate["excited"] > 0.5)
    i = int(np.flatnonzero(excited if excited.any() else finite)[-1])
    return {"time": float(estimate.time[i]), "mass": float(estimate["mass"][i]),
            "mass_stddev": float(estimate["mass_stddev"][i]), "com_distance": float(estimate["com_distance"][i]),
            "com_distance_stddev": float(estimate["com_distance_stddev"][i]),
            "residual_rms": float(estimate["residual_rms"][i]), "enabled": bool(estimate["enabled"][i] > 0.5),
            "excited": bool(estimate["excited"][i] > 0.5), "samples": int(len(estimate))}


def resistance(session: Session) -> dict[str, Any]:
    """Patient resistance: the peak interaction torque (during the session) and the load reversals."""
    out: dict[str, Any] = {"peak_interaction_torque": None, "at": None, "cycle": None,
                           "limit": None, "reversals": [], "count": 0}
    limit = session.parameters.get(names.SAFETY_MONITOR, {}).get("max_interaction_torque")
    if isinstance(limit, (int, float)) and not isinstance(limit, bool):
        out["limit"] = float(limit)
    controller = session.controller
    if controller is not None and len(controller):
        inside = (controller.time >= 0) & (controller.time <= session.end)
        if inside.any():
            values = np.abs(controller["interaction_torque"]) * inside
            i = int(np.argmax(values))
            out.update(peak_interaction_torque=float(values[i]), at=float(controller.time[i]),
                       cycle=cycle_at(session, float(controller.time[i])))
    for event in _generator_events(session):
        text = event["text"]
        if text.startswith("load reversal") and not text.startswith("load reversal: back to"):
            out["reversals"].append({"time": event["time"], "cycle": cycle_at(session, event["time"]),
                                     "reason": text.partition(": ")[2]})
    out["count"] = len(out["reversals"])
    return out
