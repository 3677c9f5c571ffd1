"""End to end: therapy parameters changed mid-session through the standard SetParameters service."""
import math
import time

import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from swingboard_common import names

pytestmark = [pytest.mark.node, pytest.mark.slow]


def _set(session, name, value):
    parameter = Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))
    response = session.client.call(SetParameters, f"/{names.TRAJECTORY_GENERATOR}/set_parameters",
                                   SetParameters.Request(parameters=[parameter]))
    return response.results[0]


def _wait_cycle(session, cycle, timeout_sec=60.0):
    deadline = time.monotonic() + timeout_sec
    while time.monotonic() < deadline:
        session.client.spin_for(0.1)
        status = session.latest.get("session")
        if status is not None and status.cycle >= cycle:
            return
    raise AssertionError(f"cycle {cycle} not reached: {session.latest.get('session')}")


def test_speed_change_applies_smoothly_and_an_invalid_range_changes_nothing(bed, read_bag):
    session = bed("--cycles", "3", "--set", "trajectory_generator:warmup_start_fraction:=1.0")
    session.command(names.SESSION_START, "system test")
    _wait_cycle(session, 1)

    refused = _set(session, "flexion_deg", 60.0)      # beyond the mechanism's reach (+-25.9 deg)
    assert not refused.successful and "flexion" in refused.reason
    accepted = _set(session, "board_speed_deg_s", 8.0)
    assert accepted.successful, accepted.reason
    t_change = session.now()

    outcome = session.follow_session(timeout_sec=120.0)
    codes = session.close()
    assert outcome == "completed" and all(code == 0 for code in codes.values()), (outcome, codes)

    bag = read_bag(session.run_dir)
    setpoints = [(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m) for _, m in bag[names.SETPOINT]]
    # The refused range never reached the motion: the reference stayed inside the 10 deg range.
    assert max(math.degrees(m.board_angle) for _, m in setpoints) < 10.5
    # Faster from the next cycle on: peak board speed of cycle 3 above cycle 1's.
    peak = {cycle: max(abs(m.board_velocity) for _, m in setpoints if m.cycle_index == cycle) for cycle in (1, 3)}
    assert peak[3] > 1.2 * peak[1], peak       # 8 vs 6 deg/s
    # Smooth: between consecutive references the angle moves no more than their speed allows
    # (however long the gap between two ticks was): no jump at the change.
    jumps = [abs(b.board_angle - a.board_angle) - 1.5 * max(abs(a.board_velocity), abs(b.board_velocity)) * (tb - ta)
             for (ta, a), (tb, b) in zip(setpoints, setpoints[1:]) if tb > t_change]
    assert max(jumps) < math.radians(0.05), math.degrees(max(jumps))
    # The parameter event of the accepted change is in the bag.
    changed = [p.name for _, e in bag.get(names.PARAMETER_EVENTS, []) if e.node.endswith(names.TRAJECTORY_GENERATOR)
               for p in e.changed_parameters]
    assert "board_speed_deg_s" in changed
