"""End to end, in lockstep on simulated time: a safety monitor that does not run is a fault.

The whole bed as real node processes (sim_can, simulated time). The monitor's process is stopped
(SIGSTOP) for 4 s of wall-clock time mid-session: the driver's lockstep goes on without its
answers after its wall-clock stall limit, so simulated time passes with nobody watching. The
driver withholds torque on its own (the heartbeat goes stale), and when the monitor runs again
it reports the gap as the latched Category 0 fault 901 ``monitor_not_run`` (before: it only
logged "monitor did not run" and, its inputs being fresh, went back to OK).
"""
import signal
import time

import pytest
from swingboard_common import names
from swingboard_msgs.msg import BoardState, SafetyStatus

pytestmark = [pytest.mark.node, pytest.mark.slow]


def _stamp(message) -> float:
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


def test_a_stopped_monitor_is_fault_901_once_it_runs_again(bed, read_bag):
    session = bed("--cycles", "3")
    session.command(names.SESSION_START, "system test")
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        session.client.spin_for(0.2)
        status = session.latest.get("session")
        if status is not None and status.state_name in ("WARMUP", "RUNNING"):
            break
    session.spin_until_time(session.now() + 3.0)
    monitor = session.processes.get(names.SAFETY_MONITOR).process
    t_fault = session.now()
    monitor.send_signal(signal.SIGSTOP)
    try:
        stop_until = time.monotonic() + 4.0
        while time.monotonic() < stop_until:
            session.client.spin_for(0.05)
    finally:
        monitor.send_signal(signal.SIGCONT)
    t_resumed = session.now()
    session.spin_until_time(t_resumed + 1.0)
    codes = session.close()
    assert codes[names.RECORDER] == 0, codes
    bag = read_bag(session.run_dir)

    assert t_resumed > t_fault, "simulated time went on without the monitor"
    stops = [m for _, m in bag[names.SAFETY_STATUS] if _stamp(m) >= t_fault and m.level == SafetyStatus.LEVEL_STOP]
    stalled = [m for m in stops if 901 in {f.code for f in m.active_faults}]
    assert stalled, sorted({f.name for m in stops for f in m.active_faults})
    first = stalled[0]
    assert first.stop_category == SafetyStatus.STOP_CATEGORY_0 and first.latched
    assert "did not run for" in next(f.text for f in first.active_faults if f.code == 901)
    # Meanwhile the driver gave no torque: its heartbeat check saw the monitor silent.
    during = [m for _, m in bag[names.BOARD_STATE] if t_fault + 0.2 <= _stamp(m) <= t_resumed]
    assert during and all(m.commanded_torque == 0.0 and m.inhibit_flags & BoardState.INHIBIT_SAFETY_NOT_OK
                          for m in during)
    # ... and none after it either: the STOP is latched until a reset.
    after = [m for _, m in bag[names.BOARD_STATE] if _stamp(m) > _stamp(first)]
    assert after and all(m.commanded_torque == 0.0 for m in after)
