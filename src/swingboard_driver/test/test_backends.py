"""Backends: the plant fallback rules, the plant backend end to end, bring-up failures."""
import time

import can
import pytest

from swingboard_driver.backends import BackendError, BackendOptions, dynamics_plant_factory, open_stack
from swingboard_driver.can_link import CanOpenLink, LinkError, LinkSettings
from swingboard_driver.cia402 import DriveState
from swingboard_driver.drive_model import DriveModel
from swingboard_driver.master import CycleInput, DriveMaster, Supervision
from swingboard_driver.plant_backend import PlantLink
from swingboard_driver.units import DriveScaling

SCALING = DriveScaling(131072, 10.0, 1.27)
SETTINGS = LinkSettings(max_torque_per_mille=2677)


@pytest.fixture(scope="module")
def make_plant():
    return dynamics_plant_factory("", -1.0, 0.0)


def test_socketcan_unavailable_fails_with_a_clear_error(make_plant):
    options = BackendOptions(backend="socketcan", can_channel="can0", allow_sim_fallback=False)
    with pytest.raises(BackendError, match="cannot open CAN interface socketcan:can0.*allow_sim_fallback"):
        open_stack(options, SETTINGS, SCALING, make_plant)


def test_socketcan_unavailable_falls_back_to_the_plant_loudly(make_plant):
    options = BackendOptions(backend="socketcan", can_channel="can0", allow_sim_fallback=True)
    stack = open_stack(options, SETTINGS, SCALING, make_plant)
    assert stack.backend == "plant" and stack.simulated
    assert "FALLING BACK TO THE SIMULATED PLANT" in stack.fallback_reason
    stack.close()


def test_unknown_backend(make_plant):
    with pytest.raises(BackendError, match="not one of"):
        open_stack(BackendOptions(backend="serial"), SETTINGS, SCALING, make_plant)


def test_no_drive_on_the_bus_fails_configure_after_the_bootup_wait(tmp_path):
    bus = can.Bus(interface="virtual", channel=f"empty-{time.monotonic_ns()}")
    link = CanOpenLink(bus, _eds(), LinkSettings(bootup_timeout=0.2), SCALING)
    link.open()
    try:
        with pytest.raises(LinkError, match="no boot-up"):
            link.configure()
    finally:
        link.close()


def test_drive_with_other_units_is_refused(make_plant):
    options = BackendOptions(backend="sim_can", eds_path=_eds())
    stack = open_stack(options, SETTINGS, DriveScaling(4096, 10.0, 1.27), make_plant)
    try:
        with pytest.raises(LinkError, match=r"0x608F \(position encoder resolution\) reports 131072"):
            stack.link.configure()
    finally:
        stack.close()


def test_plant_backend_across_the_int32_position_wrap(make_plant):
    """The plant backend runs the same master; the position register wraps and is unwrapped."""
    model = DriveModel(make_plant, SCALING, position_offset=(1 << 31) - 20000)
    link = PlantLink(model, SETTINGS)
    link.configure()
    master = DriveMaster(link, SCALING, Supervision(over_speed=10.0), 0.001)
    master.request("enable")
    dynamics = make_plant.dynamics
    angles, now, wrapped = [], 0.0, False
    for _ in range(3000):
        now += 0.001
        torque = dynamics.gravity_torque(model.crank_angle) + 0.3
        out = master.cycle(now, CycleInput(torque=torque, torque_allowed=True, inhibit_flags=0, stop_category=None))
        if out.has_feedback:
            angles.append(out.crank_angle)
        wrapped |= model._sample()[0].position < 0
    assert not master.faults, master.faults.texts()
    assert out.drive_state == DriveState.OPERATION_ENABLED and out.crank_velocity > 0.1
    assert wrapped                                              # the raw register did wrap
    steps = [b - a for a, b in zip(angles, angles[1:])]
    assert min(steps) > -1e-3 and max(steps) < 0.01             # continuous, no 2^32 jump
    offset = SCALING.crank_angle((1 << 31) - 20000)
    # The master reads the TPDO of the previous SYNC: one cycle (~1 ms of motion) behind the model.
    assert angles[-1] - offset == pytest.approx(model.crank_angle, abs=0.002)


def test_brake_holds_the_crank_when_disabled(make_plant):
    model = DriveModel(make_plant, SCALING, initial_crank_angle=0.5)
    for _ in range(500):
        model.sync(0.001)
    assert model.brake_engaged and model.crank_angle == 0.5 and model.crank_velocity == 0.0


def _eds():
    import pathlib
    return str(pathlib.Path(__file__).resolve().parents[3] / "config" / "eds" / "swingboard_drive.eds")
