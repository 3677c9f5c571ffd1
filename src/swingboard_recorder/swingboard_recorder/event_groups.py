"""Events for people: each event gets a severity, repeated events become one counted row.

An event (from :func:`~swingboard_recorder.session_analysis.extract`) is a safety verdict
change, a session state change or a ``/swingboard/events`` text. Its **severity**:

* ``safety``: every safety verdict change, and the safety monitor's STOP latches, resets and
  verdicts; any text naming an emergency stop or the hand switch;
* ``warning``: texts that say something went wrong or was withheld (did not run, refused,
  failed, fault, lost, stale, zero torque, holding, load reversal, ...);
* ``info``: the rest (session progress, settings, start-up).

Events whose text is the same once its numbers are taken out (``monitor did not run for
0.021 s`` and ``... 0.087 s``) and that come from the same node with the same severity are one
group: its count, first and last time, and the text with each number shown as the range it took.
Groups are ordered safety first, then warning, then info; within each, the groups of the session
come before those that lie wholly before its start (the bring-up), safety rows STOP before WARN
before the rest, each by first occurrence.
"""
from __future__ import annotations

import re
from typing import Any

SEVERITIES = ("safety", "warning", "info")
_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
_SAFETY_TEXT = re.compile(r"STOP latched|^reset|^safety |emergency stop|hand switch|^armed", re.IGNORECASE)
_WARNING_TEXT = re.compile(r"did not run|refused|fail|fault|lost|stale|zero torque|holding|not possible|"
                           r"cannot|error|timeout|timed out|overflow|load reversal|warn|died|missed|late",
                           re.IGNORECASE)


def severity(event: dict[str, Any]) -> str:
    """``safety``, ``warning`` or ``info`` of one event (see the module docstring)."""
    if event["source"] == "safety":
        return "safety"
    text = event["text"]
    if event["source"] == "event" and event.get("node") == "safety_monitor" and _SAFETY_TEXT.search(text):
        return "safety"
    if re.search(r"emergency stop|hand switch", text, re.IGNORECASE):
        return "safety"
    if event["source"] == "session":
        return "warning" if event.get("state") == "FAULTED" else "info"
    return "warning" if _WARNING_TEXT.search(text) else "info"


def label(event: dict[str, Any]) -> str:
    """The event as one line of text (safety changes with their level, category and latch)."""
    if event["source"] == "safety":
        category = event.get("stop_category")
        how = f" (Category {category})" if category in (0, 1, 2) else ""
        return f"safety {event['level']}{how}{' latched' if event.get('latched') else ''}: {event['text']}"
    if event["source"] == "session":
        return f"session state {event['text']}" + (f" at cycle {event['cycle']}" if event.get("cycle") else "")
    return event["text"]


def _merged_text(pattern: str, numbers: list[list[str]]) -> str:
    """The pattern with each ``#`` replaced by its value (all equal) or ``low..high``."""
    pieces = pattern.split("\x00")
    out = [pieces[0]]
    for position, piece in enumerate(pieces[1:]):
        column = [row[position] for row in numbers if position < len(row)]
        values = sorted(set(column), key=lambda v: float(v))
        if len(values) <= 1:
            out.append(values[0] if values else "#")
        else:
            out.append(f"{values[0]}..{values[-1]}")
        out.append(piece)
    return "".join(out)


def group(events: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The grouped events: ``[{severity, source, node, text, count, first, last, example}, ...]``."""
    groups: dict[tuple, dict[str, Any]] = {}
    for event in events:
        text = label(event)
        pattern = _NUMBER.sub("\x00", text)
        key = (severity(event), event["source"], event.get("node", ""), pattern)
        entry = groups.get(key)
        if entry is None:
            entry = groups[key] = {"severity": key[0], "source": event["source"], "node": key[2],
                                   "count": 0, "first": event["time"], "last": event["time"],
                                   "example": text, "_pattern": pattern, "_numbers": []}
        entry["count"] += 1
        entry["last"] = event["time"]
        entry["_numbers"].append(_NUMBER.findall(text))
    out = []
    for entry in groups.values():
        entry["text"] = _merged_text(entry.pop("_pattern"), entry.pop("_numbers"))
        out.append(entry)
    # within a severity: the session's own events first, the start-up before it (all < 0) after
    # them; safety rows: STOPs first, then WARNs, then the rest (OK again, armed, resets)
    out.sort(key=lambda g: (SEVERITIES.index(g["severity"]), g["last"] < 0, _rank(g), g["first"]))
    return out


def _rank(entry: dict[str, Any]) -> int:
    if entry["severity"] != "safety":
        return 0
    text = entry["text"]
    return 0 if "STOP" in text or "emergency" in text else 1 if "WARN" in text else 2


def counts(groups: list[dict[str, Any]]) -> dict[str, int]:
    """Events per severity (a group counts with its count)."""
    totals = dict.fromkeys(SEVERITIES, 0)
    for entry in groups:
        totals[entry["severity"]] += entry["count"]
    return totals
