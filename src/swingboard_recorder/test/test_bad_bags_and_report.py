"""The report of a session bag, and what every tool does with bags that are damaged."""
from __future__ import annotations

import json
import math
import shutil

import pytest
from mcap.writer import Writer

from swingboard_recorder import report
from swingboard_recorder.bag_reader import Bag, BagReadError


def test_report_summarizes_the_session(session_bag, tmp_path, capsys):
    out = tmp_path / "report"
    assert report.main([str(session_bag["directory"]), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert [c["cycle"] for c in summary["cycles"]] == [1, 2, 3]
    for cycle in summary["cycles"]:
        assert cycle["flexion_deg"] == pytest.approx(math.degrees(0.4), abs=0.5)
        assert cycle["extension_deg"] == pytest.approx(math.degrees(0.4), abs=0.5)   # magnitude
    # synthetic swing: |v_E| = 0.5 * A * omega, |a_E| = 0.5 * A * omega^2 at their peaks
    omega = math.pi
    assert summary["board_point"]["speed"]["peak"] == pytest.approx(0.5 * 0.4 * omega, rel=0.01)
    assert summary["board_point"]["acceleration"]["peak"] == pytest.approx(0.5 * 0.4 * omega ** 2, rel=0.01)
    assert summary["limits"]["speed"] == {"value": 0.8, "source": "safety_monitor max_board_point_speed"}
    stops = [e for e in summary["events"] if e["source"] == "safety" and e["level"] == "STOP"]
    assert len(stops) == 1 and stops[0]["time"] == pytest.approx(4.5, abs=0.01)
    assert "patient pressed STOP" in stops[0]["text"] and stops[0]["stop_category"] == 1
    assert any(e["text"] == "session started: head profile" for e in summary["events"])
    # tracking error is reference - measured = 0.05 * angle while torque was given (t < 4.5 s)
    assert summary["tracking"]["board_angle_error_deg"]["max"] == pytest.approx(
        math.degrees(0.05 * 0.4), rel=0.02)
    assert summary["tracking"]["samples"] == 900
    assert summary["energy"]["commanded"]["net"] > 0
    assert summary["problems"] == []
    for name in report.PLOTS + ("index.html", "summary.txt", "summary.json"):
        assert (out / name).stat().st_size > 1000 or name.endswith(".txt"), name
    page = (out / "index.html").read_text()
    assert page.count('src="data:image/png;base64,') == len(report.PLOTS)   # embedded: one file
    assert summary["outcome"]["line"] in page and summary["outcome"]["status"] == "stopped"
    assert summary["outcome"]["triggered_by"] == "the patient (hand switch)" and summary["outcome"]["cycle"] == 3


def _truncate(path, fraction):
    data = path.read_bytes()
    path.write_bytes(data[:int(len(data) * fraction)])


@pytest.mark.damaged_bags
def test_truncated_bag_reports_what_is_readable(make_session_bag, capsys):
    bag = make_session_bag("cut", seconds=6.0, chunk_size=16384)
    path = next(bag["directory"].glob("*.mcap"))
    _truncate(path, 0.6)
    assert report.main([str(bag["directory"])]) == 0
    captured = capsys.readouterr()
    assert "cut off" in captured.err and "cut off" in captured.out
    read = Bag(bag["directory"])
    messages = list(read.messages())
    recorded = sum(len(m) for m in bag["messages"].values())
    assert 0 < len(messages) < recorded
    assert any("kept the" in p for p in read.problems)


@pytest.mark.damaged_bags
def test_corrupted_chunk_is_skipped_with_a_clear_problem(make_session_bag):
    bag = make_session_bag("corrupt", seconds=6.0, chunk_size=16384)
    path = next(bag["directory"].glob("*.mcap"))
    from mcap.reader import make_reader

    with open(path, "rb") as stream:       # the middle chunk, by the file's own chunk index
        chunks = sorted(make_reader(stream).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    chunk = chunks[len(chunks) // 2]
    data = bytearray(path.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle:middle + 64] = bytes(64)   # zeros inside its compressed data
    path.write_bytes(bytes(data))
    read = Bag(bag["directory"])
    messages = list(read.messages())
    assert 0 < len(messages) < sum(len(m) for m in bag["messages"].values())
    assert any("damaged" in p for p in read.problems)
    # what follows the damage is kept (test_damaged_chunks.py checks it message by message)
    assert max(m.log_time for m in messages) >= bag["start_ns"] + 5.9e9   # the last of 6 s


@pytest.mark.damaged_bags
def test_missing_metadata_is_a_problem_but_the_files_are_read(session_bag):
    (session_bag["directory"] / "metadata.yaml").unlink()
    read = Bag(session_bag["directory"])
    assert len(list(read.messages())) == sum(len(m) for m in session_bag["messages"].values())
    assert any("no metadata.yaml" in p for p in read.problems)


@pytest.mark.damaged_bags
def test_garbage_metadata_is_a_problem(session_bag):
    (session_bag["directory"] / "metadata.yaml").write_text("rosbag2_bagfile_information: [1, 2\n")
    read = Bag(session_bag["directory"])
    assert list(read.messages()) and any("not readable YAML" in p for p in read.problems)


def test_wrong_profile_is_a_clear_error(tmp_path, capsys):
    path = tmp_path / "other.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="ros1", library="test")
        schema = writer.register_schema("std_msgs/String", "ros1msg", b"string data")
        channel = writer.register_channel("/chatter", "ros1", schema)
        writer.add_message(channel, log_time=1, data=b"\x02\0\0\0hi", publish_time=1)
        writer.finish()
    with pytest.raises(BagReadError, match="profile 'ros1'"):
        list(Bag(path).messages())
    assert report.main([str(path), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("swingboard-report: error:") and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("content", [b"", b"not an mcap file at all", b"\x89MCAP0\r\n"])
def test_not_an_mcap_file_is_a_clear_error(tmp_path, capsys, content):
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    assert report.main([str(path), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("swingboard-report: error: ") and "Traceback" not in err


def test_missing_bag_and_empty_directory_are_clear_errors(tmp_path, capsys):
    assert report.main([str(tmp_path / "nothing")]) == 2
    assert "no such file or directory" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert report.main([str(tmp_path / "empty")]) == 2
    assert "no .mcap file" in capsys.readouterr().err


def test_a_copy_of_one_file_is_reported_without_its_directory(session_bag, tmp_path, capsys):
    copy = tmp_path / "single.mcap"
    shutil.copy(next(session_bag["directory"].glob("*.mcap")), copy)
    assert report.main([str(copy), "--json", "--out", str(tmp_path / "single-report")]) == 0
    assert len(json.loads(capsys.readouterr().out)["cycles"]) == 3
