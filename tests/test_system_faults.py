"""End to end: every injected fault ends in zero torque, is reported, and the bag keeps it all.

Real node processes on real topics; faults are caused from outside the way they happen in the
field: a node process killed, the e-stop service, implausible setpoints on the topic, and CAN
faults injected into the emulated drive through the driver's fault-injection service. Bounds are
liveness bounds on the bed's clock (simulated time in lockstep: a host stall slows the bed, it
never trips a watchdog; a dead process is caught by the strict simulated-time watchdogs once the
lockstep's wall-clock stall limit lets time go on without it); the reaction figures are measured
by bench/bench_system.py and bench/bench_safety.py.
"""
import math
import signal
import time

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from swingboard_common import names
from swingboard_common.qos import CONTROL
from swingboard_msgs.msg import BoardState, SafetyStatus, TherapySetpoint
from swingboard_msgs.srv import Command, InjectFault

pytestmark = [pytest.mark.node, pytest.mark.slow]

ZERO_TORQUE_BOUND = 1.0      # s, liveness bound from the fault to zero torque for good
CATEGORY_1_BOUND = 3.0       # s, quick-stop ramp + disable (ramp bound is the drive's 0x6085)
CAN_FAULT_BOUND = 0.5        # s, the bed's heartbeat timeout (0.15 s) and RPDO deadline, with margin


def _run_until_moving(session, seconds=4.0):
    """Start the session and let it run until the board is well into its first cycle."""
    session.command(names.SESSION_START, "system test")
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        session.client.spin_for(0.2)
        status = session.latest.get("session")
        if status is not None and status.state_name in ("WARMUP", "RUNNING"):
            break
    session.spin_until_time(session.now() + seconds)
    assert session.latest["session"].state_name in ("WARMUP", "RUNNING"), session.latest["session"]


def _wait_holding(session, timeout_sec=30.0):
    """Wait until the drive is enabled and applies torque (the board held, no session needed)."""
    latest = []
    subscription = session.client.node.create_subscription(BoardState, names.BOARD_STATE, latest.append, CONTROL)
    deadline = time.monotonic() + timeout_sec
    try:
        while time.monotonic() < deadline:
            session.client.spin_for(0.1)
            if latest and latest[-1].drive_state == BoardState.DRIVE_OPERATION_ENABLED \
                    and latest[-1].commanded_torque != 0.0:
                return
        raise AssertionError(f"drive never held the board: {latest[-1] if latest else 'no board state'}")
    finally:
        session.client.node.destroy_subscription(subscription)


def _torque_off_time(bag, after):
    """Stamp (s) of the first BoardState after ``after`` from which the applied torque stays 0."""
    states = [(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m) for _, m in bag[names.BOARD_STATE]]
    states = [(t, m) for t, m in states if t >= after]
    assert states, "no board state after the fault"
    off = None
    for stamp, message in states:
        if message.commanded_torque != 0.0:
            off = None
        elif off is None:
            off = stamp
    assert off is not None, "torque never went to zero"
    return off


def _stops_after(bag, after):
    return [m for t, m in bag[names.SAFETY_STATUS]
            if m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 >= after and m.level == SafetyStatus.LEVEL_STOP]


_ERROR = ord(DiagnosticStatus.ERROR)


def _diagnostics_mention(bag, text):
    """A recorded /diagnostics status at ERROR level or above names ``text``."""
    def level(status):   # a byte field: int from mcap_ros2, bytes from rclpy
        return status.level if isinstance(status.level, int) else ord(status.level)
    return any(text in status.message or text in status.name
               for _, array in bag.get(names.DIAGNOSTICS, []) for status in array.status
               if level(status) >= _ERROR)


def _finish(session, read_bag):
    """Ordered shutdown; returns the bag. The recorder must have closed it cleanly."""
    codes = session.close()
    assert codes[names.RECORDER] == 0, codes
    return read_bag(session.run_dir)


def test_emergency_stop_mid_session_is_a_category_1_stop_recorded_in_the_bag(bed, read_bag):
    session = bed("--cycles", "3")
    _run_until_moving(session)
    t_fault = session.now()
    response = session.client.call(Command, names.EMERGENCY_STOP, Command.Request(reason="therapist test"))
    assert response.success
    session.spin_until_time(t_fault + CATEGORY_1_BOUND + 1.0)
    bag = _finish(session, read_bag)

    stops = _stops_after(bag, t_fault)
    assert stops and stops[0].stop_category == SafetyStatus.STOP_CATEGORY_1
    assert any(f.name == "emergency_stop" for f in stops[0].active_faults)
    off = _torque_off_time(bag, t_fault)
    assert off - t_fault < CATEGORY_1_BOUND
    # Controlled stop: the crank is at standstill once torque is off, and the drive disabled.
    final = [m for _, m in bag[names.BOARD_STATE]][-1]
    assert abs(final.crank_velocity) < 0.05
    assert final.drive_state != BoardState.DRIVE_OPERATION_ENABLED


@pytest.mark.parametrize("victim", [names.CONTROLLER, names.SAFETY_MONITOR])
def test_killing_a_node_process_ends_in_zero_torque(bed, read_bag, victim):
    session = bed("--cycles", "3")
    _run_until_moving(session)
    t_fault = session.now()
    session.processes.get(victim).process.send_signal(signal.SIGKILL)
    session.spin_until_time(t_fault + 2.0)
    bag = _finish(session, read_bag)

    off = _torque_off_time(bag, t_fault)
    assert off - t_fault < ZERO_TORQUE_BOUND
    after = [m for _, m in bag[names.BOARD_STATE]
             if m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 > off]
    if victim == names.CONTROLLER:
        # The monitor sees the dead input and stops (Category 0), in the bag and on /diagnostics.
        stops = _stops_after(bag, t_fault)
        assert any(f.name == "torque_command_watchdog" for s in stops for f in s.active_faults)
        assert _diagnostics_mention(bag, "torque_command_watchdog")
    else:
        # No heartbeat: the driver withholds torque on its own and says why.
        assert after and all(m.inhibit_flags & BoardState.INHIBIT_SAFETY_NOT_OK for m in after[-100:])


def test_nan_setpoints_stop_the_bed(bed, read_bag):
    session = bed("--cycles", "3")
    _run_until_moving(session)
    publisher = session.client.node.create_publisher(TherapySetpoint, names.SETPOINT, CONTROL)
    t_fault = session.now()
    for _ in range(50):
        bad = TherapySetpoint(crank_angle=math.nan, crank_velocity=math.nan, crank_acceleration=math.nan,
                              board_angle=math.nan, profile="head")
        bad.header.stamp.sec, bad.header.stamp.nanosec = divmod(round(session.now() * 1e9), 1_000_000_000)
        publisher.publish(bad)
        session.client.spin_for(0.005)
    session.spin_until_time(session.now() + 2.0)
    bag = _finish(session, read_bag)

    stops = _stops_after(bag, t_fault)
    assert any(f.name == "setpoint_not_finite" for s in stops for f in s.active_faults), \
        [f.name for s in stops for f in s.active_faults]
    assert stops[0].stop_category == SafetyStatus.STOP_CATEGORY_0
    assert _torque_off_time(bag, t_fault) - t_fault < ZERO_TORQUE_BOUND
    torques = [m.torque for _, m in bag[names.TORQUE_COMMAND]]
    assert all(math.isfinite(torque) for torque in torques)   # NaN never reached a command


@pytest.mark.parametrize("command, fault", [
    (InjectFault.Request(fault=InjectFault.Request.FAULT_STOP_HEARTBEAT), BoardState.FAULT_DRIVE_HEARTBEAT_LOST),
    (InjectFault.Request(fault=InjectFault.Request.FAULT_EMCY, emcy_code=0x8611),   # following error
     BoardState.FAULT_EMCY),
    (InjectFault.Request(fault=InjectFault.Request.FAULT_DROP_FRAMES, frames=InjectFault.Request.FRAMES_TPDO),
     BoardState.FAULT_STALE_FEEDBACK),
], ids=["stop_heartbeat", "emcy", "drop_tpdo"])
def test_can_faults_end_in_zero_torque_and_are_latched_and_reported(bed, read_bag, command, fault):
    session = bed("--cycles", "3", "--backend", "sim_can", "--set", "driver:fault_injection:=true")
    _wait_holding(session)      # the drive enabled and carrying the board: torque is being given
    t_fault = session.now()
    response = session.client.call(InjectFault, f"/{names.DRIVER}/inject_fault", command)
    assert response.success, response.message
    session.spin_until_time(t_fault + 2.5)
    bag = _finish(session, read_bag)

    assert _torque_off_time(bag, t_fault) - t_fault < CAN_FAULT_BOUND
    after = [m for _, m in bag[names.BOARD_STATE] if m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 > t_fault]
    latched = [m for m in after if m.fault_flags & fault]
    assert latched and all(m.fault_flags & fault for m in after[after.index(latched[0]):])
    # The monitor turns the driver's fault into a Category 0 stop, on /diagnostics too.
    stops = _stops_after(bag, t_fault)
    assert any(s.stop_category == SafetyStatus.STOP_CATEGORY_0 and
               any(f.name == "driver_fault_flags" for f in s.active_faults) for s in stops)
    assert _diagnostics_mention(bag, "driver")
