"""Quick-stop option codes 5/6 (0x605A: the ramp, then stay in Quick stop active): the drive
reports the finished quick stop with statusword bit 10 (CiA 402), and the master then ends the
stop with disable voltage (transition 12), so every stop it asks for ends with the power stage
off and the brake holding. Before: the master kept sending quick stop and the drive stayed in
Quick stop active, powered, for ever (halt, deactivate, Category 1 STOP, faults).

Deterministic: the master and the emulated drive model on the plant backend, cycled on a
simulated clock (no threads)."""
import pytest

from swingboard_driver.backends import dynamics_plant_factory
from swingboard_driver.can_link import LinkSettings
from swingboard_driver.cia402 import (CW_DISABLE_VOLTAGE, CW_QUICK_STOP, SW_TARGET_REACHED, DriveState,
                                      PowerStateMachine, Target, statusword_for)
from swingboard_driver.drive_model import DriveModel
from swingboard_driver.master import CycleInput, DriveMaster, Intent, Supervision
from swingboard_driver.plant_backend import PlantLink
from swingboard_driver.units import DriveScaling

SCALING = DriveScaling(131072, 10.0, 1.27)
PERIOD = 0.001
START = 2.0                        # rad at the crank (board near neutral)


@pytest.fixture(scope="module")
def make_plant():
    return dynamics_plant_factory("", -1.0, 0.0)


class Bed:
    """Master + drive model on the plant backend, on a simulated clock."""

    def __init__(self, make_plant, quick_stop_option, quick_stop_deceleration=4.0):
        self.dynamics = make_plant.dynamics
        self.model = DriveModel(make_plant, SCALING, initial_crank_angle=START)
        self.link = PlantLink(self.model, LinkSettings(max_torque_per_mille=2677,
                                                       quick_stop_deceleration=quick_stop_deceleration))
        self.link.configure()
        self.model.write_object(0x605A, 0, quick_stop_option)
        self.master = DriveMaster(self.link, SCALING, Supervision(over_speed=10.0), PERIOD)
        self.now = 0.0
        self.inputs = CycleInput(torque=0.0, torque_allowed=True, inhibit_flags=0, stop_category=None)

    def run(self, seconds, until=None):
        """Cycle for ``seconds`` of simulated time, or until ``until()`` holds; True if it held."""
        for _ in range(round(seconds / PERIOD)):
            self.now += PERIOD
            self.inputs.torque = self.dynamics.gravity_torque(self.model.crank_angle) + self.push
            self.master.cycle(self.now, self.inputs)
            if until is not None and until():
                return True
        return until is None or until()

    push = 3.0                     # N*m beyond the gravity load: the crank speeds up while enabled

    def enable_and_move(self):
        future = self.master.request("enable")
        assert self.run(1.0, lambda: self.model.state == DriveState.OPERATION_ENABLED), self.model.state
        assert future.result(0)[0]
        assert self.run(2.0, lambda: abs(self.model.crank_velocity) > 0.3), self.model.crank_velocity


@pytest.mark.parametrize("option", [5, 6])
def test_a_halt_with_quick_stop_option_5_or_6_ends_switched_off_with_the_brake(make_plant, option):
    bed = Bed(make_plant, option)
    bed.enable_and_move()
    bed.master.request("halt")
    assert bed.run(0.1, lambda: bed.model.state == DriveState.QUICK_STOP_ACTIVE)
    assert bed.run(3.0, lambda: bed.model.state == DriveState.SWITCH_ON_DISABLED
                   and bed.master.intent == Intent.DISABLED), (
        f"drive {bed.model.state.name}, crank {bed.model.crank_velocity:.3f} rad/s, "
        f"controlword 0x{bed.master.last_output.controlword:02X}")
    assert bed.model.brake_engaged
    assert abs(bed.model.crank_velocity) < 0.05          # it came to rest on the ramp first


def test_a_category_1_stop_with_option_6_ends_switched_on_and_resumes_after_ok(make_plant):
    bed = Bed(make_plant, 6)
    bed.enable_and_move()
    bed.inputs.stop_category, bed.inputs.torque_allowed = 1, False
    assert bed.run(0.1, lambda: bed.model.state == DriveState.QUICK_STOP_ACTIVE)
    assert bed.run(3.0, lambda: bed.model.state == DriveState.SWITCHED_ON), bed.model.state.name
    assert bed.model.brake_engaged
    bed.inputs.stop_category, bed.inputs.torque_allowed = None, True
    assert bed.run(1.0, lambda: bed.model.state == DriveState.OPERATION_ENABLED), bed.model.state.name


def test_the_drive_model_holds_option_6_in_quick_stop_active_reporting_bit_10(make_plant):
    """The drive side: standstill in Quick stop active, powered, bit 10 set, until disable voltage."""
    bed = Bed(make_plant, 6)
    bed.enable_and_move()
    model = bed.model
    for _ in range(3000):
        model.write_rpdo(CW_QUICK_STOP, model.command)
        model.sync(PERIOD)
    assert model.state == DriveState.QUICK_STOP_ACTIVE and not model.brake_engaged
    assert abs(model.crank_velocity) < 0.05
    assert model.statusword() & SW_TARGET_REACHED
    model.write_rpdo(CW_DISABLE_VOLTAGE, model.command)
    model.sync(PERIOD)
    assert model.state == DriveState.SWITCH_ON_DISABLED and model.brake_engaged
    assert not model.statusword() & SW_TARGET_REACHED


def test_the_master_bounds_quick_stop_active_when_the_drive_never_reports_it_finished():
    psm = PowerStateMachine(quick_stop_timeout=0.5)
    running = statusword_for(DriveState.QUICK_STOP_ACTIVE)            # bit 10 never set
    words = [psm.step(DriveState.QUICK_STOP_ACTIVE, Target.QUICK_STOP, k * PERIOD, running) for k in range(501)]
    assert set(words[:500]) == {CW_QUICK_STOP}
    assert words[500] == CW_DISABLE_VOLTAGE
    finished = statusword_for(DriveState.QUICK_STOP_ACTIVE, target_reached=True)
    fresh = PowerStateMachine(quick_stop_timeout=0.5)
    assert fresh.step(DriveState.QUICK_STOP_ACTIVE, Target.QUICK_STOP, 0.0, running) == CW_QUICK_STOP
    assert fresh.step(DriveState.QUICK_STOP_ACTIVE, Target.QUICK_STOP, 0.001, finished) == CW_DISABLE_VOLTAGE
    # Toward Operation enabled too (safety OK again during the stop): end it, then walk up.
    assert fresh.step(DriveState.QUICK_STOP_ACTIVE, Target.OPERATION_ENABLED, 0.002, finished) == CW_DISABLE_VOLTAGE


@pytest.mark.parametrize("option", [1, 2])
def test_a_quick_stop_ramp_longer_than_the_timeout_floor_ends_at_standstill_not_on_the_brake(make_plant, option):
    """0x6085 = 0.3 rad/s^2 from > 1 rad/s: the ramp takes > 3 s, longer than quick_stop_timeout
    (2 s). Before: the master sent disable voltage 2 s into Quick stop active, the crank still
    turning, and the brake caught the motion. Now the bound is the ramp from the crank speed
    (speed / 0x6085 + margin), so the drive ends the ramp itself (options 1/2: Switch on
    disabled at standstill)."""
    bed = Bed(make_plant, option, quick_stop_deceleration=0.3)
    bed.enable_and_move()
    assert bed.run(3.0, lambda: abs(bed.model.crank_velocity) > 1.0), bed.model.crank_velocity
    bed.master.request("halt")
    assert bed.run(0.1, lambda: bed.model.state == DriveState.QUICK_STOP_ACTIVE)
    speed_at_power_off, speed = [], [abs(bed.model.crank_velocity)]

    def switched_off():
        # The speed of the cycle before the power went off (once off, the brake holds the crank).
        if bed.model.state == DriveState.SWITCH_ON_DISABLED:
            speed_at_power_off.append(speed[0])
            return True
        speed[0] = abs(bed.model.crank_velocity)
        return False

    assert bed.run(8.0, switched_off), bed.model.state.name
    assert speed_at_power_off[0] < 0.05, f"power off at {speed_at_power_off[0]:.3f} rad/s: the brake caught the motion"
    assert bed.model.brake_engaged


def test_the_quick_stop_bound_is_the_ramp_from_the_crank_speed_never_below_the_floor():
    psm = PowerStateMachine(quick_stop_timeout=2.0, quick_stop_deceleration=0.5, quick_stop_margin=0.5)
    running = statusword_for(DriveState.QUICK_STOP_ACTIVE)            # bit 10 never set
    # 2 rad/s at 0.5 rad/s^2: a 4 s ramp, + 0.5 s margin.
    words = [psm.step(DriveState.QUICK_STOP_ACTIVE, Target.QUICK_STOP, k * PERIOD, running,
                      crank_velocity=2.0 - 0.5 * k * PERIOD) for k in range(4501)]
    assert set(words[:4500]) == {CW_QUICK_STOP}
    assert words[4500] == CW_DISABLE_VOLTAGE
    # A slow start (0.2 rad/s: a 0.4 s ramp) keeps the 2 s floor.
    slow = PowerStateMachine(quick_stop_timeout=2.0, quick_stop_deceleration=0.5, quick_stop_margin=0.5)
    words = [slow.step(DriveState.QUICK_STOP_ACTIVE, Target.QUICK_STOP, k * PERIOD, running, crank_velocity=0.2)
             for k in range(2001)]
    assert set(words[:2000]) == {CW_QUICK_STOP} and words[2000] == CW_DISABLE_VOLTAGE
