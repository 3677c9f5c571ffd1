"""The emulated drive's own loops and limits (DriveModel alone, stepped like SYNC, no threads):
CSP position + velocity PI with velocity and torque offsets, CSV, CST with its offset and speed
limitation, 0x6072, 0x6080, 0x607D, 0x6065/0x6066, mode switching, and the objects' units."""
import math

import pytest

from swingboard_driver.backends import dynamics_plant_factory
from swingboard_driver.can_link import LinkSettings, drive_objects, interpolation_period
from swingboard_driver.cia402 import (MODE_CYCLIC_SYNCHRONOUS_POSITION as CSP,
                                      MODE_CYCLIC_SYNCHRONOUS_TORQUE as CST,
                                      MODE_CYCLIC_SYNCHRONOUS_VELOCITY as CSV, DriveState)
from swingboard_driver.drive_model import (EMCY_FOLLOWING_ERROR, EMCY_OVER_SPEED, EMCY_POSITION_LIMIT,
                                           FOLLOWING_ERROR_OFF, DriveModel)
from swingboard_driver.pdo import RxCommand
from swingboard_driver.plant_backend import PlantLink
from swingboard_driver.units import DriveScaling

SCALING = DriveScaling(131072, 10.0, 1.27)
DT = 0.001
START = 2.0                                      # rad at the crank: board near neutral (-4 deg), I_eq 0.19 kg m^2


@pytest.fixture(scope="module")
def make_plant():
    return dynamics_plant_factory("", -1.0, 0.0)


def enabled_drive(make_plant, mode, **settings):
    """A drive configured as the master configures it (drive_objects), walked to Operation enabled."""
    model = DriveModel(make_plant, SCALING, initial_crank_angle=START)
    link = PlantLink(model, LinkSettings(mode=mode, **{"max_torque_per_mille": 2677, **settings}))
    link.configure()
    hold = make_plant.dynamics.gravity_torque(START)
    for controlword in (0x06, 0x07, 0x0F):
        model.write_rpdo(controlword, command(model, START, 0.0, hold) if mode != CST else RxCommand())
        model.sync(DT)
    assert model.state == DriveState.OPERATION_ENABLED and model.mode_display == mode
    return model


def command(model, angle, velocity, torque, target_torque=0.0):
    return RxCommand(target_position=round(SCALING.position_increments(angle)),
                     velocity_offset=round(SCALING.velocity_increments(velocity)),
                     torque_offset=SCALING.torque_per_mille(torque),
                     target_torque=SCALING.torque_per_mille(target_torque))


def run(model, seconds, make_command):
    """Step ``seconds`` of SYNCs; ``make_command(t)`` -> RxCommand. Returns the crank angles."""
    angles = []
    for k in range(round(seconds / DT)):
        model.write_rpdo(0x0F, make_command(k * DT))
        model.sync(DT)
        angles.append(model.crank_angle)
    return angles


def test_csp_holds_a_target_against_gravity_without_feedforward(make_plant):
    """The drive's own loops hold the board: the velocity PI's integral takes the gravity load."""
    model = enabled_drive(make_plant, CSP)
    angles = run(model, 2.0, lambda t: command(model, START + 0.05, 0.0, 0.0))
    assert model.state == DriveState.OPERATION_ENABLED
    assert angles[-1] == pytest.approx(START + 0.05, abs=2e-4)
    assert model.applied_torque == pytest.approx(make_plant.dynamics.gravity_torque(model.crank_angle), abs=0.3)


def test_csp_tracks_a_moving_target_with_velocity_and_torque_feedforward(make_plant):
    """With the velocity offset and the model's torque as feed-forward the loops only correct:
    a 0.3 rad, 0.5 Hz swing is tracked far better than without feed-forward."""
    dynamics = make_plant.dynamics
    errors = {}
    for feedforward in (True, False):
        model = enabled_drive(make_plant, CSP)
        w = 2 * math.pi * 0.5

        def reference(t):
            q, qd, qdd = START + 0.3 * math.sin(w * t), 0.3 * w * math.cos(w * t), -0.3 * w * w * math.sin(w * t)
            if not feedforward:
                return command(model, q, 0.0, 0.0)
            return command(model, q, qd, dynamics.inverse_dynamics(q, qd, qdd).total)

        angles = run(model, 4.0, reference)
        error = [a - (START + 0.3 * math.sin(w * (k + 1) * DT)) for k, a in enumerate(angles)]
        errors[feedforward] = max(abs(e) for e in error[1000:])
    assert errors[True] < 2e-3                                   # rad at the crank
    assert errors[True] < errors[False] / 5


def test_csp_torque_is_limited_by_0x6072_and_speed_by_0x6080(make_plant):
    model = enabled_drive(make_plant, CSP, max_torque_per_mille=SCALING.torque_per_mille(8.0))
    torques = []
    for _ in range(50):
        model.write_rpdo(0x0F, command(model, START + 3.0, 0.0, 0.0))   # far away: demands the maximum
        model.sync(DT)
        torques.append(abs(model.applied_torque))
    assert max(torques) == pytest.approx(8.0, abs=0.02)          # it binds, and no more
    model = enabled_drive(make_plant, CSP, max_crank_speed_rpm=6.0)
    speeds = []
    for _ in range(1500):
        hold = make_plant.dynamics.gravity_torque(model.crank_angle)
        model.write_rpdo(0x0F, command(model, START + 3.0, 0.0, hold))
        model.sync(DT)
        speeds.append(abs(model.crank_velocity))
    max_speed = 6.0 * 2 * math.pi / 60
    assert max(speeds) < 1.05 * max_speed and speeds[-1] > 0.85 * max_speed   # at 0x6080, never beyond
    assert model.state == DriveState.OPERATION_ENABLED          # speed limited, not faulted


def test_csp_software_position_limit_clamps_the_target_and_drops_the_velocity_offset(make_plant):
    model = enabled_drive(make_plant, CSP, position_limits=(START - 0.1, START + 0.1))
    angles = run(model, 1.5, lambda t: command(model, START + 1.0, 1.0, 0.0))   # runaway target and velocity
    assert model.state == DriveState.OPERATION_ENABLED          # clamped, not faulted
    assert max(angles) <= START + 0.1 + 1e-3
    assert angles[-1] == pytest.approx(START + 0.1, abs=5e-4)


def test_cst_position_limit_faults_and_the_brake_stops_the_crank(make_plant):
    """In CST the drive has no position reference: crossing 0x607D faults it (EMCY 0x8612),
    torque is off at once and the brake stops the crank just past the limit."""
    model = enabled_drive(make_plant, CST, position_limits=(START - 0.1, START + 0.1))
    hold = make_plant.dynamics.gravity_torque(START)
    angles = run(model, 1.5, lambda t: RxCommand(target_torque=SCALING.torque_per_mille(hold + 3.0)))
    assert model.state == DriveState.FAULT and model.error_code == EMCY_POSITION_LIMIT
    assert model.take_emcy() == [EMCY_POSITION_LIMIT] and model.take_emcy() == []
    assert model.brake_engaged and model.crank_velocity == 0.0
    assert START + 0.1 < max(angles) < START + 0.1 + 0.02      # stopped within 0.02 rad of the limit


def test_cst_adds_the_torque_offset(make_plant):
    model = enabled_drive(make_plant, CST)
    model.write_rpdo(0x0F, RxCommand(target_torque=SCALING.torque_per_mille(3.0),
                                     torque_offset=SCALING.torque_per_mille(2.0)))
    model.sync(DT)
    assert model.applied_torque == pytest.approx(5.0, abs=0.02)


def test_cst_overspeed_beyond_the_factor_of_0x6080_faults(make_plant):
    model = enabled_drive(make_plant, CST, max_crank_speed_rpm=6.0)
    speeds = run(model, 1.0, lambda t: RxCommand(target_torque=SCALING.torque_per_mille(10.0)))
    assert model.state == DriveState.FAULT and model.error_code == EMCY_OVER_SPEED
    assert model.take_emcy() == [EMCY_OVER_SPEED]


def test_following_error_window_faults_after_the_timeout(make_plant):
    model = enabled_drive(make_plant, CSP, following_error_window=0.01, following_error_timeout=0.02,
                          max_crank_speed_rpm=3.0)
    hold = make_plant.dynamics.gravity_torque(START)
    steps = 0
    while model.state == DriveState.OPERATION_ENABLED and steps < 500:
        model.write_rpdo(0x0F, command(model, START + 0.5, 0.0, hold))  # speed limit: cannot follow
        model.sync(DT)
        steps += 1
    assert model.error_code == EMCY_FOLLOWING_ERROR and model.take_emcy() == [EMCY_FOLLOWING_ERROR]
    assert 20 <= steps <= 25                                     # window left at once, fault after 20 ms


def test_csv_follows_the_velocity_offset(make_plant):
    model = enabled_drive(make_plant, CSV)
    hold = make_plant.dynamics.gravity_torque(START)
    run(model, 1.0, lambda t: command(model, 0.0, 0.4, hold))
    assert model.crank_velocity == pytest.approx(0.4, abs=0.02)


def test_mode_switches_only_with_the_power_stage_off(make_plant):
    model = enabled_drive(make_plant, CSP)
    model.write_object(0x6060, 0, CST)
    model.write_rpdo(0x0F, command(model, START, 0.0, 0.0))
    model.sync(DT)
    assert model.mode_display == CSP and model.read_object(0x6061) == CSP
    model.write_rpdo(0x07, RxCommand())                         # disable operation
    model.sync(DT)
    assert model.state == DriveState.SWITCHED_ON and model.mode_display == CST


def test_drive_objects_units(make_plant):
    """The master's objects in the EDS's units, and the drive's reading of them (SI at the crank)."""
    settings = LinkSettings(mode=CSP, position_gain=25.0, velocity_gain=18.0, velocity_integral_time=0.04,
                            following_error_window=0.05, following_error_timeout=0.015,
                            position_limits=(-1.0, 2.0), cycle_period=0.001)
    objects = {(index, sub): value for index, sub, value in drive_objects(settings, SCALING)}
    assert objects[(0x60FB, 1)] == 25000                        # 0.001/s
    assert objects[(0x60F9, 1)] == 180000                       # uN*m/(rad/s) at the motor = 18 / 10^2
    assert objects[(0x60F9, 2)] == 40000                        # us
    assert objects[(0x6065, 0)] == round(0.05 * SCALING.increments_per_crank_rad)
    assert objects[(0x6066, 0)] == 15
    assert objects[(0x607D, 1)] == round(-SCALING.increments_per_crank_rad)
    assert (objects[(0x60C2, 1)], objects[(0x60C2, 2)]) == (1, -3)
    assert drive_objects(settings, SCALING)[-1] == (0x6060, 0, CSP)   # the mode last
    model = DriveModel(make_plant, SCALING)
    for index, sub, value in drive_objects(settings, SCALING):
        assert model.write_object(index, sub, value)
    config = model.config
    assert config.position_gain == pytest.approx(25.0) and config.velocity_gain == pytest.approx(18.0)
    assert config.velocity_integral_gain == pytest.approx(18.0 / 0.04)
    assert config.following_error_timeout == pytest.approx(0.015) and config.interpolation_period == pytest.approx(0.001)
    off = {(i, s): v for i, s, v in drive_objects(LinkSettings(), SCALING)}
    assert off[(0x6065, 0)] == FOLLOWING_ERROR_OFF and off[(0x607D, 1)] == off[(0x607D, 2)] == 0
    assert interpolation_period(0.004) == (4, -3) and interpolation_period(0.0005) == (5, -4)
