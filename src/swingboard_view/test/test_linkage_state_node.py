"""linkage_state_publisher in-process: joint states in, URDF and TF out, E where the dynamics put it."""
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from swingboard_common import names, qos
from swingboard_dynamics import Linkage, default_config
from swingboard_view.description import BOARD_POINT, frame_in
from swingboard_view.linkage_state_node import LinkageStatePublisher, due

pytestmark = pytest.mark.node


def test_due_thins_by_stamp_and_restarts_on_a_stamp_going_back():
    assert due(0, None, 50.0)
    assert not due(10_000_000, 0, 50.0)
    assert due(20_000_000, 0, 50.0)
    assert due(5, 20_000_000, 50.0)          # replay started again
    assert due(1, 0, 0.0)                    # 0 = every joint state


def _joint_state(crank_angle, stamp_ns):
    message = JointState()
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    message.name = [names.CRANK_JOINT]
    message.position = [crank_angle]
    message.velocity = [0.0]
    message.effort = [0.0]
    return message


def test_publishes_urdf_and_tf_of_every_joint_state_stamped_as_it(ros_nodes, spin):
    node = ros_nodes.node(LinkageStatePublisher, parameter_overrides=[])
    probe = ros_nodes.node("probe")
    received, descriptions = [], []
    probe.create_subscription(TFMessage, "/tf", received.append, 10)
    probe.create_subscription(String, "/robot_description", descriptions.append,
                              QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                         durability=DurabilityPolicy.TRANSIENT_LOCAL))
    publisher = probe.create_publisher(JointState, names.JOINT_STATES, qos.CONTROL)
    executor = ros_nodes.executor(node, probe)
    assert spin(executor, lambda: descriptions and publisher.get_subscription_count() > 0, 10.0)
    assert "<robot name=\"swingboard\">" in descriptions[0].data
    angles = [0.2, 0.25, 1.7]     # stamps 0, 10 ms, 40 ms: the 10 ms one is thinned out at 50 Hz
    for angle, stamp in zip(angles, [1_000_000_000, 1_010_000_000, 1_040_000_000]):
        publisher.publish(_joint_state(angle, stamp))
        spin(executor, lambda: False, 0.1)
    assert spin(executor, lambda: len(received) >= 2, 5.0)
    spin(executor, lambda: False, 0.3)
    assert [m.transforms[0].header.stamp.nanosec for m in received] == [0, 40_000_000]
    linkage = Linkage(default_config())
    for message, angle in zip(received, [0.2, 1.7]):
        (x, y, z), _ = frame_in([_plain(t) for t in message.transforms], BOARD_POINT)
        position, _, _ = linkage.board_point_motion(angle, 0.0, 0.0)
        assert abs(x - position[0]) <= 1e-9 and abs(y - position[1]) <= 1e-9 and abs(z) <= 1e-9


def _plain(transform):
    from swingboard_view.description import Transform

    t, r = transform.transform.translation, transform.transform.rotation
    return Transform(transform.header.frame_id, transform.child_frame_id, (t.x, t.y, t.z), (r.x, r.y, r.z, r.w))
