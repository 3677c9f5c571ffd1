"""The controller's safety-relevant parameters are fixed while a session runs: narrowing applies,
widening is refused with the reason (swingboard_common.session_limits).

Before: safety_timeout, max_state_age, setpoint_timeout 0.1 -> 1.0 s, proportional_gain 1e4,
integral_gain 1e5 and torque_rate_limit 1e6 were all accepted during a session.
"""
import pytest
from rclpy.parameter import Parameter
from swingboard_common import names, qos
from swingboard_common.session_limits import FixedLimit, SessionLimits
from swingboard_msgs.msg import SessionStatus

from swingboard_controller.controller_node import ControllerNode

pytestmark = pytest.mark.node

WIDENINGS = [("safety_timeout", 1.0), ("max_state_age", 1.0), ("setpoint_timeout", 1.0),
             ("proportional_gain", 1e4), ("integral_gain", 1e5), ("torque_rate_limit", 1e6),
             ("derivative_gain", 100.0), ("integral_limit", 100.0), ("load_reversal_enabled", False)]


def test_widening_is_refused_during_a_session_narrowing_applies(ros_nodes, spin):
    controller = ros_nodes.node(ControllerNode)
    generator = ros_nodes.node("fake_generator")
    publisher = generator.create_publisher(SessionStatus, names.SESSION_STATUS, qos.LATCHED)
    executor = ros_nodes.executor(controller, generator)
    publisher.publish(SessionStatus(state=SessionStatus.STATE_RUNNING))
    assert spin(executor, lambda: controller._session_limits.session_running, 30.0)
    for name, value in WIDENINGS:
        before = controller.get_parameter(name).value
        result = controller.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, f"{name} -> {value} accepted during a session"
        assert "widening" in result.reason and name in result.reason and "RUNNING" in result.reason
        assert controller.get_parameter(name).value == before
    # one widening in an atomic set refuses the whole set
    result = controller.set_parameters_atomically([Parameter("safety_timeout", value=0.05),
                                                   Parameter("proportional_gain", value=1e3)])
    assert not result.successful and controller.get_parameter("safety_timeout").value == 0.1
    for name, value in (("safety_timeout", 0.05), ("proportional_gain", 30.0), ("torque_rate_limit", 500.0)):
        result = controller.set_parameters([Parameter(name, value=value)])[0]
        assert result.successful, result.reason
    publisher.publish(SessionStatus(state=SessionStatus.STATE_IDLE))
    assert spin(executor, lambda: not controller._session_limits.session_running, 30.0)
    assert controller.set_parameters([Parameter("safety_timeout", value=0.2)])[0].successful


def test_zero_torque_limit_is_the_widest():
    limits = SessionLimits([FixedLimit("torque_limit", zero_is_widest=True)])
    limits.observe_session(SessionStatus.STATE_PAUSED)
    assert limits.refusal({"torque_limit": 20.0}, {"torque_limit": 0.0})
    assert limits.refusal({"torque_limit": 0.0}, {"torque_limit": 20.0}) is None
    assert limits.refusal({"torque_limit": 20.0}, {"torque_limit": 10.0}) is None
