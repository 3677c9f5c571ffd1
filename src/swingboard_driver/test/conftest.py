"""Fixtures of the driver tests: the real master over a python-can virtual bus to the emulated
drive (swingboard_dynamics.Plant), cycled by the real cyclic thread (``sim_bed``), or a configured
stack of master and emulated drive built from two drive descriptions (``sim_stack``).

Test modules do not import this file (the repo root has a conftest.py too): what they share is
reached through the fixtures, e.g. ``bed.wait_for``."""
from __future__ import annotations

import pathlib
import time
from dataclasses import replace

import pytest

from swingboard_driver.backends import BackendOptions, dynamics_plant_factory, open_stack
from swingboard_driver.can_link import LinkError, LinkSettings
from swingboard_driver.cia402 import DriveState
from swingboard_driver.cyclic import CyclicRunner
from swingboard_driver.master import CycleInput, DriveMaster, Supervision
from swingboard_driver.pdo import NMT_OPERATIONAL
from swingboard_driver.units import DriveScaling

REPO = pathlib.Path(__file__).resolve().parents[3]
EDS = str(REPO / "config" / "eds" / "swingboard_drive.eds")
SCALING = DriveScaling(131072, 10.0, 1.27)
# The 1 kHz threads run SCHED_FIFO as on the bed (the shared 2-core host otherwise starves them
# for tens of ms); without the privilege they run normally and tests still hold (liveness bounds).
REALTIME_PRIORITY = 20
# Deadlines generous enough that the host's stalls (up to ~0.2 s measured) do not trip them in
# tests that are not about them; injected faults are total losses and still trip them.
TEST_LINK = dict(rpdo_deadline=0.5, heartbeat_timeout_factor=10.0)
TEST_LIMITS = dict(stale_fault_cycles=500, heartbeat_timeout=0.5)


def wait_for(predicate, timeout=2.0, step=0.002):
    """Poll ``predicate`` until true or ``timeout`` s (a liveness bound, not a timing assertion)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return bool(predicate())


class SimBed:
    """Master + emulated drive over sim_can (or the plant backend), with test-controlled inputs."""

    def __init__(self, backend="sim_can", limits=None, settings=None, initial_crank_angle=0.0,
                 realtime_priority=REALTIME_PRIORITY, description=None):
        self.make_plant = dynamics_plant_factory("", -1.0, 0.0)
        self.dynamics = self.make_plant.dynamics
        self.scaling = description.scaling() if description else SCALING
        node_id = dict(drive_node_id=description.node_id) if description else {}
        self.settings = settings or LinkSettings(max_torque_per_mille=abs(self.scaling.torque_per_mille(38.0)),
                                                 **node_id, **TEST_LINK)
        options = BackendOptions(backend=backend, eds_path=description.eds_path if description else EDS,
                                 initial_crank_angle=initial_crank_angle, realtime_priority=realtime_priority,
                                 **({"description": description} if description else {}))
        self.stack = open_stack(options, self.settings, self.scaling, self.make_plant)
        try:
            self.stack.link.configure()
        except Exception:
            self.stack.close()
            raise
        supervision = Supervision(**{**TEST_LIMITS, **(limits or {})})
        self.master = DriveMaster(self.stack.link, self.scaling, supervision, self.settings.cycle_period)
        self.inputs = CycleInput(torque=0.0, torque_allowed=True, inhibit_flags=0, stop_category=None)
        self.outputs = []
        self.runner = CyclicRunner(self._step, self.settings.cycle_period, realtime_priority=realtime_priority)
        self.runner.start()

    def _step(self, now):
        output = self.master.cycle(now, self.inputs)
        self.outputs.append(output)

    @staticmethod
    def wait_for(predicate, timeout=2.0, step=0.002):
        """:func:`wait_for`, for the test modules (which do not import this file)."""
        return wait_for(predicate, timeout, step)

    @property
    def emulator(self):
        return self.stack.emulator

    @property
    def drive(self):
        """The emulated drive's model (state, applied torque, brake)."""
        return self.stack.emulator.model if self.stack.emulator else self.stack.link.model

    @property
    def output(self):
        return self.master.last_output

    def hold_torque(self):
        """Gravity-compensating torque at the current crank angle (N*m)."""
        return self.dynamics.gravity_torque(self.drive.crank_angle)

    def command(self, torque):
        self.inputs = replace(self.inputs, torque=torque)

    def enable(self, torque=None):
        ok, message = self.master.request("enable").result(1.0)
        assert ok, message
        self.command(self.hold_torque() if torque is None else torque)
        assert wait_for(lambda: self.drive.state == DriveState.OPERATION_ENABLED and self.output.commanded_torque != 0.0), \
            f"not enabled: {self.drive.state}, faults {self.master.faults.texts()}"

    def describe(self):
        """State for assertion messages: drive, emulator error code, latched faults."""
        return (f"drive {self.drive.state.name} error 0x{self.drive.error_code:04X} causes "
                f"{sorted(hex(c) for c in self.drive.fault_causes)}; master faults {self.master.faults.texts()}")

    def recover(self):
        return self.master.request("recover").result(3.0)

    def close(self):
        self.runner.stop()
        self.stack.close()


@pytest.fixture
def sim_bed():
    beds = []

    def make(**kwargs):
        bed = SimBed(**kwargs)
        beds.append(bed)
        return bed
    yield make
    for bed in beds:
        bed.close()


def configure_stack(master, drive):
    """The master configured from the description ``master`` against an emulated drive built from
    ``drive``, over sim_can. Returns (link error text or None, stack) and checks a failed drive
    stayed pre-operational and disabled."""
    options = BackendOptions(backend="sim_can", eds_path=master.eds_path, description=master,
                             emulated_description=drive)
    settings = LinkSettings(drive_node_id=master.node_id, **TEST_LINK)
    stack = open_stack(options, settings, master.scaling(), dynamics_plant_factory("", -1.0, 0.0))
    try:
        stack.link.configure()
    except LinkError as error:
        assert stack.emulator.nmt_state != NMT_OPERATIONAL            # never started ...
        assert stack.emulator.model.state == DriveState.SWITCH_ON_DISABLED   # ... never enabled
        return str(error), stack
    return None, stack


@pytest.fixture
def sim_stack():
    """``sim_stack(master_description, drive_description)`` -> :func:`configure_stack`'s
    (error, stack); every stack is closed at teardown."""
    opened = []

    def run(master, drive):
        error, stack = configure_stack(master, drive)
        opened.append(stack)
        return error, stack
    yield run
    for stack in opened:
        stack.close()
