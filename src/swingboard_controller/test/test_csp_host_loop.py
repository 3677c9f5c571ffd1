"""The host loop at a host control period of several SYNC cycles, in process and without ROS: the
controller's own ModelBasedController every host period on the latest board state, the real
DriveMaster every 1 ms SYNC on the plant backend (the emulated CiA 402 drive with
swingboard_dynamics.Plant). In CSP the drive closes the position/velocity loops on the
interpolated target, with the model's torque as feed-forward; in CST the host closes the loop
(the paper's scheme) at the same host period.

``run_bed`` is also what ``bench/bench_host_loop.py`` runs (it loads this file), so the bench's
figures come from the bed these tests check."""
import math
import time
from dataclasses import dataclass

import pytest
from swingboard_dynamics import Linkage, LinkageDynamics, default_config

from swingboard_controller.control_law import ControlSettings, PidGains, Reference
from swingboard_controller.model_based_controller import BoardSample, ModelBasedController
from swingboard_driver.backends import dynamics_plant_factory
from swingboard_driver.can_link import LinkSettings
from swingboard_driver.cia402 import MODE_CYCLIC_SYNCHRONOUS_POSITION as CSP, MODE_CYCLIC_SYNCHRONOUS_TORQUE as CST
from swingboard_driver.cia402 import DriveState
from swingboard_driver.drive_model import DriveModel
from swingboard_driver.master import INHIBIT_COMMAND_STALE, CycleInput, DriveMaster, Supervision
from swingboard_driver.plant_backend import PlantLink
from swingboard_driver.units import DriveScaling

SYNC = 0.001
SCALING = DriveScaling(131072, 10.0, 1.27)
CONFIG = default_config()
LINKAGE = Linkage(CONFIG)
DYNAMICS = LinkageDynamics(CONFIG, linkage=LINKAGE)


def board_motion(t, amplitude=math.radians(18.0), period=8.0):
    w = 2.0 * math.pi / period
    ramp = min(1.0, t / 1.0)                       # from rest
    return ramp * amplitude * math.sin(w * t), ramp * amplitude * w * math.cos(w * t), \
        -ramp * amplitude * w * w * math.sin(w * t)


@dataclass
class BedRun:
    errors: list          # board angle - reference after 3 s (and from 0.5 s after a stall), rad
    stalled: list         # board angles during the stall, rad
    master: DriveMaster
    model: DriveModel
    host_cpu: float       # process CPU s per simulated s of the controller steps
    drive_cpu: float      # ... of the 1 kHz master + drive cycles
    braked: bool          # the holding brake engaged during the stall


def run_bed(mode, host_period=0.005, seconds=12.0, stall=None) -> BedRun:
    """The bed for ``seconds`` with the controller every ``host_period``; ``stall`` = (start, length) s
    in which the controller stops answering (its command goes stale)."""
    make_plant = dynamics_plant_factory("", -1.0, 0.0)
    q0 = LINKAGE.crank_angle_for_board_angle(0.0, "forward")
    model = DriveModel(make_plant, SCALING, initial_crank_angle=q0)
    link = PlantLink(model, LinkSettings(mode=mode, max_torque_per_mille=SCALING.torque_per_mille(34.0)))
    link.configure()
    master = DriveMaster(link, SCALING, Supervision(command_hold_time=0.5), SYNC, mode=mode)
    master.request("enable")
    settings = ControlSettings(torque_limit=34.0, torque_rate_limit=2000.0, integral_limit=10.0,
                               transition_time=0.05, max_time_step=2 * host_period, max_state_age=3 * host_period)
    controller = ModelBasedController(DYNAMICS, CONFIG.load, PidGains(68.0, 128.0, 7.2), settings, "ff_pid")
    controller.configure_modes(drive_mode=mode)
    every = max(1, round(host_period / SYNC))
    inputs = CycleInput(torque=DYNAMICS.gravity_torque(q0), torque_allowed=True, inhibit_flags=0, stop_category=None)
    errors, stalled, serial, output = [], [], 0, None
    host_cpu = drive_cpu = 0.0
    braked = False
    for k in range(round(seconds / SYNC)):
        t = k * SYNC
        in_stall = stall is not None and stall[0] <= t < stall[0] + stall[1]
        if k % every == 0 and output is not None and output.has_feedback and not in_stall:
            started = time.process_time()
            b, bd, bdd = board_motion(t)
            reference = Reference(*LINKAGE.crank_motion_for_board_motion(b, bd, bdd, "forward"))
            applied = output.commanded_torque if output.drive_state == DriveState.OPERATION_ENABLED \
                else controller.holding_torque(output.crank_angle)
            sample = BoardSample(t, output.crank_angle, output.crank_velocity, output.crank_acceleration,
                                 output.measured_torque, applied)
            result = controller.step(reference, sample, t) if output.drive_state == DriveState.OPERATION_ENABLED \
                else controller.standby(output.crank_angle)
            serial += 1
            inputs = CycleInput(torque=result.output.torque, torque_allowed=True, inhibit_flags=0, stop_category=None,
                                target_crank_angle=reference.crank_angle, target_crank_velocity=reference.crank_velocity,
                                command_serial=serial)
            host_cpu += time.process_time() - started
        elif in_stall:                               # the controller process stopped: its command goes stale
            inputs = CycleInput(torque=0.0, torque_allowed=False, inhibit_flags=INHIBIT_COMMAND_STALE,
                                stop_category=None)
        started = time.process_time()
        output = master.cycle(t, inputs)
        drive_cpu += time.process_time() - started
        board = LINKAGE.board_angle(model.crank_angle)
        if in_stall:
            stalled.append(board)
            braked |= model.brake_engaged
        elif t >= 3.0 and (stall is None or t >= stall[0] + stall[1] + 0.5):
            errors.append(board - board_motion(t)[0])
    return BedRun(errors, stalled, master, model, host_cpu / seconds, drive_cpu / seconds, braked)


def rms(values):
    return math.sqrt(sum(v * v for v in values) / len(values))


def test_csp_tracks_the_head_swing_at_a_5_ms_host_period():
    bed = run_bed(CSP)
    errors, master, model = bed.errors, bed.master, bed.model
    assert not master.faults, master.faults.texts()
    assert math.degrees(rms(errors)) < 0.1 and math.degrees(max(map(abs, errors))) < 0.3
    assert model.state == DriveState.OPERATION_ENABLED


def test_csp_holds_the_board_through_a_0_3_s_host_stall_and_resumes():
    bed = run_bed(CSP, stall=(6.0, 0.3))
    errors, stalled, master, model = bed.errors, bed.stalled, bed.master, bed.model
    assert not master.faults, master.faults.texts()
    assert max(abs(b - stalled[0]) for b in stalled) < math.radians(0.5)   # held where it was
    assert model.state == DriveState.OPERATION_ENABLED                      # no brake, no stop
    assert math.degrees(rms(errors)) < 0.1                                   # tracking again after it


def test_cst_at_the_same_host_period_closes_the_loop_on_the_host():
    """The paper's scheme at a 5 ms host period still tracks (less well than CSP), and a stalled host
    means the stale reaction at once (no torque to give): halt, the drive stops the crank itself."""
    bed = run_bed(CST, seconds=8.0)
    assert not bed.master.faults, bed.master.faults.texts()
    assert math.degrees(rms(bed.errors)) < 1.0
    master = run_bed(CST, seconds=6.2, stall=(6.0, 0.3)).master
    assert master.last_output.controlword == 0x10F                          # halt (bit 8), powered
