"""The driver's TorqueCommand intake: a NaN command zeroes torque at once; a command stamped far
in the future is not applied and does not block the good ones after it.

Before: the driver dropped a NaN command, so the previous command stayed fresh and was applied.
"""
import math
import time

import pytest
from swingboard_msgs.msg import TorqueCommand

from swingboard_driver.command_gate import CommandGate, GateSettings
from swingboard_driver.driver_node import DriverNode
from swingboard_driver.master import INHIBIT_TORQUE_OFF

pytestmark = pytest.mark.node


def _command(torque, stamp):
    message = TorqueCommand(torque=torque)
    message.header.stamp.sec, nanosec = divmod(int(stamp * 1e9), 1_000_000_000)
    message.header.stamp.nanosec = nanosec
    return message


def test_a_nan_command_zeroes_torque_instead_of_keeping_the_previous_one(ros_nodes):
    driver = ros_nodes.node(DriverNode)
    driver._gate = CommandGate(GateSettings(command_timeout=1.0, safety_timeout=1.0))
    driver._on_torque_command(_command(3.0, time.time()))
    now = time.monotonic()
    assert driver._gate.evaluate(now, time.time()).torque == 3.0
    driver._on_torque_command(_command(math.nan, time.time()))
    result = driver._gate.evaluate(time.monotonic(), time.time())
    assert result.torque == 0.0 and not result.torque_allowed
    assert result.inhibit_flags & INHIBIT_TORQUE_OFF


def test_a_future_command_is_not_applied_and_does_not_poison_the_next():
    gate = CommandGate(GateSettings(command_timeout=0.02))
    now, wall = 100.0, 5000.0
    gate.update_command(2.0, now, wall + 3600.0)          # stamped an hour ahead
    assert gate.evaluate(now, wall).torque == 0.0
    gate.update_command(1.5, now + 0.001, wall + 0.001)
    assert gate.evaluate(now + 0.001, wall + 0.001).torque == 1.5
    gate.update_command(math.inf, now + 0.002, wall + 0.002)
    assert gate.evaluate(now + 0.002, wall + 0.002).torque == 0.0
