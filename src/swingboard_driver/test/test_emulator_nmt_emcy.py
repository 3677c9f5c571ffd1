"""The emulated drive's EMCY service follows its NMT state (CiA 301): no EMCY in Stopped, EMCYs in
Pre-operational and Operational. Before: an NMT stop of a powered drive with 0x6007 = 1 sent EMCY
0x8100 from Stopped, and so did every fault raised while Stopped.

Real frames on the python-can virtual bus of a sim_can bed, seen by a second bus handle on the
same channel (as a CAN analyser would see them)."""
import time

import can
import pytest

from swingboard_driver.cia402 import DriveState
from swingboard_driver.pdo import EMCY_BASE, HEARTBEAT_BASE, NMT_PRE_OPERATIONAL, NMT_STOPPED


class Analyser:
    """Every frame on the bed's virtual channel from the moment it is opened."""

    def __init__(self, bed):
        self.bus = can.Bus(interface="virtual", channel=bed.emulator.bus.channel_id, receive_own_messages=False)
        self.frames = []

    def take(self, seconds):
        """Collect frames for ``seconds`` of wall time; returns all frames so far."""
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            message = self.bus.recv(timeout=min(left, 0.05))
            if message is not None:
                self.frames.append(message)
        return self.frames

    def emcys(self, node_id):
        return [bytes(m.data) for m in self.frames if m.arbitration_id == EMCY_BASE + node_id]

    def close(self):
        self.bus.shutdown()


@pytest.fixture
def analysed(sim_bed):
    opened = []

    def make(**kwargs):
        bed = sim_bed(**kwargs)
        analyser = Analyser(bed)
        opened.append(analyser)
        return bed, analyser
    yield make
    for analyser in opened:
        analyser.close()


def test_an_nmt_stop_of_a_powered_drive_faults_it_without_an_emcy(analysed):
    bed, analyser = analysed()
    bed.enable()
    node = bed.emulator.node_id
    analyser.take(0.05)
    analyser.frames.clear()
    bed.stack.link.node.nmt.send_command(0x02)                  # NMT stop, 0x6007 = 1
    assert bed.wait_for(lambda: bed.drive.state in (DriveState.FAULT_REACTION_ACTIVE, DriveState.FAULT)), bed.describe()
    assert bed.drive.error_code == 0x8100 and bed.emulator.nmt_state == NMT_STOPPED
    bed.emulator.inject_emcy(0x2310)                           # a fault while Stopped: no EMCY either
    analyser.take(0.3)
    heartbeats = [m for m in analyser.frames if m.arbitration_id == HEARTBEAT_BASE + node]
    assert heartbeats and all(m.data[0] == NMT_STOPPED for m in heartbeats[1:])   # it is Stopped
    assert analyser.emcys(node) == [], [e.hex() for e in analyser.emcys(node)]
    assert bed.drive.error_code == 0x2310                      # raised all the same (0x603F)


def test_emcy_is_sent_in_pre_operational(analysed):
    bed, analyser = analysed()
    bed.enable()
    node = bed.emulator.node_id
    bed.stack.link.node.nmt.send_command(0x80)                  # NMT pre-operational, 0x6007 = 1
    assert bed.wait_for(lambda: bed.emulator.nmt_state == NMT_PRE_OPERATIONAL)
    analyser.take(0.3)
    codes = [int.from_bytes(data[:2], "little") for data in analyser.emcys(node)]
    assert 0x8100 in codes, codes                               # the 0x6007 fault, with its EMCY
