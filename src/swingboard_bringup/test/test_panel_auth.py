"""The panel verifies the SafetyStatus MAC (docs/safety.md, "Authenticated heartbeat"): with the
bed's key only an authentic status is shown as the bed's and keeps it connected; a forged one is
ignored and counted; without a key a status is shown as not verified, never as a plain OK.
Before: the panel showed whatever SafetyStatus arrived, a forged OK as OK.

The panel's ROS thread's handler with plain messages (no ROS graph)."""
import pathlib
from types import SimpleNamespace

from swingboard_bringup.bringup import panel_argv
from swingboard_bringup.panel import RosWorker
from swingboard_bringup.panel_model import PanelModel
from swingboard_common.safety_auth import KEY_FILE_NAME, sign_safety

KEY = bytes(range(32))
OK, STOP = 0, 2


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def status(sequence, level, key=None, sec=50):
    message = SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=sequence * 1000)),
                              sequence=sequence, level=level, stop_category=1 if level == STOP else 255,
                              latched=level == STOP, active_faults=[], auth="")
    sign_safety(key, message)
    return message


def worker(key):
    clock = Clock()
    ros = RosWorker(PanelModel(stale_after=0.5), clock=clock, safety_key=key)
    ros.model.start(clock.now)
    return ros, clock


def test_a_forged_ok_beside_a_latched_stop_is_ignored_and_counted():
    ros, clock = worker(KEY)
    ros._on_safety(status(1, STOP, KEY))                    # the monitor: STOP latched
    clock.now += 0.01
    ros._on_safety(status(2, OK))                           # another process: an unsigned OK
    ros._on_safety(status(3, OK, key=bytes(32)))            # ... or signed with another key
    picture = ros.snapshot()
    assert picture["connected"]
    assert picture["safety"]["level"] == "STOP" and picture["safety"]["verified"]
    assert picture["ignored"]["count"] == 2 and picture["ignored"]["claimed"] == "OK"
    assert "unauthenticated" in picture["ignored"]["text"]


def test_only_forged_statuses_do_not_make_the_bed_connected():
    ros, clock = worker(KEY)
    for sequence in range(1, 20):
        clock.now += 0.01
        ros._on_safety(status(sequence, OK))
    picture = ros.snapshot()
    assert not picture["connected"] and picture["safety"] is None
    assert "19 unauthenticated ignored" in picture["reason"], picture["reason"]


def test_a_replayed_status_is_ignored():
    ros, clock = worker(KEY)
    ros._on_safety(status(5, OK, KEY))
    ros._on_safety(status(6, STOP, KEY))
    ros._on_safety(status(5, OK, KEY))                      # the old OK sent again
    picture = ros.snapshot()
    assert picture["safety"]["level"] == "STOP" and picture["ignored"]["count"] == 1


def test_without_the_key_a_status_is_shown_as_not_verified():
    ros, clock = worker(None)
    ros._on_safety(status(1, OK))
    picture = ros.snapshot()
    assert picture["safety"]["level"] == "OK" and not picture["safety"]["verified"]
    assert "not verified" in picture["safety"]["auth"] and "--safety-key-file" in picture["safety"]["auth"]


def test_the_session_gives_its_panel_the_beds_key(tmp_path):
    argv = panel_argv(8080, tmp_path)
    key_option = argv.index("--safety-key-file")
    assert pathlib.Path(argv[key_option + 1]) == tmp_path / KEY_FILE_NAME


def test_the_page_marks_a_status_it_could_not_verify():
    from swingboard_bringup.panel import STATIC

    script = (STATIC / "panel.js").read_text()
    assert "f.verified" in script and "not verified" in script
    assert 'id="safety-auth"' in (STATIC / "panel.html").read_text()
