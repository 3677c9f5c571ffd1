"""swingboard-session refuses, before anything starts, params files and overrides naming what no
node declares, and malformed YAML, each in one line (swingboard_bringup.params_check).

Before: an unknown node or parameter name was silently ignored by rclpy (the bed ran on the
default) and malformed YAML started all nodes, each printing a traceback.
"""
import pathlib

import pytest

from swingboard_bringup import bringup
from swingboard_bringup.params_check import check_params_file, declared_parameters

REPO = pathlib.Path(__file__).resolve().parents[3]


def _session(tmp_path, capsys, *args):
    code = bringup.main(["--runs-dir", str(tmp_path / "runs"), "--no-report", *args])
    err = capsys.readouterr().err.strip()
    return code, err


@pytest.mark.parametrize("text, expected", [
    ("controler:\n  ros__parameters:\n    proportional_gain: 60.0\n",
     "unknown node 'controler' (did you mean 'controller'?)"),
    ("controller:\n  ros__parameters:\n    proportional_gian: 60.0\n",
     "controller: unknown parameter 'proportional_gian' (did you mean 'proportional_gain'?)"),
    ("/driver:\n  ros__parameters:\n    safety_timeot: 0.1\n",
     "unknown parameter 'safety_timeot' (did you mean 'safety_timeout'?)"),
    ("/**:\n  ros__parameters:\n    use_sim_tme: true\n", "(did you mean 'use_sim_time'?)"),
    ("controller:\n  ros__parameters:\n    proportional_gain: [1, 2\n", "not valid YAML at line"),
    ("controller: 3\n", "has no 'ros__parameters:' mapping"),
])
def test_a_bad_params_file_is_refused_in_one_line_before_anything_starts(tmp_path, capsys, text, expected):
    path = tmp_path / "preset.yaml"
    path.write_text(text)
    code, err = _session(tmp_path, capsys, "--params-file", str(path))
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert expected in err, err
    assert not (tmp_path / "runs").exists()          # no run directory, no node started


def test_an_unknown_override_name_is_refused(tmp_path, capsys):
    code, err = _session(tmp_path, capsys, "--set", "trajectory_generator:board_sped_deg_s:=4.0")
    assert code == 2 and "(did you mean 'board_speed_deg_s'?)" in err, err


def test_the_shipped_configs_and_presets_pass():
    declared = declared_parameters()
    files = sorted((REPO / "config").glob("*.yaml")) + sorted((REPO / "config" / "presets").glob("*.yaml"))
    checked = 0
    for path in files:
        if path.name in ("linkage.yaml", "linkage_initial.yaml"):
            continue                                  # linkage designs, not params files
        check_params_file(path, declared)
        checked += 1
    assert checked >= 5


def test_every_node_declares_its_known_names():
    declared = declared_parameters()
    assert "safety_timeout" in declared["driver"] and "max_board_speed" in declared["safety_monitor"]
    assert "hard_max_board_speed" in declared["safety_monitor"] and "preset" in declared["trajectory_generator"]
    assert "proportional_gain" in declared["controller"] and "chunk_interval" in declared["recorder"]
