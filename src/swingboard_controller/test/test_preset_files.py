"""Preset files are read as bounded UTF-8 text from regular files only (therapy_profiles.read_preset_text).

Before: a binary file crashed the trajectory generator (UnicodeDecodeError out of load_preset) and
a FIFO hung it forever in read().
"""
import os
import threading

import pytest

from swingboard_controller.therapy_profiles import PRESET_MAX_BYTES, PresetError, load_preset

GOOD = "trajectory_generator:\n  ros__parameters:\n    cycles: 3\n"


def test_a_regular_utf8_preset_loads(tmp_path):
    path = tmp_path / "good.yaml"
    path.write_text(GOOD, encoding="utf-8")
    assert load_preset(path) == {"cycles": 3}


def test_a_binary_file_is_refused_with_one_line(tmp_path):
    path = tmp_path / "image.yaml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00\x00" * 8)
    with pytest.raises(PresetError, match="not UTF-8 text") as error:
        load_preset(path)
    assert "\n" not in str(error.value)


def test_a_fifo_is_refused_without_blocking(tmp_path):
    path = tmp_path / "fifo.yaml"
    os.mkfifo(path)
    outcome = {}

    def load():
        try:
            load_preset(path)
        except PresetError as error:
            outcome["error"] = str(error)

    thread = threading.Thread(target=load, daemon=True)
    thread.start()
    thread.join(timeout=10)          # a liveness bound: before the fix it never returned
    assert not thread.is_alive(), "load_preset blocked on a FIFO"
    assert "not a regular file (a FIFO)" in outcome["error"]


def test_a_directory_and_an_oversized_file_are_refused(tmp_path):
    with pytest.raises(PresetError, match="a directory|cannot read"):
        load_preset(tmp_path)
    big = tmp_path / "big.yaml"
    big.write_text(GOOD + "#" * (PRESET_MAX_BYTES + 1) + "\n")
    with pytest.raises(PresetError, match="more than the"):
        load_preset(big)
