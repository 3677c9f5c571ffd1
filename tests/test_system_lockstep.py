"""The simulated bed on simulated time, in lockstep: the same session twice is the same session.

Every node runs on the driver's /clock; a step advances only when its answers arrived, so the
outcome does not depend on the host's scheduler. Sessions run as fast as the host allows
(``--realtime-factor 0``) and start by themselves at a fixed simulated time (``--start-at``).
"""
import math
import re

import pytest
from swingboard_common import names
from swingboard_msgs.msg import BoardState, SafetyStatus

pytestmark = [pytest.mark.node, pytest.mark.slow]

SHORT = ["--cycles", "1", "--start-at", "0.5", "--realtime-factor", "0",
         "--set", "trajectory_generator:flexion_deg:=6.0", "--set", "trajectory_generator:extension_deg:=6.0",
         "--set", "trajectory_generator:board_speed_deg_s:=8.0"]

FIELDS = ("crank_angle", "crank_velocity", "crank_acceleration", "rocker_angle", "rocker_velocity", "board_angle",
          "measured_torque", "commanded_torque", "drive_state", "fault_flags", "inhibit_flags", "last_emcy_code")


def board_record(message) -> tuple:
    """Everything a BoardState says, exactly (float64 equality), with its simulated stamp in ns."""
    stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
    points = [getattr(getattr(message, name), axis) for name in
              ("board_point_position", "board_point_velocity", "board_point_acceleration") for axis in "xy"]
    return (stamp, *(getattr(message, name) for name in FIELDS), *points)


def run_short_session(bed, read_bag, *extra):
    session = bed(*SHORT, *extra)
    outcome = session.run_session(timeout_sec=240.0)
    codes = session.close()
    assert outcome == "completed"
    assert all(code == 0 for code in codes.values()), codes
    bag = read_bag(session.run_dir, topics=[names.BOARD_STATE, names.SESSION_STATUS])
    return [board_record(m) for _, m in bag[names.BOARD_STATE]], [m for _, m in bag[names.SESSION_STATUS]]


def test_the_same_session_run_twice_gives_the_same_board_states(bed, read_bag):
    first, statuses = run_short_session(bed, read_bag)
    second, _ = run_short_session(bed, read_bag)

    # Each run ends when the bring-up shuts it down (wall clock: the driver's deactivation, a quick
    # stop, lands on some step, and the driver, ended first, on another): compare what both
    # recorded up to the first shutdown, which covers the whole session (it ended back at rest,
    # IDLE, before).
    ended = min(s.header.stamp.sec * 1_000_000_000 + s.header.stamp.nanosec for s in statuses
                if s.state_name == "IDLE" and s.cycle == 1)
    cut = min(next((r[0] for r in run if r[0] > ended and r[9] != BoardState.DRIVE_OPERATION_ENABLED),
                   run[-1][0] + 1) for run in (first, second))
    assert cut > ended
    compared = [r for r in first if r[0] < cut]
    step = compared[1][0] - compared[0][0]
    assert compared[0][0] == 0                                                  # from simulated t = 0 ...
    assert all(b[0] - a[0] == step for a, b in zip(compared, compared[1:]))     # ... every step, none lost
    assert compared == [r for r in second if r[0] < cut]
    assert max(abs(math.degrees(r[6])) for r in compared) > 5.5   # the board did swing its range



def test_a_lockstep_session_records_every_board_state_and_no_stop_to_the_end(bed, read_bag, session_safety_levels):
    # As fast as the host allows: a step that went on without the participants' answers (the
    # driver's executor blocked in deactivate's quick stop) outran the controller and the monitor
    # latched its 0.1 s torque-command watchdog (402) after IDLE, and the steps ran faster than
    # the recorder took the board states (writer history 100).
    session = bed(*SHORT)
    outcome = session.run_session(timeout_sec=240.0)
    codes = session.close()
    assert outcome == "completed"
    assert all(code == 0 for code in codes.values()), codes
    bag = read_bag(session.run_dir, topics=[names.BOARD_STATE, names.SAFETY_STATUS, names.SESSION_STATUS])

    # The whole record, the ordered shutdown included: no STOP once the monitor was armed.
    assert [m.state_name for _, m in bag[names.SESSION_STATUS]][-1] == "IDLE"
    stops = [(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, [f.code for f in m.active_faults])
             for _, m in bag[names.SAFETY_STATUS] if m.level == SafetyStatus.LEVEL_STOP]
    assert SafetyStatus.LEVEL_STOP not in session_safety_levels(bag), stops

    # Every board state the driver stamped is in the bag: one per step from t = 0, none lost.
    log = (session.run_dir / "logs" / f"{names.DRIVER}.log").read_text(errors="replace")
    published = re.search(r"lockstep ended at simulated t = [0-9.]+ s: (\d+) board states published", log)
    assert published, log[-2000:]
    stamps = [board_record(m)[0] for _, m in bag[names.BOARD_STATE]]
    step = stamps[1] - stamps[0]
    gaps = [(a, b) for a, b in zip(stamps, stamps[1:]) if b - a != step]
    assert stamps[0] == 0 and not gaps, gaps[:10]
    assert len(stamps) == int(published.group(1)), (len(stamps), published.group(0))
