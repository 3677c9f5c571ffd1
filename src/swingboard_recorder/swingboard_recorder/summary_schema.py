"""The JSON Schemas (draft 2020-12) of ``summary.json`` (one session) and ``course.json`` (a course).

Versioned: ``schema_version`` in every file says which version of the schema it follows. A new
version is made when a field is removed, renamed or changes meaning; new optional fields do not
need one. Version history:

* 1 (no ``schema`` field): the first report (cycles with signed extension, event list).
* 2: session axis (times from the session start), outcome, prescription, achieved, per-cycle
  prescribed/achieved table, load, resistance, timing health, event groups; extension is the
  magnitude of the most negative board angle (the therapy settings' convention).

``swingboard-report --schema`` prints the session schema, ``--schema course`` the course schema;
docs/schemas/ holds the same files (a test keeps them equal).
"""
from __future__ import annotations

from typing import Any

SCHEMA_ID = "swingboard-session-summary"
SCHEMA_VERSION = 2
COURSE_SCHEMA_ID = "swingboard-course-summary"
COURSE_SCHEMA_VERSION = 1

_NUMBER = {"type": "number"}
_NUMBER_OR_NULL = {"type": ["number", "null"]}
_INT_OR_NULL = {"type": ["integer", "null"]}
_STRING = {"type": "string"}
_STATS = {"type": "object", "required": ["rms", "p95", "max"],
          "properties": {"rms": _NUMBER, "p95": _NUMBER, "max": _NUMBER}}
_WORK = {"type": "object", "required": ["positive", "negative", "net"],
         "properties": {"positive": _NUMBER, "negative": _NUMBER, "net": _NUMBER}}
_FAULT = {"type": "object", "required": ["code", "name", "text", "level", "stop_category"],
          "properties": {"code": {"type": "integer"}, "name": _STRING, "text": _STRING,
                         "level": _STRING, "stop_category": {"type": "integer"}}}
_OUTCOME = {
    "type": "object",
    "description": "How the session ended; 'line' is the sentence the report opens with.",
    "required": ["status", "line", "cycles_completed", "cycles_prescribed", "cycle", "time", "cause",
                 "triggered_by", "stop_category", "faults"],
    "properties": {
        "status": {"enum": ["completed", "stopped", "incomplete", "not_started"]},
        "line": _STRING,
        "cycles_completed": {"type": "integer", "minimum": 0},
        "cycles_prescribed": {**_INT_OR_NULL, "description": "null: not bounded by a count"},
        "cycle": {"type": "integer", "minimum": 0, "description": "cycle at the stop (or the last one)"},
        "time": {**_NUMBER_OR_NULL, "description": "s on the session axis of the stop / the end"},
        "cause": {**_STRING, "description": "the cause in words"},
        "triggered_by": {**_STRING, "description": "who or what triggered the stop ('' when completed)"},
        "stop_category": {"type": ["integer", "null"], "enum": [0, 1, 2, None]},
        "faults": {"type": "array", "items": _FAULT},
    },
}
_CYCLE = {
    "type": "object",
    "required": ["cycle", "start", "end", "duration", "prescribed_flexion_deg", "prescribed_extension_deg",
                 "prescribed_speed_deg_s", "hold_flexion", "hold_extension", "completed"],
    "properties": {
        "cycle": {"type": "integer", "minimum": 1},
        "start": _NUMBER, "end": _NUMBER, "duration": {"type": "number", "minimum": 0},
        "prescribed_flexion_deg": {**_NUMBER, "description": "largest reference board angle in the cycle"},
        "prescribed_extension_deg": {**_NUMBER, "description": "minus the smallest reference board angle"},
        "prescribed_speed_deg_s": {**_NUMBER_OR_NULL, "description": "mean |reference board speed| of the moves"},
        "flexion_deg": {**_NUMBER, "description": "largest measured board angle in the cycle"},
        "extension_deg": {**_NUMBER, "description": "minus the smallest measured board angle"},
        "speed_deg_s": {**_NUMBER_OR_NULL, "description": "mean measured board speed during the moves"},
        "hold_flexion": {"type": "number", "minimum": 0, "description": "s held at the flexion end"},
        "hold_extension": {"type": "number", "minimum": 0, "description": "s held at the extension end"},
        "peak_interaction_torque": {**_NUMBER, "description": "N*m, largest |interaction torque|"},
        "completed": {"type": "boolean"},
    },
}
_EVENT = {
    "type": "object",
    "required": ["time", "source", "text"],
    "properties": {"time": _NUMBER, "source": {"enum": ["safety", "session", "event"]}, "node": _STRING,
                   "text": _STRING, "level": _STRING, "stop_category": {"type": "integer"},
                   "latched": {"type": "boolean"}, "faults": {"type": "array", "items": _FAULT},
                   "state": _STRING, "cycle": {"type": "integer"}, "last_event": _STRING},
}
_EVENT_GROUP = {
    "type": "object",
    "required": ["severity", "source", "node", "count", "first", "last", "text", "example"],
    "properties": {"severity": {"enum": ["safety", "warning", "info"]}, "source": _STRING, "node": _STRING,
                   "count": {"type": "integer", "minimum": 1}, "first": _NUMBER, "last": _NUMBER,
                   "text": {**_STRING, "description": "the text, each number shown as the range it took"},
                   "example": {**_STRING, "description": "the first event of the group as it was"}},
}
_TIMING = {
    "type": "object",
    "required": ["name", "node", "samples", "worst_level", "not_ok_fraction", "last_message", "timing", "values"],
    "properties": {"name": _STRING, "node": _STRING, "samples": {"type": "integer"},
                   "worst_level": {"enum": ["OK", "WARN", "ERROR", "STALE"]},
                   "not_ok_fraction": {"type": "number", "minimum": 0, "maximum": 1},
                   "last_message": _STRING, "timing": {"type": "boolean"},
                   "values": {"type": "object", "additionalProperties": {
                       "type": "object", "required": ["last", "max"],
                       "properties": {"last": _STRING, "max": _NUMBER_OR_NULL}}}},
}
_MOTION = {"type": "object", "required": ["peak", "at", "limit", "time_over_limit"],
           "properties": {"peak": _NUMBER, "at": _NUMBER, "limit": _NUMBER, "time_over_limit": _NUMBER}}

SESSION_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": f"urn:swingboard:{SCHEMA_ID}:{SCHEMA_VERSION}",
    "title": "swingboard session summary (summary.json of swingboard-report)",
    "description": "Figures of one recorded therapy session. SI units except names ending _deg "
                   "(degrees) and _deg_s (deg/s); times in s on the session axis (0 = session start).",
    "type": "object",
    "required": ["schema", "schema_version", "session", "started", "course_id", "profile", "time_origin_ns",
                 "session_started", "duration", "recording", "topic_counts", "outcome", "prescription",
                 "achieved", "cycles", "load", "resistance", "limits", "timing", "event_groups", "events",
                 "problems"],
    "properties": {
        "schema": {"const": SCHEMA_ID},
        "schema_version": {"const": SCHEMA_VERSION},
        "session": {**_STRING, "description": "session id (the bag's name)"},
        "started": {**_STRING, "description": "UTC start of the recording as the recorder noted it"},
        "course_id": {**_STRING, "description": "patient/course id chosen by the user ('' = none)"},
        "profile": _STRING,
        "time_origin_ns": {"type": "integer", "description": "bag log time (ns since the epoch) of time 0"},
        "session_started": {"type": "boolean"},
        "duration": {"type": "number", "minimum": 0, "description": "s from the session start to its end"},
        "recording": {"type": "object", "required": ["start", "end"],
                      "properties": {"start": _NUMBER, "end": _NUMBER}},
        "topic_counts": {"type": "object", "additionalProperties": {"type": "integer"}},
        "outcome": _OUTCOME,
        "prescription": {"type": "object", "description": "trajectory_generator settings at its start "
                                                          "(null = not recorded)",
                         "properties": {"profile": {"type": ["string", "null"]},
                                        "speed_mode": {"type": ["string", "null"]},
                                        "cycles": _INT_OR_NULL},
                         "additionalProperties": {"type": ["number", "string", "null"]}},
        "achieved": {"type": "object",
                     "required": ["cycles_started", "cycles_completed", "flexion_deg", "extension_deg",
                                  "prescribed_flexion_deg", "prescribed_extension_deg", "speed_deg_s",
                                  "hold_flexion", "hold_extension", "duration"],
                     "properties": {"cycles_started": {"type": "integer"}, "cycles_completed": {"type": "integer"},
                                    "duration": _NUMBER},
                     "additionalProperties": _NUMBER_OR_NULL},
        "cycles": {"type": "array", "items": _CYCLE},
        "load": {"oneOf": [{"type": "null"}, {
            "type": "object", "required": ["time", "mass", "mass_stddev", "com_distance", "com_distance_stddev",
                                           "residual_rms", "enabled", "excited", "samples"],
            "properties": {"time": _NUMBER, "mass": {**_NUMBER, "description": "kg"},
                           "mass_stddev": _NUMBER_OR_NULL,
                           "com_distance": {**_NUMBER_OR_NULL, "description": "m from D"},
                           "com_distance_stddev": _NUMBER_OR_NULL,
                           "residual_rms": {**_NUMBER_OR_NULL, "description": "N*m"},
                           "enabled": {"type": "boolean"}, "excited": {"type": "boolean"},
                           "samples": {"type": "integer"}}}]},
        "resistance": {"type": "object",
                       "required": ["peak_interaction_torque", "at", "cycle", "limit", "reversals", "count"],
                       "properties": {"peak_interaction_torque": _NUMBER_OR_NULL, "at": _NUMBER_OR_NULL,
                                      "cycle": _INT_OR_NULL, "limit": _NUMBER_OR_NULL,
                                      "count": {"type": "integer"},
                                      "reversals": {"type": "array", "items": {
                                          "type": "object", "required": ["time", "cycle", "reason"],
                                          "properties": {"time": _NUMBER, "cycle": {"type": "integer"},
                                                         "reason": _STRING}}}}},
        "limits": {"type": "object", "required": ["speed", "acceleration", "jerk"],
                   "additionalProperties": {"type": "object", "required": ["value", "source"],
                                            "properties": {"value": _NUMBER, "source": _STRING}}},
        "board_point": {"type": "object", "required": ["speed", "acceleration", "jerk"],
                        "additionalProperties": _MOTION},
        "board_angle_deg": {"type": "object", "required": ["min", "max"],
                            "properties": {"min": _NUMBER, "max": _NUMBER}},
        "energy": {"type": "object", "additionalProperties": _WORK},
        "tracking": {"type": "object", "required": ["board_angle_error_deg", "crank_angle_error_deg", "samples"],
                     "properties": {"board_angle_error_deg": _STATS, "crank_angle_error_deg": _STATS,
                                    "samples": {"type": "integer"}}},
        "torque_parts": {"type": "object", "additionalProperties": _STATS},
        "torque_command": {"type": "object", "required": ["saturated_fraction"],
                           "properties": {"saturated_fraction": {"type": "number", "minimum": 0, "maximum": 1}},
                           "additionalProperties": _STATS},
        "timing": {"type": "array", "items": _TIMING},
        "event_groups": {"type": "array", "items": _EVENT_GROUP},
        "events": {"type": "array", "items": _EVENT},
        "problems": {"type": "array", "items": _STRING},
    },
}

_COURSE_SESSION = {
    "type": "object",
    "required": ["bag", "session", "started", "course_id", "profile", "status", "line", "cycles_completed",
                 "cycles_prescribed", "duration", "prescribed_flexion_deg", "prescribed_extension_deg",
                 "flexion_deg", "extension_deg", "interruptions", "safety_stops", "load_reversals", "pauses"],
    "properties": {
        "bag": {**_STRING, "description": "bag directory relative to the course directory"},
        "session": _STRING, "started": _STRING, "start_ns": {"type": "integer"}, "course_id": _STRING,
        "profile": _STRING,
        "status": _OUTCOME["properties"]["status"], "line": _STRING,
        "cycles_completed": {"type": "integer"}, "cycles_prescribed": _INT_OR_NULL, "duration": _NUMBER,
        "prescribed_flexion_deg": _NUMBER_OR_NULL, "prescribed_extension_deg": _NUMBER_OR_NULL,
        "flexion_deg": _NUMBER_OR_NULL, "extension_deg": _NUMBER_OR_NULL,
        "interruptions": {"type": "integer", "description": "safety stops + pauses + load reversals"},
        "safety_stops": {"type": "integer"}, "load_reversals": {"type": "integer"}, "pauses": {"type": "integer"},
        "problems": {"type": "array", "items": _STRING},
    },
}

COURSE_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": f"urn:swingboard:{COURSE_SCHEMA_ID}:{COURSE_SCHEMA_VERSION}",
    "title": "swingboard course summary (course.json of swingboard-report --course)",
    "type": "object",
    "required": ["schema", "schema_version", "directory", "courses", "unreadable"],
    "properties": {
        "schema": {"const": COURSE_SCHEMA_ID},
        "schema_version": {"const": COURSE_SCHEMA_VERSION},
        "directory": _STRING,
        "courses": {"type": "array", "items": {
            "type": "object", "required": ["course_id", "sessions"],
            "properties": {"course_id": {**_STRING, "description": "'' = sessions without a course id"},
                           "sessions": {"type": "array", "items": _COURSE_SESSION}}}},
        "unreadable": {"type": "array", "items": {"type": "object", "required": ["bag", "error"],
                                                  "properties": {"bag": _STRING, "error": _STRING}}},
    },
}

SCHEMAS = {"session": SESSION_SCHEMA, "course": COURSE_SCHEMA}


def validate(document: dict[str, Any], kind: str = "session") -> None:
    """Raise ``jsonschema.ValidationError`` when ``document`` does not follow its schema."""
    import jsonschema

    jsonschema.validate(document, SCHEMAS[kind], cls=jsonschema.Draft202012Validator)
