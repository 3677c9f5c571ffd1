"""The drive's own limits as the last line, with the real driver node: the controller replaced by a
rogue publisher of TorqueCommand (a wrong torque, or a wrong target) while a safety publisher keeps
saying OK. The driver runs on sim_can (the real CiA 402 master over a python-can virtual bus to the
emulated drive) with the drive's software position limits 0x607D from the session's board envelope
plus a margin; the board must end inside the envelope plus that margin plus a stated stopping
margin, at rest, stopped by the driver (the drive's own limits or loops, or the master's
over-speed quick stop), in CSP and in CST. Bounds are liveness bounds (wall time), not timing assertions."""
from __future__ import annotations

import math

import pytest
from rclpy.parameter import Parameter
from swingboard_common import names, qos
from swingboard_msgs.msg import BoardState, SafetyStatus, TorqueCommand

from swingboard_driver.backends import dynamics_plant_factory
from swingboard_driver.board import crank_limits_for_board_envelope
from swingboard_driver.driver_node import DriverNode
from swingboard_driver.drive_model import EMCY_FOLLOWING_ERROR, EMCY_OVER_SPEED, EMCY_POSITION_LIMIT

pytestmark = pytest.mark.node
DYNAMICS = dynamics_plant_factory("", -1.0, 0.0).dynamics
LINKAGE = DYNAMICS.linkage
FLEXION_DEG, EXTENSION_DEG = 20.0, 22.0          # the shipped session range
LIMIT_MARGIN_DEG = 2.0                           # 0x607D: the envelope + 2 deg
STOP_MARGIN_DEG = 1.0                            # stated: the board stops within 1 deg more
START = LINKAGE.crank_angle_for_board_angle(0.0, "forward")
LOW, HIGH = crank_limits_for_board_envelope(LINKAGE, START, math.radians(FLEXION_DEG + LIMIT_MARGIN_DEG),
                                            math.radians(EXTENSION_DEG + LIMIT_MARGIN_DEG))


class Rogue:
    """The driver node, a safety publisher saying OK at 100 Hz and a rogue controller at 250 Hz."""

    def __init__(self, ros_nodes, mode, command):
        values = dict(drive_mode=mode, autostart=True, initial_crank_angle=START,
                      board_limit_flexion_deg=FLEXION_DEG + LIMIT_MARGIN_DEG,
                      board_limit_extension_deg=EXTENSION_DEG + LIMIT_MARGIN_DEG,
                      # generous deadlines for this shared host: the test is about motion limits
                      rpdo_deadline=0.5, heartbeat_timeout_factor=10.0, stale_fault_cycles=500,
                      realtime_priority=20, joint_state_decimation=10)
        self.driver = ros_nodes.node(DriverNode, parameter_overrides=[Parameter(k, value=v) for k, v in values.items()])
        self.node = ros_nodes.node("rogue_controller")
        self.executor = ros_nodes.executor(self.driver, self.node)
        self.board: list[BoardState] = []
        self.command = command
        self.sequence = 0
        self.node.create_subscription(BoardState, names.BOARD_STATE, self.board.append, qos.CONTROL)
        self.safety_pub = self.node.create_publisher(SafetyStatus, names.SAFETY_STATUS, qos.STATUS)
        self.torque_pub = self.node.create_publisher(TorqueCommand, names.TORQUE_COMMAND, qos.CONTROL)
        self.node.create_timer(0.01, self._safety)
        self.node.create_timer(0.004, self._torque)

    def _safety(self):
        self.sequence += 1
        msg = SafetyStatus(level=SafetyStatus.LEVEL_OK, stop_category=SafetyStatus.STOP_CATEGORY_NONE,
                           sequence=self.sequence)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.safety_pub.publish(msg)

    def _torque(self):
        if not self.board:
            return
        torque, target, velocity = self.command(self.board[-1])
        msg = TorqueCommand(torque=torque, crank_angle_target=target, crank_velocity_feedforward=velocity,
                            source="test/rogue")
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.torque_pub.publish(msg)


def wrong_torque(sign):
    """The full torque one way; its target the measured crank angle (it follows the board)."""
    return lambda b: (sign * 34.0, b.crank_angle, 0.0)


def wrong_target(sign):
    """A target 0.1 rad ahead of the crank, drifting at 1 rad/s, with the holding torque."""
    return lambda b: (DYNAMICS.gravity_torque(b.crank_angle), b.crank_angle + sign * 0.1, sign * 1.0)


@pytest.mark.parametrize("mode, make_command", [("cst", wrong_torque), ("csp", wrong_target),
                                                ("csp", wrong_torque)])
@pytest.mark.parametrize("sign", [1, -1])
def test_a_rogue_controller_is_stopped_by_the_drive_inside_the_envelope(ros_nodes, spin, mode, make_command, sign):
    bed = Rogue(ros_nodes, mode, make_command(sign))
    enabled = lambda: any(b.drive_state == BoardState.DRIVE_OPERATION_ENABLED and b.commanded_torque != 0.0
                          for b in bed.board)
    assert spin(bed.executor, enabled, 30.0), "the drive never gave the rogue's torque"
    start = next(i for i, b in enumerate(bed.board) if b.drive_state == BoardState.DRIVE_OPERATION_ENABLED)

    def at_rest_for_a_while():
        recent = bed.board[start:][-500:]
        return len(bed.board) - start > 1500 and len(recent) == 500 and \
            max(abs(b.crank_velocity) for b in recent) < 0.01
    assert spin(bed.executor, at_rest_for_a_while, 60.0), "the board never came to rest"
    boards = [math.degrees(b.board_angle) for b in bed.board[start:]]
    low = -EXTENSION_DEG - LIMIT_MARGIN_DEG - STOP_MARGIN_DEG
    high = FLEXION_DEG + LIMIT_MARGIN_DEG + STOP_MARGIN_DEG
    assert low < min(boards) and max(boards) < high, (min(boards), max(boards))
    last = bed.board[-1]
    drive_limit = last.last_emcy_code in (EMCY_POSITION_LIMIT, EMCY_OVER_SPEED, EMCY_FOLLOWING_ERROR)
    if last.drive_state == BoardState.DRIVE_OPERATION_ENABLED:
        # CSP only: the drive's loops hold the crank, at 0x607D where the rogue's target lies beyond it.
        assert mode == "csp" and last.fault_flags == 0
        limit = HIGH if sign > 0 else LOW
        if (last.crank_angle_target - limit) * sign > 0:
            assert last.crank_angle == pytest.approx(limit, abs=0.01)
    else:
        # Stopped with the brake by the drive's own limit (position, speed, following error) or by
        # the master's over-speed quick stop, whichever came first (test_runaway.py shows the drive's
        # limits alone suffice).
        assert drive_limit or last.fault_flags & BoardState.FAULT_OVER_SPEED, \
            (hex(last.last_emcy_code), last.fault_flags)
