"""The simulated bed on simulated time, in lockstep: the same session twice is the same session.

Every node runs on the driver's /clock; a step advances only when its answers arrived, so the
outcome does not depend on the host's scheduler. Sessions run as fast as the host allows
(``--realtime-factor 0``) and start by themselves at a fixed simulated time (``--start-at``).
"""
import math

import pytest
from swingboard_common import names
from swingboard_msgs.msg import BoardState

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
    # stop, lands on some step; while the driver's executor serves it, the steps may wait out the
    # stall limit and then run without answers, faster than the recorder takes them): compare what
    # both recorded up to the first shutdown, which covers the whole session (it ended back at
    # rest, IDLE, before).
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

