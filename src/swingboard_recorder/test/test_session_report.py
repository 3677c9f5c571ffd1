"""The session report people read: outcome line, per-cycle table, grouped events, summary.json schema.

The bags are written with the project's bag writer from real swingboard_msgs (conftest
``write_therapy_bag``): a completed session, one stopped by the therapist's emergency stop and
one stopped by a drive fault. Expected figures are computed here from the messages as written,
independently of the report code.
"""
from __future__ import annotations

import json
import math
import pathlib
import re

import numpy as np
import pytest

from swingboard_recorder import report, summary_schema

REPO = pathlib.Path(__file__).resolve().parents[3]
MONITOR_STALL = "monitor did not run for"


def _build(bag, tmp_path):
    out = tmp_path / (bag["directory"].name + "-report")
    summary, text, _ = report.build_report(bag["directory"], out)
    return summary, text, out


def expected_cycles(bag):
    """Per cycle from the written messages: time span of its moves and holds, reference and measured extremes."""
    setpoints = bag["messages"]["/swingboard/setpoint"]
    boards = bag["messages"]["/swingboard/board_state"]
    out = {}
    for number in sorted({m.cycle_index for _, m in setpoints if m.cycle_index >= 1}):
        rows = [(t, m) for t, m in setpoints if m.cycle_index == number and m.phase in (2, 3, 4, 5)]
        start, end = rows[0][0], rows[-1][0]
        measured = [m.board_angle for t, m in boards if start - 1e-9 <= t <= end + 1e-9]
        holds = {phase: sum(1 for _, m in rows if m.phase == phase) / 100.0 for phase in (3, 5)}
        out[number] = {"start": start, "end": end,
                       "prescribed_flexion_deg": math.degrees(max(m.board_angle for _, m in rows)),
                       "prescribed_extension_deg": -math.degrees(min(m.board_angle for _, m in rows)),
                       "flexion_deg": math.degrees(max(measured)), "extension_deg": -math.degrees(min(measured)),
                       "hold_flexion": holds[3], "hold_extension": holds[5]}
    return out


def assert_cycle_table_matches_the_bag(summary, bag):
    expected = expected_cycles(bag)
    assert [row["cycle"] for row in summary["cycles"]] == sorted(expected)
    for row in summary["cycles"]:
        want = expected[row["cycle"]]
        assert row["start"] == pytest.approx(want["start"], abs=1e-6)
        assert row["end"] == pytest.approx(want["end"], abs=1e-6)
        for key in ("prescribed_flexion_deg", "prescribed_extension_deg", "flexion_deg", "extension_deg"):
            assert row[key] == pytest.approx(want[key], abs=1e-6), (row["cycle"], key)
        for key in ("hold_flexion", "hold_extension"):
            assert row[key] == pytest.approx(want[key], abs=0.011), (row["cycle"], key)


def assert_stall_warnings_grouped(summary, bag, page):
    """The repeated 'monitor did not run' warning is one row with its count and time span."""
    written = [(t, m.data) for t, m in bag["messages"]["/swingboard/events"] if MONITOR_STALL in m.data]
    assert len(written) >= 10
    rows = [g for g in summary["event_groups"] if MONITOR_STALL in g["text"]]
    assert len(rows) == 1
    row = rows[0]
    assert row["count"] == len(written) and row["severity"] == "warning" and row["node"] == "safety_monitor"
    assert row["first"] == pytest.approx(written[0][0], abs=1e-6)
    assert row["last"] == pytest.approx(written[-1][0], abs=1e-6)
    durations = [float(re.search(r"for (\d+\.\d+) s", text).group(1)) for _, text in written]
    assert f"for {min(durations):.3f}..{max(durations):.3f} s" in row["text"]
    # the full list keeps every one of them, in summary.json and in the collapsed section of the page
    assert sum(MONITOR_STALL in e["text"] for e in summary["events"]) == len(written)
    grouped, _, full = page.partition("<details>")
    assert grouped.count(MONITOR_STALL) == 1 and full.count(MONITOR_STALL) == len(written)
    # safety events are listed first
    severities = [g["severity"] for g in summary["event_groups"]]
    assert severities == sorted(severities, key=("safety", "warning", "info").index)


def assert_self_contained(out):
    page = (out / "index.html").read_text()
    sources = re.findall(r'(?:src|href)="([^"]*)"', page)
    assert sources and all(s.startswith("data:image/png;base64,") for s in sources), sources
    assert "@media print" in page
    return page


def test_completed_session(therapy_bag, tmp_path):
    bag = therapy_bag("done", cycles=3)
    summary, text, out = _build(bag, tmp_path)
    outcome = summary["outcome"]
    assert outcome["status"] == "completed"
    assert outcome["line"] == f"Completed 3 of 3 cycles in {summary['duration']:.1f} s."
    assert summary["duration"] == pytest.approx(bag["session_end"], abs=0.11)
    assert outcome["cycles_completed"] == 3 and outcome["triggered_by"] == ""
    assert all(row["completed"] for row in summary["cycles"])
    assert_cycle_table_matches_the_bag(summary, bag)
    # warm-up: the first cycle is given 0.8 of the range, the others the full range
    assert summary["cycles"][0]["prescribed_flexion_deg"] == pytest.approx(0.8 * 12.0, abs=0.01)
    assert summary["cycles"][1]["prescribed_extension_deg"] == pytest.approx(14.0, abs=0.01)
    assert summary["achieved"]["flexion_deg"] == pytest.approx(0.97 * 12.0, abs=0.01)
    for row in summary["cycles"]:
        assert row["prescribed_speed_deg_s"] == pytest.approx(8.0, rel=0.03)
    assert summary["prescription"]["flexion_deg"] == 12.0 and summary["course_id"] == "course-7"
    assert summary["load"]["mass"] == pytest.approx(4.2) and summary["load"]["excited"]
    assert summary["resistance"]["count"] == 0
    # time axis: 0 is the session start, the bring-up before it is negative
    assert summary["recording"]["start"] == pytest.approx(-1.0, abs=1e-6)
    timing = [t for t in summary["timing"] if t["name"] == "trajectory_generator: setpoint timing"]
    assert timing and timing[0]["worst_level"] == "WARN" and timing[0]["values"]["late_ticks"]["max"] > 0
    page = assert_self_contained(out)
    assert_stall_warnings_grouped(summary, bag, page)
    assert text.splitlines()[3] == f"OUTCOME: {outcome['line']}"
    assert page.index(outcome["line"]) < page.index("Per cycle") < page.index("Events") < page.index("Engineer")
    assert json.loads((out / "summary.json").read_text()) == summary
    for name in report.PLOTS:
        assert (out / name).stat().st_size > 10000, name


def test_session_stopped_by_the_emergency_stop(therapy_bag, tmp_path):
    bag = therapy_bag("estop", cycles=3, stop="estop", stop_at=8.0)
    summary, text, out = _build(bag, tmp_path)
    outcome = summary["outcome"]
    assert outcome["status"] == "stopped" and outcome["cycle"] == 2 and outcome["stop_category"] == 1
    assert outcome["line"] == ("Stopped at cycle 2 of 3 after 8.0 s: emergency stop requested: therapist pressed "
                               "STOP. Triggered by the therapist or operator (emergency stop); Category 1 stop.")
    assert outcome["cycles_completed"] == 1
    assert [row["completed"] for row in summary["cycles"]] == [True, False]
    assert_cycle_table_matches_the_bag(summary, bag)
    page = assert_self_contained(out)
    assert_stall_warnings_grouped(summary, bag, page)
    assert 'class="outcome stopped"' in page and outcome["line"] in page
    stops = [g for g in summary["event_groups"] if g["severity"] == "safety" and "emergency_stop" in g["text"]]
    assert stops and stops[0]["first"] == pytest.approx(8.0, abs=0.011)
    # the start-up STOP (inputs not yet received) is before the session: not the outcome, listed last of the safety rows
    startup = [g for g in summary["event_groups"] if "not yet received" in g["text"]]
    assert startup and startup[0]["last"] < 0
    safety_rows = [g for g in summary["event_groups"] if g["severity"] == "safety"]
    assert safety_rows[0]["first"] >= 0


def test_session_stopped_by_a_drive_fault(therapy_bag, tmp_path):
    bag = therapy_bag("fault", cycles=3, stop="fault", stop_at=15.0)
    summary, text, out = _build(bag, tmp_path)
    outcome = summary["outcome"]
    assert outcome["status"] == "stopped" and outcome["cycle"] == 3 and outcome["stop_category"] == 0
    assert outcome["line"] == ("Stopped at cycle 3 of 3 after 15.0 s: driver faults: drive heartbeat lost. "
                               "Triggered by the drive (a drive or driver fault); Category 0 stop.")
    assert [f["name"] for f in outcome["faults"]] == ["driver_fault_flags"]
    assert outcome["cycles_completed"] == 2
    assert_cycle_table_matches_the_bag(summary, bag)
    page = assert_self_contained(out)
    assert_stall_warnings_grouped(summary, bag, page)
    assert f"OUTCOME: {outcome['line']}" in text


def test_load_reversal_is_counted_with_its_cycle_and_reason(therapy_bag, tmp_path):
    bag = therapy_bag("reversal", cycles=3, reversal_at=9.0)
    summary, _, out = _build(bag, tmp_path)
    resistance = summary["resistance"]
    assert resistance["count"] == 1
    assert resistance["reversals"][0]["cycle"] == 2
    assert resistance["reversals"][0]["reason"].startswith("interaction torque 16.2 N*m above 15 N*m")
    assert resistance["limit"] == 15.0 and resistance["peak_interaction_torque"] == pytest.approx(3.0, abs=0.01)
    assert "Load reversals (patient resistance): <b>1</b>" in (out / "index.html").read_text()
    assert summary["outcome"]["status"] == "completed"


def test_summary_json_follows_its_schema(therapy_bag, tmp_path, session_bag):
    import jsonschema

    jsonschema.Draft202012Validator.check_schema(summary_schema.SESSION_SCHEMA)
    jsonschema.Draft202012Validator.check_schema(summary_schema.COURSE_SCHEMA)
    bags = [therapy_bag("a"), therapy_bag("b", stop="estop", stop_at=8.0), therapy_bag("c", stop="fault", stop_at=15.0),
            therapy_bag("d", course_id=None, repeated_warnings=0), session_bag]
    for bag in bags:
        _, _, out = _build(bag, tmp_path)
        document = json.loads((out / "summary.json").read_text())
        summary_schema.validate(document)
        assert document["schema_version"] == summary_schema.SCHEMA_VERSION
    broken = dict(document)
    del broken["outcome"]
    with pytest.raises(jsonschema.ValidationError):
        summary_schema.validate(broken)
    wrong = json.loads(json.dumps(document))
    wrong["outcome"]["status"] = "fine"
    with pytest.raises(jsonschema.ValidationError):
        summary_schema.validate(wrong)


def test_documented_schemas_are_the_ones_in_use(capsys):
    for kind, name in (("session", "session-summary.schema.json"), ("course", "course-summary.schema.json")):
        documented = json.loads((REPO / "docs" / "schemas" / name).read_text())
        assert documented == summary_schema.SCHEMAS[kind], f"docs/schemas/{name}: regenerate with " \
                                                           f"swingboard-report --schema {kind}"
        assert report.main(["--schema", kind]) == 0
        assert json.loads(capsys.readouterr().out) == summary_schema.SCHEMAS[kind]


def test_a_bag_without_a_session_says_so(tmp_path):
    from rclpy.serialization import serialize_message
    from swingboard_msgs.msg import SessionStatus, TherapySetpoint
    from swingboard_recorder.bag_writer import BagWriter

    writer = BagWriter(tmp_path / "idle", "idle")
    writer.add_topic("/swingboard/setpoint", "swingboard_msgs/msg/TherapySetpoint")
    writer.add_topic("/swingboard/session_status", "swingboard_msgs/msg/SessionStatus")
    for i in range(50):
        log_time = 1_765_000_000_000_000_000 + i * 10_000_000
        writer.write("/swingboard/setpoint", serialize_message(TherapySetpoint(phase=0)), log_time)
        writer.write("/swingboard/session_status", serialize_message(SessionStatus(state=0, state_name="IDLE")),
                     log_time)
    writer.close()
    summary, text, out = report.build_report(tmp_path / "idle", tmp_path / "idle-report")
    assert summary["outcome"]["status"] == "not_started" and not summary["session_started"]
    assert summary["outcome"]["line"] == "Not started: no therapy session was recorded in this bag."
    assert summary["cycles"] == [] and summary["duration"] == pytest.approx(0.49)
    summary_schema.validate(summary)
    assert "No therapy cycle was recorded" in (out / "index.html").read_text()


def _write_garbage(path):
    path.mkdir(parents=True)
    (path / "broken_0.mcap").write_bytes(b"not an mcap file at all" * 10)


def test_course_page_collects_the_sessions_of_a_course(therapy_bag, tmp_path, capsys):
    runs = tmp_path / "runs"
    day = 86_400 * 10 ** 9
    start = 1_765_000_000_000_000_000
    # written out of order: the course is ordered by the sessions' start
    therapy_bag("runs/s3", flexion_deg=14.0, extension_deg=16.0, start_ns=start + 2 * day)
    therapy_bag("runs/s1", flexion_deg=10.0, extension_deg=12.0, start_ns=start)
    therapy_bag("runs/s2", flexion_deg=12.0, extension_deg=14.0, start_ns=start + day, stop="estop", stop_at=8.0)
    therapy_bag("runs/other/x1", course_id="course-9", start_ns=start + 3 * day)
    _write_garbage(runs / "broken")
    assert report.main(["--course", str(runs)]) == 0
    captured = capsys.readouterr()
    assert "course course-7: 3 sessions" in captured.out and "broken" in captured.err
    out = runs / "course"
    document = json.loads((out / "course.json").read_text())
    summary_schema.validate(document, "course")
    assert [c["course_id"] for c in document["courses"]] == ["course-7", "course-9"]
    sessions = document["courses"][0]["sessions"]
    assert [s["session"] for s in sessions] == ["s1", "s2", "s3"]
    assert [s["status"] for s in sessions] == ["completed", "stopped", "completed"]
    assert [s["prescribed_flexion_deg"] for s in sessions] == [10.0, 12.0, 14.0]
    for row in sessions:      # the achieved range is the session report's own figure
        single = report.summarize_bag(runs / row["bag"])[0]
        assert row["flexion_deg"] == pytest.approx(single["achieved"]["flexion_deg"])
        assert row["extension_deg"] == pytest.approx(single["achieved"]["extension_deg"])
        assert row["line"] == single["outcome"]["line"]
    assert [s["safety_stops"] for s in sessions] == [0, 1, 0]
    assert [s["interruptions"] for s in sessions] == [0, 1, 0]
    assert [u["bag"] for u in document["unreadable"]] == ["broken"]
    page = assert_self_contained(out)
    assert page.count("<h2>Course ") == 2 and "course-7" in page
    assert page.index(sessions[0]["line"]) < page.index(sessions[2]["line"])
    assert (out / "trend_1.png").stat().st_size > 10000
    # only one course
    assert report.main(["--course", str(runs), "--course-id", "course-9", "--out", str(tmp_path / "c9"),
                        "--json"]) == 0
    only = json.loads(capsys.readouterr().out)
    assert [c["course_id"] for c in only["courses"]] == ["course-9"]


def test_course_page_reuses_current_session_reports(therapy_bag, tmp_path):
    bag = therapy_bag("runs/s1")
    _, _, out = report.build_report(bag["directory"])          # <bag>/report/summary.json
    cached = json.loads((out / "summary.json").read_text())
    cached["outcome"]["line"] = "marker: read from the cached summary"
    (out / "summary.json").write_text(json.dumps(cached))
    document, course_out = __import__("swingboard_recorder.course", fromlist=["build_course"]).build_course(
        tmp_path / "runs")
    assert document["courses"][0]["sessions"][0]["line"] == "marker: read from the cached summary"
    page = (course_out / "index.html").read_text()
    assert 'href="../s1/report/index.html"' in page
