"""Therapy settings table, profiles and preset files (therapy_profiles.py)."""
import dataclasses
import pathlib

import pytest
from swingboard_dynamics import Linkage, default_config

from swingboard_controller import session as sm
from swingboard_controller.therapy_profiles import (PROFILES, READ_ONLY, SETTINGS, PresetError, TherapySettings,
                                                    check_value, for_profile, load_preset)

REPO = pathlib.Path(__file__).resolve().parents[3]
PRESETS = sorted((REPO / "config" / "presets").glob("*.yaml"))


def test_settings_table_and_dataclass_agree():
    defaults = TherapySettings()
    assert [f.name for f in dataclasses.fields(TherapySettings)] == list(SETTINGS)
    for name, info in SETTINGS.items():
        assert getattr(defaults, name) == info.default, name
        assert type(info.default) is type(getattr(defaults, name))
        assert info.meaning and info.applies


def test_profiles_set_their_defaults_and_differ():
    head, arm = for_profile("head"), for_profile("arm")
    assert (head.flexion_deg, head.extension_deg) == (28.0, 38.0)           # the paper's cervical range
    assert (arm.profile, arm.flexion_deg, arm.board_speed_deg_s) == ("arm", 22.0, 3.0)
    with pytest.raises(PresetError, match="unknown profile 'leg'"):
        for_profile("leg")
    assert set(PROFILES) == set(SETTINGS["profile"].choices)


def test_paper_head_range_exceeds_the_shipped_linkage_and_is_refused_unless_clamped():
    session = sm.Session(Linkage(default_config()), for_profile("head"))
    reason = session.check_settings(for_profile("head"))
    assert "beyond the mechanism's reach" in reason
    clamped = for_profile("head").updated({"range_limit_policy": "clamp", "hold_flexion": 0.0})
    assert session.check_settings(clamped) == ""
    assert session.check_settings(for_profile("arm")) == ""                  # arm fits the reach


@pytest.mark.parametrize("name, value, message", [
    ("flexion_deg", 91.0, "flexion_deg=91.0 is above its maximum 90 deg"),
    ("hold_flexion", -1.0, "below its minimum 0 s"),
    ("cycles", 2.5, "cycles must be a int"),
    ("speed_mode", "fast", "speed_mode='fast' is not one of board_speed, cycle_period"),
    ("board_speed_deg_s", float("nan"), "not a finite number"),
    ("nonsense", 1.0, "unknown setting 'nonsense'"),
])
def test_check_value_names_the_limit(name, value, message):
    with pytest.raises(PresetError, match=message.replace("(", r"\(").replace(".", r"\.")):
        check_value(name, value)


def test_integers_are_accepted_for_float_settings():
    assert check_value("flexion_deg", 20) == 20.0 and isinstance(check_value("flexion_deg", 20), float)


@pytest.mark.parametrize("path", PRESETS, ids=lambda p: p.stem)
def test_shipped_presets_load_and_run_on_the_shipped_linkage(path):
    values = load_preset(path)
    settings = for_profile(values.get("profile", "head")).updated(values)
    session = sm.Session(Linkage(default_config()), settings)
    assert session.check_settings(settings) == ""


def test_preset_errors_are_one_clear_line(tmp_path):
    missing = tmp_path / "missing.yaml"
    with pytest.raises(PresetError, match="cannot read preset"):
        load_preset(missing)
    bad = tmp_path / "bad.yaml"
    bad.write_text("trajectory_generator: [")
    with pytest.raises(PresetError, match="not valid YAML"):
        load_preset(bad)
    bad.write_text("controller:\n  ros__parameters: {}\n")
    with pytest.raises(PresetError, match="no 'trajectory_generator: ros__parameters:' section"):
        load_preset(bad)
    bad.write_text("trajectory_generator:\n  ros__parameters:\n    envelope_flexion_deg: 80.0\n")
    with pytest.raises(PresetError, match="read-only"):
        load_preset(bad)
    bad.write_text("trajectory_generator:\n  ros__parameters:\n    hold_flexion: 2000.0\n")
    with pytest.raises(PresetError, match="above its maximum 900"):
        load_preset(bad)
    assert all(SETTINGS[name].applies != READ_ONLY for name in load_preset(PRESETS[0]))
