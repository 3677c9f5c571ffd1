"""The master's CSP/CSV mapping and interpolation against a scripted link (exact cycles, no
threads), and the master + emulated drive in CSP on the plant backend and over sim_can."""
import math

import pytest

from swingboard_driver.backends import BackendOptions, dynamics_plant_factory, open_stack
from swingboard_driver.can_link import LinkSettings
from swingboard_driver.cia402 import (MODE_CYCLIC_SYNCHRONOUS_POSITION as CSP,
                                      MODE_CYCLIC_SYNCHRONOUS_TORQUE as CST,
                                      MODE_CYCLIC_SYNCHRONOUS_VELOCITY as CSV, DriveState)
from swingboard_driver.faults import Fault
from swingboard_driver.master import INHIBIT_COMMAND_STALE, CycleInput, DriveMaster, Supervision
from swingboard_driver.units import wrap_int32

from swingboard_driver import pdo
from swingboard_driver.can_link import Feedback
from swingboard_driver.cia402 import statusword_for
from swingboard_driver.units import DriveScaling

SCALING = DriveScaling(131072, 10.0, 1.27)
PERIOD = 0.001
EDS = str(__import__("pathlib").Path(__file__).resolve().parents[3] / "config" / "eds" / "swingboard_drive.eds")


class ModeLink:
    """A drive at position 0 in ``state`` reporting ``mode`` in 0x6061; records what is sent."""

    drive_nmt_state = pdo.NMT_OPERATIONAL
    heartbeat_enabled = True

    def __init__(self, mode):
        self.mode = mode
        self.state = DriveState.OPERATION_ENABLED
        self.sent, self.commands = [], []
        self.position = 0                  # 0x6064, increments

    def exchange(self, controlword, command, now):
        self.sent.append((controlword, command.target_torque))
        self.commands.append(command)

    def take_feedback(self):
        return Feedback(pdo.Tpdo1(statusword_for(self.state), wrap_int32(self.position), 0),
                        pdo.Tpdo2(0, 0, self.mode), 0.0)

    def take_events(self):
        return []

    def drive_heartbeat_age(self, now):
        return 0.0


def make(mode, link_mode=None, **limits):
    """The scripted link and a master; the CSP join is off unless asked (exact mapping)."""
    link = ModeLink(mode if link_mode is None else link_mode)
    master = DriveMaster(link, SCALING, Supervision(**{"join_time": 0.0, **limits}), PERIOD, mode=mode)
    master.request("enable")
    return link, master


def host(angle, velocity, torque, serial):
    return CycleInput(torque=torque, torque_allowed=True, inhibit_flags=0, stop_category=None,
                      target_crank_angle=angle, target_crank_velocity=velocity, command_serial=serial)


def cycles(master, n, inputs, clock=[0.0]):
    outputs = []
    for _ in range(n):
        clock[0] += PERIOD
        outputs.append(master.cycle(clock[0], inputs))
    return outputs


def test_csp_interpolates_linearly_with_the_given_velocity_between_host_commands():
    link, master = make(CSP)
    cycles(master, 2, host(0.05, 0.0, 0.0, 1))
    link.commands.clear()
    # One host command every 4 SYNCs (a 250 Hz host at a 1 kHz SYNC).
    cycles(master, 4, host(0.1, 2.0, 3.0, 2))
    cycles(master, 4, host(0.11, 2.0, 3.5, 3))
    inc = SCALING.increments_per_crank_rad
    sent = [c.target_position for c in link.commands]
    expected = [round((0.1 + 2.0 * j * PERIOD) * inc) for j in range(4)] + \
               [round((0.11 + 2.0 * j * PERIOD) * inc) for j in range(4)]
    assert sent == expected
    assert {c.velocity_offset for c in link.commands} == {round(2.0 * inc)}
    assert [c.torque_offset for c in link.commands] == [SCALING.torque_per_mille(3.0)] * 4 + \
        [SCALING.torque_per_mille(3.5)] * 4
    assert {c.target_torque for c in link.commands} == {0}                  # 0x6071 unused in CSP
    assert master.last_output.target_crank_angle == pytest.approx(0.11 + 3 * 2.0 * PERIOD)
    assert not master.faults


def test_csp_refuses_a_target_beyond_the_following_window():
    link, master = make(CSP, following_window=0.2)
    cycles(master, 2, host(0.1, 0.0, 0.0, 1))
    assert not master.faults
    cycles(master, 2, host(0.5, 0.0, 0.0, 2))                    # 0.5 rad from the crank at 0
    assert master.faults.flags & Fault.FOLLOWING_ERROR
    assert link.commands[-1].target_position == 0                # never sent to the drive


def test_csp_target_wraps_like_0x6064():
    link, master = make(CSP)
    link.position = (1 << 31) - 50                               # just below the INT32 end
    angle = SCALING.crank_angle((1 << 31) + 100)                 # 150 increments on: beyond it
    cycles(master, 2, host(angle, 0.0, 0.0, 1))
    assert link.commands[-1].target_position == wrap_int32((1 << 31) + 100) < 0


def test_csp_feedforward_is_clamped_to_max_torque():
    link, master = make(CSP, max_torque=10.0)
    cycles(master, 2, host(0.0, 0.0, 50.0, 1))
    assert link.commands[-1].torque_offset == SCALING.torque_per_mille(10.0)
    assert master.last_output.commanded_torque == pytest.approx(10.0, abs=0.02)


def test_not_enabled_the_target_is_the_actual_position_with_the_feedforward():
    link, master = make(CSP)
    link.state = DriveState.SWITCHED_ON
    cycles(master, 3, host(0.1, 2.0, 3.0, 1))
    command = link.commands[-1]
    assert command.target_position == 0 and command.velocity_offset == 0   # where the drive is (0)
    assert command.torque_offset == SCALING.torque_per_mille(3.0)         # the drive starts from it
    assert link.sent[-1][0] == 0x0F and master.last_output.commanded_torque == 0.0


def test_master_never_enables_before_the_mode_display_shows_its_mode():
    link, master = make(CSP, link_mode=CST)
    link.state = DriveState.SWITCHED_ON
    cycles(master, 3, host(0.1, 0.0, 0.0, 1))
    assert link.sent[-1][0] == 0x07                              # waits switched on, brake holding
    link.mode = CSP
    cycles(master, 1, host(0.1, 0.0, 0.0, 1))
    assert link.sent[-1][0] == 0x0F


def test_csp_stale_command_brings_the_target_to_rest_holds_it_then_the_stale_reaction():
    link, master = make(CSP, command_hold_time=0.05, hold_deceleration=100.0)
    cycles(master, 3, host(0.1, 1.0, 2.0, 1))
    last, inc = link.commands[-1].target_position, SCALING.increments_per_crank_rad
    stale = CycleInput(torque=0.0, torque_allowed=False, inhibit_flags=INHIBIT_COMMAND_STALE, stop_category=None)
    held = cycles(master, 45, stale)
    assert all(o.controlword == 0x0F for o in held)              # still enabled, holding
    velocities = [c.velocity_offset for c in link.commands[-45:]]
    # 1 rad/s down at 100 rad/s^2: 10 SYNCs of ramp, then at rest.
    assert velocities == sorted(velocities, reverse=True) and velocities[9:] == [0] * 36
    targets = [c.target_position for c in link.commands[-45:]]
    assert targets == sorted(targets) and len(set(targets[9:])) == 1    # no jump, then still
    # Stopping distance v^2 / 2a (+ one SYNC of the discrete ramp).
    assert (targets[-1] - last) / inc == pytest.approx(1.0 ** 2 / (2 * 100.0), abs=1.0 * PERIOD)
    assert {c.torque_offset for c in link.commands[-45:]} == {SCALING.torque_per_mille(2.0)}
    later = cycles(master, 10, stale)
    assert later[-1].controlword == 0x10F                        # hold time over: the stale reaction (halt)
    # CST never bridges a stale command.
    link, master = make(CST, command_hold_time=0.05)
    cycles(master, 3, CycleInput(torque=2.0, torque_allowed=True, inhibit_flags=0, stop_category=None))
    assert cycles(master, 1, stale)[-1].controlword == 0x10F


def test_csp_a_command_after_a_stale_spell_is_joined_without_a_jump():
    """After a late host the new target (the reference has moved on) is joined from the target sent,
    continuous in position and velocity, and reached within a few join times."""
    link, master = make(CSP, command_hold_time=0.5, hold_deceleration=4.0, join_time=0.05)
    inc = SCALING.increments_per_crank_rad
    cycles(master, 3, host(0.0, 0.0, 0.0, 1))                     # at rest at the crank (0)
    stale = CycleInput(torque=0.0, torque_allowed=False, inhibit_flags=INHIBIT_COMMAND_STALE, stop_category=None)
    cycles(master, 100, stale)
    held = link.commands[-1].target_position
    cycles(master, 1000, host(0.05, 0.0, 0.0, 2))                # 0.05 rad on: the host is back
    targets = [c.target_position / inc for c in link.commands[-1000:]]
    steps = [b - a for a, b in zip([held / inc] + targets, targets)]
    assert max(abs(step) for step in steps) < 0.05 * PERIOD / 0.05      # never faster than d / tau
    assert targets == sorted(targets)                            # critically damped: no overshoot
    assert targets[-1] == pytest.approx(0.05, abs=1.0 / inc)     # and there in the end
    assert not master.faults


def test_csp_without_a_position_target_is_no_command():
    link, master = make(CSP)
    outputs = cycles(master, 3, host(None, 0.0, 2.0, 1))
    assert master.last_output.commanded_torque == 0.0 and link.commands[-1].target_position == 0
    assert outputs[-1].inhibit_flags & INHIBIT_COMMAND_STALE and outputs[-1].controlword == 0x10F   # halt


def test_csv_sends_the_velocity_and_feedforward():
    link, master = make(CSV)
    cycles(master, 3, host(None, 0.7, 1.5, 1))
    command = link.commands[-1]
    assert command.velocity_offset == round(0.7 * SCALING.increments_per_crank_rad)
    assert command.torque_offset == SCALING.torque_per_mille(1.5)


def test_cst_sends_the_torque_to_0x6071():
    link, master = make(CST, max_torque=10.0)
    cycles(master, 3, CycleInput(torque=25.0, torque_allowed=True, inhibit_flags=0, stop_category=None))
    command = link.commands[-1]
    assert command.target_torque == SCALING.torque_per_mille(10.0) and command.torque_offset == 0


@pytest.mark.parametrize("backend", ["plant", "sim_can"])
def test_csp_closed_loop_tracks_a_host_reference_at_a_quarter_of_the_sync_rate(backend):
    """The real master and the emulated drive in CSP (stepped here SYNC by SYNC in lockstep):
    a host at 250 Hz sends the reference with velocity and model torque; the drive tracks it."""
    make_plant = dynamics_plant_factory("", -1.0, 0.0)
    dynamics = make_plant.dynamics
    start = 2.0
    settings = LinkSettings(mode=CSP, max_torque_per_mille=SCALING.torque_per_mille(34.0),
                            rpdo_deadline=0.5, heartbeat_timeout_factor=10.0)
    stack = open_stack(BackendOptions(backend=backend, eds_path=EDS, initial_crank_angle=start),
                       settings, SCALING, make_plant)
    try:
        stack.link.configure()
        master = DriveMaster(stack.link, SCALING, Supervision(stale_fault_cycles=500, heartbeat_timeout=0.5),
                             PERIOD, mode=CSP)
        master.request("enable")
        drive = stack.emulator.model if stack.emulator else stack.link.model
        w, amplitude = 2 * math.pi * 0.5, 0.2
        errors, inputs = [], None
        stack.begin_lockstep(0.0)                                # sim_can: the cycle steps the drive
        for k in range(3000):
            t = k * PERIOD
            if k % 4 == 0:                                       # the host's period: 4 SYNCs
                move = min(1.0, t / 0.5)                         # the reference starts at rest
                q = start + move * amplitude * math.sin(w * t)
                qd = move * amplitude * w * math.cos(w * t)
                qdd = -move * amplitude * w * w * math.sin(w * t)
                inputs = host(q, qd, dynamics.inverse_dynamics(q, qd, qdd).total, k)
            master.cycle(t, inputs)
            stack.after_cycle(t)
            if k > 1000:
                errors.append(drive.crank_angle - (start + amplitude * math.sin(w * t)))
        assert not master.faults, master.faults.texts()
        assert drive.state == DriveState.OPERATION_ENABLED
        assert max(abs(e) for e in errors) < 0.005               # rad at the crank
    finally:
        stack.close()


def test_csp_interpolation_starts_at_the_commands_age():
    """A command 3 ms old on arrival (its target is for its stamp): the first SYNC sends q + 3 ms * v."""
    link, master = make(CSP)
    inputs = CycleInput(torque=0.0, torque_allowed=True, inhibit_flags=0, stop_category=None,
                        target_crank_angle=0.1, target_crank_velocity=2.0, command_serial=7, command_age=0.003)
    cycles(master, 2, inputs)
    inc = SCALING.increments_per_crank_rad
    assert [c.target_position for c in link.commands[-2:]] == [round((0.1 + 2.0 * j * PERIOD) * inc) for j in (3, 4)]
