"""The panel's picture of the bed (no ROS, no clock) and its binding rule."""
import math

import pytest

from swingboard_bringup.panel import check_binding, typed_text
from swingboard_bringup.panel_model import Cause, PanelModel, command_result


def _safety(model, now, level=0, causes=()):
    model.update_safety(now, level=level, stop_category=1 if level == 2 else 255, latched=level == 2,
                        causes=list(causes))


def test_a_panel_that_hears_nothing_says_the_bed_is_lost():
    model = PanelModel(stale_after=0.5)
    model.start(10.0)
    picture = model.snapshot(10.3)
    assert not picture["connected"] and "no safety status" in picture["reason"]
    _safety(model, 10.4)
    assert model.snapshot(10.8)["connected"]
    lost = model.snapshot(11.0)
    assert not lost["connected"] and "bed lost" in lost["reason"] and "0.6 s" in lost["reason"]


def test_stale_samples_are_not_shown_as_live():
    model = PanelModel(stale_after=0.5)
    model.start(0.0)
    _safety(model, 1.0)
    model.update_board(5.0, math.radians(3.0), (0.3, 0.4), True)
    model.update_setpoint(math.radians(2.5))
    sample = model.snapshot(1.2)["sample"]
    assert sample["angle_deg"] == pytest.approx(3.0) and sample["setpoint_deg"] == pytest.approx(2.5)
    assert sample["speed"] == pytest.approx(0.5) and sample["t"] == 5.0
    assert model.snapshot(2.0)["sample"] is None


def test_session_and_safety_in_words():
    model = PanelModel()
    model.start(0.0)
    model.update_session(0.1, state_name="RUNNING", profile="head", cycle=2, cycles_total=5, elapsed=30.0,
                         remaining=-1.0, range_flexion=math.radians(10.0), range_extension=math.radians(-8.0),
                         last_event="cycle 2")
    _safety(model, 0.1, level=2, causes=[Cause("emergency_stop", "emergency stop requested: panel", "STOP")])
    picture = model.snapshot(0.2)
    assert picture["session"]["cycle"] == 2 and picture["session"]["cycles_total"] == 5
    assert picture["session"]["remaining"] is None
    assert picture["session"]["range_flexion_deg"] == pytest.approx(10.0)
    assert picture["safety"]["level"] == "STOP" and picture["safety"]["latched"]
    assert picture["safety"]["causes"][0]["text"] == "emergency stop requested: panel"
    assert "controlled stop" in picture["safety"]["stop_category"]


def test_answers_carry_the_nodes_words():
    assert command_result(False, "refused: no OK safety status", "start") == \
        {"ok": False, "message": "refused: no OK safety status"}
    assert command_result(True, "", "pause") == {"ok": True, "message": "pause: done"}


def test_off_loopback_needs_a_token():
    assert check_binding("127.0.0.1", None) is None
    with pytest.raises(ValueError, match="--token"):
        check_binding("0.0.0.0", None)
    assert check_binding("0.0.0.0", "s3cret") == "s3cret"
    assert len(check_binding("0.0.0.0", "generate")) >= 20


def test_the_page_ships_everything_it_loads():
    from swingboard_bringup.panel import STATIC

    html = (STATIC / "panel.html").read_text()
    assert "http://" not in html and "https://" not in html
    for asset in ("static/panel.css", "static/panel.js"):
        assert asset in html and (STATIC / asset.removeprefix("static/")).is_file()
    assert "http" not in (STATIC / "panel.js").read_text().replace('location.protocol === "https:"', "")


def test_a_number_field_gives_the_parameters_type():
    assert typed_text("80", 10.0) == "80.0"
    assert typed_text("4.5", 3.0) == "4.5"
    assert typed_text("3", 2) == "3" and typed_text("3.0", 2) == "3"
    assert typed_text("head_gentle", "") == "head_gentle"
    with pytest.raises(ValueError, match="not a number"):
        typed_text("fast", 1.0)
