"""The drive's limits as the last line: a runaway host (a controller replaced by one commanding a
wrong torque or a wrong target) ends with the board inside the session's envelope plus a stated
margin, stopped by the drive's own limits (0x607D from the board envelope, 0x6080, 0x6072), in
CSP and in CST. The real master over the plant backend and over sim_can, SYNC by SYNC (sim_can
stepped in lockstep, as the driver node runs it on simulated time: the outcome is exact)."""
import math

import pytest

from swingboard_driver.backends import BackendOptions, dynamics_plant_factory, open_stack
from swingboard_driver.board import crank_limits_for_board_envelope
from swingboard_driver.can_link import LinkSettings
from swingboard_driver.cia402 import (MODE_CYCLIC_SYNCHRONOUS_POSITION as CSP,
                                      MODE_CYCLIC_SYNCHRONOUS_TORQUE as CST, DriveState)
from swingboard_driver.drive_model import EMCY_FOLLOWING_ERROR, EMCY_OVER_SPEED, EMCY_POSITION_LIMIT
from swingboard_driver.master import CycleInput, DriveMaster, Supervision
from swingboard_driver.units import DriveScaling

SCALING = DriveScaling(131072, 10.0, 1.27)
PERIOD = 0.001
EDS = str(__import__("pathlib").Path(__file__).resolve().parents[3] / "config" / "eds" / "swingboard_drive.eds")
FLEXION, EXTENSION = math.radians(20.0), math.radians(22.0)      # the shipped session range
LIMIT_MARGIN = math.radians(2.0)                                 # 0x607D: envelope + 2 deg
STOP_MARGIN = math.radians(1.0)                                  # stated: the board stops within 1 deg more


def test_crank_limits_cover_the_envelope_on_the_current_stroke():
    linkage = dynamics_plant_factory("", -1.0, 0.0).dynamics.linkage
    for stroke in ("forward", "return"):
        q0 = linkage.crank_angle_for_board_angle(0.0, stroke) + 4 * math.pi      # unwrapped, two turns on
        low, high = crank_limits_for_board_envelope(linkage, q0, FLEXION, EXTENSION)
        assert low < q0 < high and high - low < math.pi
        ends = sorted(math.degrees(linkage.board_angle(q)) for q in (low, high))
        assert ends == pytest.approx([-22.0, 20.0], abs=1e-6)
    assert crank_limits_for_board_envelope(linkage, 0.0, math.radians(30), math.radians(30)) is None  # full swing
    with pytest.raises(ValueError, match="outside the envelope"):
        crank_limits_for_board_envelope(linkage, linkage.crank_angle_for_board_angle(0.3, "forward"),
                                        math.radians(10), math.radians(10))


def runaway(backend, mode, wrong, drive_alone=False):
    """Run a bed whose host commands ``wrong(t, output)`` -> CycleInput; returns (board angles, master, drive).

    ``drive_alone``: the master's own motion supervision (over-speed, over-torque) is off, so only
    the drive's limits can stop the runaway."""
    make_plant = dynamics_plant_factory("", -1.0, 0.0)
    dynamics = make_plant.dynamics
    linkage = dynamics.linkage
    q0 = linkage.crank_angle_for_board_angle(0.0, "forward")
    settings = LinkSettings(mode=mode, max_torque_per_mille=SCALING.torque_per_mille(34.0), rpdo_deadline=0.5,
                            heartbeat_timeout_factor=10.0, max_crank_speed_rpm=2.5 * 60 / (2 * math.pi),
                            position_limits=lambda q: crank_limits_for_board_envelope(
                                linkage, q, FLEXION + LIMIT_MARGIN, EXTENSION + LIMIT_MARGIN))
    stack = open_stack(BackendOptions(backend=backend, eds_path=EDS, initial_crank_angle=q0), settings, SCALING,
                       make_plant)
    boards = []
    try:
        stack.link.configure()
        off = dict(over_speed=1e3, over_torque=1e3) if drive_alone else {}
        master = DriveMaster(stack.link, SCALING, Supervision(stale_fault_cycles=500, heartbeat_timeout=0.5, **off),
                             PERIOD, mode=mode)
        master.request("enable")
        drive = stack.emulator.model if stack.emulator else stack.link.model
        stack.begin_lockstep(0.0)                 # sim_can: the master's cycle steps the drive
        output = None
        for k in range(3000):
            t = k * PERIOD
            inputs = CycleInput(torque=dynamics.gravity_torque(q0), torque_allowed=True, inhibit_flags=0,
                                stop_category=None, target_crank_angle=q0, command_serial=0) \
                if output is None or t < 0.2 else wrong(t, output, k)
            output = master.cycle(t, inputs)
            stack.after_cycle(t)
            boards.append(linkage.board_angle(drive.crank_angle))
        return boards, master, drive
    finally:
        stack.close()


def wrong_torque(sign):
    """The full torque one way; in CSP with the measured crank angle as its target (a controller
    that follows the board wherever it goes)."""
    return lambda t, output, k: CycleInput(torque=sign * 34.0, torque_allowed=True, inhibit_flags=0,
                                           stop_category=None, target_crank_angle=output.crank_angle,
                                           command_serial=k)


def wrong_target(sign):
    """A target drifting away at 1 rad/s from where the crank is (passes the master's plausibility
    check each time: it is never far from the measured crank), with its velocity as feed-forward."""
    return lambda t, output, k: CycleInput(torque=0.0, torque_allowed=True, inhibit_flags=0, stop_category=None,
                                           target_crank_angle=output.crank_angle + sign * 0.1,
                                           target_crank_velocity=sign * 1.0, command_serial=k)


@pytest.mark.parametrize("backend", ["plant", "sim_can"])
@pytest.mark.parametrize("mode, make_wrong", [(CST, wrong_torque), (CSP, wrong_target), (CSP, wrong_torque)])
@pytest.mark.parametrize("sign", [1, -1])
def test_runaway_ends_inside_the_envelope_plus_margin(backend, mode, make_wrong, sign):
    """The whole chain of the driver: whichever stops it first (the master's over-speed, the drive's limits)."""
    boards, master, drive = runaway(backend, mode, make_wrong(sign))
    assert -EXTENSION - LIMIT_MARGIN - STOP_MARGIN < min(boards)
    assert max(boards) < FLEXION + LIMIT_MARGIN + STOP_MARGIN
    assert drive.state != DriveState.OPERATION_ENABLED or mode == CSP         # CST: stopped
    assert drive.crank_velocity == pytest.approx(0.0, abs=0.05)               # at rest at the end
    if mode == CST:
        assert drive.error_code == EMCY_POSITION_LIMIT or master.faults       # the drive's limit, or the master's


@pytest.mark.parametrize("backend", ["plant", "sim_can"])
@pytest.mark.parametrize("mode, make_wrong", [(CST, wrong_torque), (CSP, wrong_target), (CSP, wrong_torque)])
@pytest.mark.parametrize("sign", [1, -1])
def test_the_drives_own_limits_alone_stop_a_runaway_inside_the_envelope(backend, mode, make_wrong, sign):
    """The master's motion supervision off: the drive's 0x607D / 0x6080 / 0x6072 (and in CSP its
    loops) are the last line by themselves."""
    boards, master, drive = runaway(backend, mode, make_wrong(sign), drive_alone=True)
    assert -EXTENSION - LIMIT_MARGIN - STOP_MARGIN < min(boards)
    assert max(boards) < FLEXION + LIMIT_MARGIN + STOP_MARGIN
    assert drive.crank_velocity == pytest.approx(0.0, abs=0.05)               # at rest at the end
    if drive.state == DriveState.OPERATION_ENABLED:
        assert mode == CSP                       # CSP: the drive's loops hold the crank (target clamped)
        assert not master.faults
    else:                                        # the drive faulted on its own limit, the brake holds
        assert drive.error_code in (EMCY_POSITION_LIMIT, EMCY_OVER_SPEED, EMCY_FOLLOWING_ERROR), hex(drive.error_code)
