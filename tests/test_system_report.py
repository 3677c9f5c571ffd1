"""End to end: the session report of a real short session on the simulated bed, with its course id."""
import json
import math

import pytest
from swingboard_common import names

from swingboard_recorder import report, summary_schema

pytestmark = [pytest.mark.node, pytest.mark.slow]


def test_report_of_a_real_session_tells_its_outcome_and_cycles(bed, read_bag, tmp_path):
    session = bed("--cycles", "1", "--course-id", "system-test-1")
    outcome = session.run_session(timeout_sec=120.0)
    session.close()
    assert outcome == "completed"

    summary, text, out = report.build_report(session.run_dir, tmp_path / "report")
    summary_schema.validate(json.loads((out / "summary.json").read_text()))
    assert summary["course_id"] == "system-test-1"           # recorded through the generator's parameter
    assert summary["outcome"]["status"] == "completed", summary["outcome"]
    assert summary["outcome"]["line"].startswith("Completed 1 of 1 cycles in ")
    assert f"OUTCOME: {summary['outcome']['line']}" in text

    # the cycle's figures against the bag, read with the independent mcap reader
    bag = read_bag(session.run_dir, [names.SETPOINT, names.BOARD_STATE])
    setpoints = [m for _, m in bag[names.SETPOINT] if m.cycle_index == 1 and m.phase in (2, 3, 4, 5)]
    (row,) = summary["cycles"]
    assert row["completed"]
    assert row["prescribed_flexion_deg"] == pytest.approx(math.degrees(max(m.board_angle for m in setpoints)))
    assert row["prescribed_extension_deg"] == pytest.approx(-math.degrees(min(m.board_angle for m in setpoints)))
    # reached: the measured extremes over the cycle's span (the report uses the header stamps, this
    # the log times: they differ by the transport delay, hence the tolerance)
    origin = summary["time_origin_ns"] * 1e-9
    measured = [math.degrees(m.board_angle) for t, m in bag[names.BOARD_STATE]
                if row["start"] <= t - origin <= row["end"]]
    assert row["flexion_deg"] == pytest.approx(max(measured), abs=0.3)
    assert row["extension_deg"] == pytest.approx(-min(measured), abs=0.3)
    # one cycle is all warm-up: 0.8 of the 10/10 deg range given, and reached within 0.5 deg
    assert row["prescribed_flexion_deg"] == pytest.approx(8.0, abs=0.1)
    assert row["flexion_deg"] > row["prescribed_flexion_deg"] - 0.5
    assert row["extension_deg"] > row["prescribed_extension_deg"] - 0.5
    assert summary["prescription"]["flexion_deg"] == 10.0 and summary["prescription"]["cycles"] == 1
    # the bring-up before the session start is on negative times; the session's safety events are none
    assert summary["recording"]["start"] < 0
    assert not [g for g in summary["event_groups"] if g["severity"] == "safety" and g["first"] >= 0
                and "STOP" in g["text"] and g["first"] <= summary["duration"]]
