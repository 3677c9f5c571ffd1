"""Safety monitor and driver as processes (driver on its simulated-plant backend: CiA 402 master,
command gate and emulated drive state machine without CAN):
an e-stop ends in zero driver torque within a bound; killing the monitor ends the driver's torque.

The test node stands in for the controller and generator: it holds the board with a feed-forward
plus PD torque at 200 Hz and publishes the measured position as the setpoint.
"""
import os
import pathlib
import signal
import sys
import time

import pytest

from swingboard_common import names, qos
from swingboard_msgs.msg import BoardState, SafetyStatus, TherapySetpoint, TorqueCommand
from swingboard_msgs.srv import Command

pytestmark = [pytest.mark.node, pytest.mark.slow]

REPO = pathlib.Path(os.environ.get("SWINGBOARD_ROOT", pathlib.Path(__file__).resolve().parents[3]))
BIN = pathlib.Path(sys.executable).parent
# Bounds are liveness bounds (the machine is shared and noisy), not performance figures.
TORQUE_OFF_BOUND = 1.0  # s


class StandIn:
    """Holds the crank where it started (feed-forward + PD) and mirrors it as the setpoint."""

    def __init__(self, node):
        from swingboard_dynamics import Linkage, LinkageDynamics, default_config

        config = default_config()
        self.linkage, self.dynamics = Linkage(config), LinkageDynamics(config)
        self.node = node
        self.board = None
        self.status = None
        self.hold_angle = None
        self.history = []  # (monotonic time, BoardState)
        self.statuses = []  # (monotonic time, SafetyStatus)
        node.create_subscription(BoardState, names.BOARD_STATE, self._on_board, qos.CONTROL)
        node.create_subscription(SafetyStatus, names.SAFETY_STATUS, self._on_status, qos.STATUS)
        self.torque = node.create_publisher(TorqueCommand, names.TORQUE_COMMAND, qos.CONTROL)
        self.setpoint = node.create_publisher(TherapySetpoint, names.SETPOINT, qos.CONTROL)
        node.create_timer(0.005, self._tick)

    def _on_board(self, message):
        self.board = message
        self.history.append((time.monotonic(), message))
        del self.history[:-5000]
        if self.hold_angle is None:
            self.hold_angle = message.crank_angle

    def _on_status(self, message):
        self.status = message
        self.statuses.append((time.monotonic(), message))

    def _tick(self):
        if self.board is None:
            return
        q, qd = self.board.crank_angle, self.board.crank_velocity
        stamp = self.node.get_clock().now().to_msg()
        torque = self.dynamics.feedforward_torque(q, 0.0, 0.0) + 20.0 * (self.hold_angle - q) - 1.0 * qd
        command = TorqueCommand(torque=torque, feedforward_torque=torque, source="test/stand_in")
        command.header.stamp = stamp
        setpoint = TherapySetpoint(crank_angle=q, board_angle=float(self.linkage.board_angle(q)))
        setpoint.header.stamp = stamp
        self.torque.publish(command)
        self.setpoint.publish(setpoint)

    def giving_torque(self):
        board = self.board
        return (board is not None and board.drive_state == BoardState.DRIVE_OPERATION_ENABLED
                and board.inhibit_flags == 0 and abs(board.commanded_torque) > 0.1)

    def torque_off_since(self, start):
        """First board state after ``start`` with zero applied torque and the safety inhibit set."""
        for received, board in self.history:
            if received >= start and board.commanded_torque == 0.0 and \
                    board.inhibit_flags & BoardState.INHIBIT_SAFETY_NOT_OK:
                return received, board
        return None


@pytest.fixture
def system(processes, ros_nodes, spin):
    monitor = processes.start([str(BIN / "safety_monitor"), "--ros-args", "--params-file",
                               str(REPO / "config" / "safety_monitor.yaml"), "-p", "board_state_timeout:=0.2",
                               "-p", "setpoint_timeout:=0.5", "-p", "torque_command_timeout:=0.2",
                               "-p", "max_monitor_gap:=0.2"],
                              name="safety_monitor")
    driver = processes.start([str(BIN / "driver"), "--ros-args", "--params-file",
                              str(REPO / "src" / "swingboard_driver" / "config" / "driver.yaml"),
                              "-p", "autostart:=true", "-p", "command_timeout:=0.1",
                              # The plant backend: the same master, command gate and CiA 402 drive
                              # state machine (quick stop, brake) without CAN, whose deadlines a
                              # loaded shared machine misses (the driver's own tests cover CAN).
                              "-p", "backend:=plant"], name="driver")
    node = ros_nodes.node("safety_driver_test")
    stand_in = StandIn(node)
    executor = ros_nodes.executor(node)
    logs = lambda: "\n".join(pathlib.Path(p.log_path).read_text()[-1500:] for p in (monitor, driver))  # noqa: E731
    ready = lambda: (stand_in.giving_torque() and stand_in.status is not None  # noqa: E731
                     and stand_in.status.level == SafetyStatus.LEVEL_OK)
    assert spin(executor, ready, 60.0), (stand_in.board, stand_in.status, logs())
    return monitor, driver, node, stand_in, executor, logs


def test_emergency_stop_ends_the_drivers_torque_within_a_bound(system, spin):
    monitor, driver, node, stand_in, executor, logs = system
    client = node.create_client(Command, names.EMERGENCY_STOP)
    assert spin(executor, client.service_is_ready, 10.0)
    start = time.monotonic()
    future = client.call_async(Command.Request(reason="cross-node test"))
    assert spin(executor, lambda: stand_in.torque_off_since(start) is not None, 5.0), logs()
    off_at, board = stand_in.torque_off_since(start)
    print(f"e-stop call -> driver torque off: {(off_at - start) * 1e3:.1f} ms")
    assert off_at - start < TORQUE_OFF_BOUND
    assert spin(executor, future.done, 5.0) and future.result().success
    stops = lambda: [m for t, m in stand_in.statuses if t >= start and m.level == SafetyStatus.LEVEL_STOP]  # noqa: E731
    assert spin(executor, lambda: bool(stops()), 5.0), logs()
    first_stop = stops()[0]
    assert first_stop.stop_category == SafetyStatus.STOP_CATEGORY_1 and first_stop.latched
    assert [f.code for f in first_stop.active_faults] == [501], [(f.code, f.text) for f in first_stop.active_faults]
    assert stand_in.status.level == SafetyStatus.LEVEL_STOP and stand_in.status.latched
    assert 501 in {f.code for f in stand_in.status.active_faults}
    # Category 1: the drive ramps (Quick stop active) or is already disabled, never keeps torque.
    assert board.drive_state != BoardState.DRIVE_OPERATION_ENABLED or board.commanded_torque == 0.0
    spin(executor, lambda: False, 0.5)
    assert not stand_in.giving_torque()


def test_killing_the_monitor_process_ends_the_drivers_torque(system, spin, processes):
    monitor, driver, node, stand_in, executor, logs = system
    start = time.monotonic()
    os.kill(monitor.pid, signal.SIGKILL)
    assert spin(executor, lambda: stand_in.torque_off_since(start) is not None, 5.0), logs()
    off_at, _ = stand_in.torque_off_since(start)
    print(f"monitor killed -> driver torque off: {(off_at - start) * 1e3:.1f} ms")
    assert off_at - start < TORQUE_OFF_BOUND
    spin(executor, lambda: False, 0.5)
    assert not stand_in.giving_torque() and driver.poll() is None
