"""Fixtures of the recorder tests: a synthetic session bag written with the real bag writer.

The messages are real swingboard_msgs serialized by rclpy (CDR), so readers see exactly what the
recorder stores; the motion is a plain sine swing (test data, not a physics model).
"""
from __future__ import annotations

import json
import math
from types import SimpleNamespace

import pytest

SESSION_RATE = 200.0   # Hz of the synthetic control topics (fast enough to see cycles, small bag)


def write_session_bag(directory, seconds=6.0, cycle_period=2.0, amplitude=0.4, stop_at=4.5,
                      rate=SESSION_RATE, max_file_duration=0.0, chunk_size=1 << 20):
    """Write a bag of ``seconds`` of swinging with a safety STOP at ``stop_at``; returns what was written.

    Returns
    -------
    dict
        ``{"messages": {topic: [msg, ...]}, "start_ns": int, "directory": path}``.
    """
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    from swingboard_msgs.msg import (BoardState, ControllerState, Fault, SafetyStatus, SessionStatus,
                                     TherapySetpoint, TorqueCommand)
    from swingboard_recorder.bag_writer import BagWriter
    from swingboard_recorder.rosbag2_format import qos_record

    writer = BagWriter(directory, directory.name, max_file_duration=max_file_duration, chunk_size=chunk_size,
                       custom_data={"swingboard.session_id": directory.name})
    writer.add_metadata("swingboard/session", {"session_id": directory.name, "started": "test"})
    writer.add_metadata("swingboard/parameters/safety_monitor",
                        {"max_board_point_speed": "0.8", "max_board_point_acceleration": "3.0",
                         "max_board_point_jerk": "60.0"})
    qos = [qos_record(SimpleNamespace(history="unknown", depth=0, reliability="reliable",
                                      durability="volatile", deadline=0, lifespan=0,
                                      liveliness="automatic", liveliness_lease_duration=0,
                                      avoid_ros_namespace_conventions=False))]
    topics = {"/swingboard/board_state": BoardState, "/swingboard/setpoint": TherapySetpoint,
              "/swingboard/torque_command": TorqueCommand,
              "/swingboard/controller_state": ControllerState,
              "/swingboard/safety_status": SafetyStatus, "/swingboard/session_status": SessionStatus,
              "/swingboard/events": String}
    for topic, msg_type in topics.items():
        writer.add_topic(topic, f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}", qos)
    written = {topic: [] for topic in topics}
    start_ns = 1_700_000_000_000_000_000
    omega = 2 * math.pi / cycle_period

    def put(topic, msg, t):
        log_time = start_ns + int(round(t * 1e9))
        writer.write(topic, serialize_message(msg), log_time)
        written[topic].append(msg)

    put("/swingboard/events", String(data="session started: head profile"), 0.0)
    steps = int(seconds * rate)
    for i in range(steps):
        t = i / rate
        stopped = t >= stop_at
        stamp_sec, stamp_nsec = divmod(start_ns + int(round(t * 1e9)), 1_000_000_000)
        angle = amplitude * math.sin(omega * t)
        rate_of_angle = amplitude * omega * math.cos(omega * t)
        reference = 1.05 * angle
        board = BoardState(board_angle=angle, crank_angle=2 * angle, crank_velocity=2 * rate_of_angle,
                           measured_torque=1.5 * math.cos(omega * t),
                           commanded_torque=0.0 if stopped else 1.6 * math.cos(omega * t),
                           drive_state=4)
        board.header.stamp.sec, board.header.stamp.nanosec = stamp_sec, stamp_nsec
        board.board_point_velocity.x = 0.5 * rate_of_angle
        board.board_point_acceleration.y = -0.5 * amplitude * omega ** 2 * math.sin(omega * t)
        put("/swingboard/board_state", board, t)
        cycle = int(t // cycle_period) + 1
        put("/swingboard/setpoint", TherapySetpoint(board_angle=reference, crank_angle=2 * reference,
                                                    cycle_index=cycle, profile="head", phase=2), t)
        put("/swingboard/torque_command", TorqueCommand(torque=board.commanded_torque,
                                                        feedforward_torque=1.2 * math.cos(omega * t),
                                                        feedback_torque=0.4 * math.cos(omega * t),
                                                        source="controller/ff_pid"), t)
        put("/swingboard/controller_state", ControllerState(
            mode="ff_pid", board_angle_error=reference - angle, crank_angle_error=2 * (reference - angle),
            inertial_torque=0.3 * math.cos(omega * t), gravity_torque=0.9 * math.sin(omega * t),
            zero_torque_reason="safety STOP" if stopped else ""), t)
        if i % int(rate / 50) == 0:
            status = SafetyStatus(level=2 if stopped else 0, stop_category=1 if stopped else 255,
                                  latched=stopped, sequence=i)
            if stopped:
                status.active_faults = [Fault(code=7, name="hand_switch", text="patient pressed STOP",
                                              level=2, stop_category=1)]
            put("/swingboard/safety_status", status, t)
        if i % int(rate / 10) == 0:
            put("/swingboard/session_status", SessionStatus(
                state=6 if stopped else 2, state_name="FAULTED" if stopped else "RUNNING",
                cycle=cycle, last_event="safety stop" if stopped else ""), t)
    writer.close()
    return {"messages": written, "start_ns": start_ns, "directory": directory}


@pytest.fixture
def session_bag(tmp_path):
    """A synthetic 6 s session bag directory (3 cycles, a hand-switch STOP at 4.5 s)."""
    return write_session_bag(tmp_path / "session-test")


@pytest.fixture
def make_session_bag(tmp_path):
    """``make_session_bag(name, **options)``: :func:`write_session_bag` into ``tmp_path/name``."""
    return lambda name, **options: write_session_bag(tmp_path / name, **options)


def _same_message(decoded, original, path="msg"):
    """Every field of the mcap_ros2-decoded ``decoded`` equals the rclpy message ``original``."""
    fields = getattr(original, "get_fields_and_field_types", None)
    if fields is None:
        if isinstance(original, (list, tuple)) or hasattr(original, "tolist"):
            original = list(original)
            assert len(list(decoded)) == len(original), path
            for i, (d, o) in enumerate(zip(decoded, original)):
                _same_message(d, o, f"{path}[{i}]")
        else:
            assert decoded == original, path
        return
    for name in fields():
        _same_message(getattr(decoded, name), getattr(original, name), f"{path}.{name}")


@pytest.fixture
def assert_same_message():
    """``assert_same_message(decoded, original, path)``: field-by-field equality, see _same_message."""
    return _same_message


# --------------------------------------------------------------------------------------------
# A therapy session as the bed records it: rest, warm-up, cycles with holds, the end of the
# session (completed, an e-stop or a drive fault), with the nodes' events, diagnostics and
# parameters. Real swingboard_msgs through the project's bag writer; the motion is a smooth
# point-to-point profile (test data, not a physics model).

THERAPY_RATE = 100.0     # Hz of the control topics
STOP_TEXTS = {
    "estop": dict(code=501, name="emergency_stop", text="emergency stop requested: therapist pressed STOP",
                  stop_category=1),
    "fault": dict(code=300, name="driver_fault_flags", text="driver faults: drive heartbeat lost",
                  stop_category=0),
    "hand_switch": dict(code=500, name="hand_switch", text="hand switch pressed", stop_category=1),
}


def _smooth(a, b, s):
    """From a to b as s goes 0..1 (cosine blend)."""
    return a + (b - a) * 0.5 * (1 - math.cos(math.pi * min(max(s, 0.0), 1.0)))


def therapy_plan(cycles, flexion_deg, extension_deg, speed_deg_s, hold_flexion, hold_extension,
                 warmup_fraction):
    """Segments ``(t0, t1, phase, cycle, angle0, angle1)`` in s / rad from the session start."""
    segments, t, angle = [(0.0, 0.5, 1, 0, 0.0, 0.0)], 0.5, 0.0
    for cycle in range(1, cycles + 1):
        fraction = warmup_fraction if cycle == 1 else 1.0
        flexion, extension = math.radians(flexion_deg * fraction), -math.radians(extension_deg * fraction)
        for target, phase, hold in ((flexion, 2, hold_flexion), (extension, 4, hold_extension)):
            duration = abs(math.degrees(target - angle)) / speed_deg_s
            segments.append((t, t + duration, phase, cycle, angle, target))
            t, angle = t + duration, target
            if hold > 0:
                segments.append((t, t + hold, phase + 1, cycle, angle, angle))
                t += hold
    duration = abs(math.degrees(angle)) / speed_deg_s
    segments.append((t, t + duration, 6, cycles, angle, 0.0))
    return segments


def write_therapy_bag(directory, *, cycles=3, stop=None, stop_at=None, course_id="course-7",
                      flexion_deg=12.0, extension_deg=14.0, speed_deg_s=8.0, hold_flexion=0.5,
                      hold_extension=0.4, warmup_fraction=0.8, repeated_warnings=25, reversal_at=None,
                      start_ns=1_765_000_000_000_000_000, pre=1.0, post=1.5, rate=THERAPY_RATE):
    """Write one session bag; returns ``{"messages": {topic: [(t, msg)]}, "plan": [...], ...}``.

    ``stop`` is None (the session completes), ``"estop"``, ``"fault"`` or ``"hand_switch"`` at
    ``stop_at`` s after the session start; times in the returned messages are from the session
    start (the bag's first message is ``pre`` s before it).
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    from swingboard_msgs.msg import (BoardState, ControllerState, Fault, LoadEstimate, SafetyStatus,
                                     SessionStatus, TherapySetpoint, TorqueCommand)
    from swingboard_recorder.bag_writer import BagWriter
    from swingboard_recorder.rosbag2_format import qos_record

    topics = {"/swingboard/board_state": BoardState, "/swingboard/setpoint": TherapySetpoint,
              "/swingboard/torque_command": TorqueCommand, "/swingboard/controller_state": ControllerState,
              "/swingboard/safety_status": SafetyStatus, "/swingboard/session_status": SessionStatus,
              "/swingboard/events": String, "/swingboard/load_estimate": LoadEstimate,
              "/diagnostics": DiagnosticArray}
    writer = BagWriter(directory, directory.name, custom_data={"swingboard.session_id": directory.name})
    writer.add_metadata("swingboard/session", {"session_id": directory.name, "started": "2025-12-06T05:46:40Z"})
    generator = {"profile": "head", "flexion_deg": flexion_deg, "extension_deg": extension_deg, "rest_deg": 0.0,
                 "speed_mode": "board_speed", "board_speed_deg_s": speed_deg_s, "hold_flexion": hold_flexion,
                 "hold_extension": hold_extension, "cycles": cycles, "session_duration": 0.0,
                 "warmup_start_fraction": warmup_fraction, "control_rate": 1000.0}
    if course_id is not None:
        generator["course_id"] = course_id
    writer.add_metadata("swingboard/parameters/trajectory_generator",
                        {k: json.dumps(v) for k, v in generator.items()})
    writer.add_metadata("swingboard/parameters/safety_monitor",
                        {"max_board_speed": "1.0", "max_board_acceleration": "4.903325",
                         "max_interaction_torque": "15.0"})
    qos = [qos_record(SimpleNamespace(history="unknown", depth=0, reliability="reliable",
                                      durability="volatile", deadline=0, lifespan=0,
                                      liveliness="automatic", liveliness_lease_duration=0,
                                      avoid_ros_namespace_conventions=False))]
    for topic, msg_type in topics.items():
        writer.add_topic(topic, f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}", qos)
    written = {topic: [] for topic in topics}
    origin_ns = start_ns + int(round(pre * 1e9))     # the session start

    def put(topic, msg, t):
        writer.write(topic, serialize_message(msg), origin_ns + int(round(t * 1e9)))
        written[topic].append((t, msg))

    def event(text, t):
        put("/swingboard/events", String(data=text), t)

    plan = therapy_plan(cycles, flexion_deg, extension_deg, speed_deg_s, hold_flexion, hold_extension,
                        warmup_fraction)
    session_end = plan[-1][1]
    stop_fault = None
    if stop is not None:
        stop_fault = Fault(level=2, **STOP_TEXTS[stop])
    end = (stop_at if stop is not None else session_end) + post
    warning_times = sorted({round(0.3 + i * (session_end - 0.6) / max(repeated_warnings, 1), 2)
                            for i in range(repeated_warnings)})
    frozen_angle = None
    last_status, previous_ref = None, 0.0
    steps = int(round((end + pre) * rate))
    for i in range(steps + 1):
        t = -pre + i / rate
        stopped = stop is not None and t >= stop_at
        segment = next((s for s in plan if s[0] <= t < s[1]), None)
        if stopped and frozen_angle is None:
            frozen_angle = 0.97 * previous_ref          # the generator freezes at the measured angle
        if t < 0:
            phase, cycle, ref, state = 0, 0, 0.0, 0
        elif stopped:
            phase, cycle, ref, state = 9, last_cycle, frozen_angle, 6
        elif segment is None:
            phase, cycle, ref, state = 0, cycles, 0.0, 0
        else:
            t0, t1, phase, cycle, a0, a1 = segment
            ref = _smooth(a0, a1, (t - t0) / (t1 - t0))
            state = 1 if cycle <= 1 else 2
            if phase == 6:
                state = 5
        if not stopped:
            last_cycle = cycle
            measured = 0.97 * ref
        else:
            measured = frozen_angle
        previous_ref = ref
        velocity = (ref - (written["/swingboard/setpoint"][-1][1].board_angle
                           if written["/swingboard/setpoint"] else 0.0)) * rate
        stamp_sec, stamp_nsec = divmod(origin_ns + int(round(t * 1e9)), 1_000_000_000)
        board = BoardState(board_angle=measured, crank_angle=2 * measured, crank_velocity=2 * velocity,
                           measured_torque=0.5 * math.sin(3 * t), commanded_torque=0.0 if stopped else 0.6 * math.sin(3 * t),
                           drive_state=7 if (stopped and stop == "fault") else 4)
        board.header.stamp.sec, board.header.stamp.nanosec = stamp_sec, stamp_nsec
        board.board_point_velocity.x = 0.3 * velocity
        board.board_point_acceleration.y = 0.2 * math.sin(2 * t)
        put("/swingboard/board_state", board, t)
        put("/swingboard/setpoint", TherapySetpoint(board_angle=ref, crank_angle=2 * ref, board_velocity=velocity,
                                                    cycle_index=cycle, profile="head", phase=phase), t)
        put("/swingboard/torque_command", TorqueCommand(torque=board.commanded_torque, feedforward_torque=0.5,
                                                        feedback_torque=0.1, torque_off=stopped,
                                                        source="controller/ff_pid"), t)
        interaction = 2.0 * math.sin(2 * t) * (1.5 if cycle == 2 else 1.0)
        put("/swingboard/controller_state", ControllerState(
            mode="ff_pid", board_angle_error=ref - measured, crank_angle_error=2 * (ref - measured),
            gravity_torque=0.4, interaction_torque=interaction,
            zero_torque_reason="safety STOP" if stopped or t < 0 else ""), t)
        if i % int(rate / 50) == 0:                           # safety status at 50 Hz
            if t < -pre + 0.2:
                status = SafetyStatus(level=2, stop_category=0, latched=False, sequence=i, active_faults=[
                    Fault(code=400, name="board_state_watchdog", text="board state not yet received",
                          level=2, stop_category=0)])
            elif stopped:
                status = SafetyStatus(level=2, stop_category=stop_fault.stop_category, latched=True,
                                      sequence=i, active_faults=[stop_fault])
            else:
                status = SafetyStatus(level=0, stop_category=255, latched=False, sequence=i)
            put("/swingboard/safety_status", status, t)
        if i % int(rate / 10) == 0:                           # session status and load at 10 Hz
            names_ = ("IDLE", "WARMUP", "RUNNING", "PAUSING", "PAUSED", "RETURNING", "FAULTED")
            last_event = last_status or ""
            put("/swingboard/session_status", SessionStatus(
                state=state, state_name=names_[state], profile="head", crank_mode="oscillating",
                cycle=cycle, cycles_total=cycles, elapsed=max(t, 0.0), remaining=-1.0,
                range_flexion=math.radians(flexion_deg), range_extension=-math.radians(extension_deg),
                last_event=last_event), t)
            put("/swingboard/load_estimate", LoadEstimate(enabled=True, excited=t > 2.0, mass=4.2 + 0.1 * (t < 2.0),
                                                          mass_stddev=0.3 / (1 + max(t, 0.0)), com_distance=0.12,
                                                          com_distance_stddev=0.01, residual_rms=0.05), t)
        if i % int(rate) == 0:                                # diagnostics at 1 Hz
            late = int(max(t, 0) * 3)
            array = DiagnosticArray(status=[
                DiagnosticStatus(name="trajectory_generator: setpoint timing", hardware_id="swingboard",
                                 level=bytes([1 if 2.0 < t < 3.5 else 0]), message="998 Hz of 1000 Hz",
                                 values=[KeyValue(key="achieved_rate", value="998.0"),
                                         KeyValue(key="late_ticks", value=str(late)),
                                         KeyValue(key="longest_gap_s", value=f"{0.002 + 0.001 * (i % 3):.4f}")]),
                DiagnosticStatus(name="controller: control", hardware_id="swingboard", level=bytes([0]),
                                 message="torque on", values=[KeyValue(key="cycles", value=str(i))]),
                DiagnosticStatus(name="safety_monitor: board_speed", hardware_id="swingboard", level=bytes([0]),
                                 message="ok")])
            put("/diagnostics", array, t)
        # events at their times (once)
        for when, text in list(pending_events(t, i, rate, pre, cycles, plan, stop, stop_at, stop_fault,
                                              warning_times, reversal_at)):
            event(text, when)
            if text.startswith("trajectory_generator: "):
                last_status = text.partition(": ")[2]
    writer.close()
    return {"messages": written, "plan": plan, "start_ns": start_ns, "origin_ns": origin_ns,
            "directory": directory, "session_end": session_end}


def pending_events(t, i, rate, pre, cycles, plan, stop, stop_at, stop_fault, warning_times, reversal_at):
    """The events due at sample ``i`` (time ``t``): those whose time rounds to it."""
    def due(when):
        return when is not None and int(round((when + pre) * rate)) == i

    if due(-pre + 0.25):
        yield t, "safety_monitor: armed: every input received, every STOP latches from now on"
    if due(0.0):
        yield t, ("trajectory_generator: session started (head, oscillating target range +12.0/-14.0 deg, "
                  "warm-up from +9.6/-11.2 deg): swingboard-session: test")
    for when in warning_times:
        if due(when) and (stop is None or when < stop_at):
            yield t, (f"safety_monitor: monitor did not run for {0.021 + 0.003 * (int(when * 10) % 20):.3f} s: "
                      "not counted against the input watchdogs")
    if due(reversal_at) and (stop is None or reversal_at < stop_at):
        yield t, "controller: interaction torque 16.2 N*m above 15 N*m for 0.2 s; requesting load reversal"
        yield t, "trajectory_generator: load reversal: interaction torque 16.2 N*m above 15 N*m for 0.2 s"
        yield t, ("trajectory_generator: load reversal: back to the extension end, then range +6.0/-7.0 deg "
                  "for 3 cycles, then widening")
    if stop is None:
        if due(plan[-1][0]):                       # the return to rest begins
            yield t, f"trajectory_generator: {cycles} cycles done: returning to rest"
        if due(plan[-1][1]):
            yield t, f"trajectory_generator: at rest, session over ({cycles} cycles done)"
    elif due(stop_at):
        if stop == "fault":
            yield t, "driver: drive heartbeat lost (no heartbeat within 0.100 s)"
        yield t, f"safety_monitor: STOP latched: {stop_fault.code} {stop_fault.name}: {stop_fault.text}"
        yield t, f"safety_monitor: safety STOP (category {stop_fault.stop_category})"
        yield t, (f"trajectory_generator: FAULTED (safety STOP: {stop_fault.text}): reference frozen at the "
                  "measured crank angle 0.1234 rad")


@pytest.fixture
def therapy_bag(tmp_path):
    """``therapy_bag(name, **options)``: :func:`write_therapy_bag` into ``tmp_path/name``."""
    return lambda name, **options: write_therapy_bag(tmp_path / name, **options)
