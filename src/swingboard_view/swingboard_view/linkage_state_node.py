"""``linkage_state_publisher`` node: the linkage's URDF on ``/robot_description`` and its TF on ``/tf``.

What robot_state_publisher does for a tree robot, for the bed's closed four-bar: from each
measured crank angle (the driver's ``/swingboard/joint_states``, joint ``crank_joint``) it asks
swingboard_dynamics for the pose (:func:`swingboard_view.description.link_transforms`) and
publishes the transform of every link of the URDF, stamped with the joint state's own stamp (so
a TF and the BoardState of the same driver cycle carry the same stamp, on sim time too). The same
works while a bag is replayed: ``swingboard-replay`` republishes the joint states.
Every frame, fixed ones too, is on ``/tf`` (nothing on ``/tf_static``): a viewer that joins late
has the whole tree within one period. Parameters: docs/panel-and-live-view.md.
"""
from __future__ import annotations

from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from swingboard_common import names, qos
from swingboard_common.entry import run_node
from swingboard_common.parameters import ParameterSpec, declare_parameters, validate_parameters

from .description import link_transforms, load_linkage_config, urdf

NODE_NAME = "linkage_state_publisher"
TF_TOPIC = names.TF
ROBOT_DESCRIPTION_TOPIC = names.ROBOT_DESCRIPTION
# tf2's dynamic broadcaster QoS.
TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)

SPECS = (
    ParameterSpec("linkage_config", "", "path to the linkage design YAML; empty = swingboard_dynamics "
                  "default_config() (must be the driver's)", read_only=True),
    ParameterSpec("publish_rate", 50.0, "Hz, most TF messages per second of joint-state time "
                  "(0 = one per joint state)", 0.0, 1000.0),
)


def due(stamp_ns: int, last_ns: int | None, rate: float) -> bool:
    """True when a joint state stamped ``stamp_ns`` is to be published after one at ``last_ns``.

    A stamp earlier than the last published one (a replay started again, time reset) publishes.
    """
    if last_ns is None or rate <= 0.0 or stamp_ns < last_ns:
        return True
    return stamp_ns - last_ns >= int(1e9 / rate) - 1


class LinkageStatePublisher(Node):
    """The TF/URDF publisher (see the module docstring)."""

    def __init__(self, context=None, **kwargs):
        super().__init__(NODE_NAME, context=context, **kwargs)
        self.values = declare_parameters(self, SPECS)
        config = load_linkage_config(self.values["linkage_config"])
        from swingboard_dynamics import Linkage

        self.linkage = Linkage(config)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._last_ns: int | None = None
        self._tf_publisher = self.create_publisher(TFMessage, TF_TOPIC, TF_QOS)
        self._description_publisher = self.create_publisher(String, ROBOT_DESCRIPTION_TOPIC, qos.LATCHED)
        self._description_publisher.publish(String(data=urdf(config)))
        # 100 deep (qos.CONTROL): a replay at a higher rate or a scheduling stall loses no joint state
        self.create_subscription(JointState, names.JOINT_STATES, self._on_joint_state, qos.CONTROL)

    def _on_set_parameters(self, parameters):
        from rcl_interfaces.msg import SetParametersResult

        checked = validate_parameters({spec.name: spec for spec in SPECS}, parameters)
        if not checked.successful:     # '' and values by epsilon beyond a range, which rclpy lets through
            return checked
        for parameter in parameters:
            if parameter.name == "publish_rate":
                self.values["publish_rate"] = parameter.value
        return SetParametersResult(successful=True)

    def _on_joint_state(self, message: JointState) -> None:
        if names.CRANK_JOINT not in message.name:
            return
        index = list(message.name).index(names.CRANK_JOINT)
        if index >= len(message.position):
            return
        stamp_ns = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
        if not due(stamp_ns, self._last_ns, self.values["publish_rate"]):
            return
        try:
            transforms = link_transforms(self.linkage, float(message.position[index]))
        except ValueError as error:   # cannot close there: publish nothing rather than a wrong tree
            self.get_logger().warning(f"no TF: {error}", throttle_duration_sec=5.0)
            return
        self._last_ns = stamp_ns
        self._tf_publisher.publish(tf_message(transforms, message.header.stamp))


def tf_message(transforms, stamp) -> TFMessage:
    """A TFMessage of :class:`~swingboard_view.description.Transform` s, all stamped ``stamp``."""
    result = TFMessage()
    for transform in transforms:
        item = TransformStamped()
        item.header.stamp = stamp
        item.header.frame_id = transform.parent
        item.child_frame_id = transform.child
        (item.transform.translation.x, item.transform.translation.y,
         item.transform.translation.z) = transform.translation
        (item.transform.rotation.x, item.transform.rotation.y, item.transform.rotation.z,
         item.transform.rotation.w) = transform.rotation
        result.transforms.append(item)
    return result


def main(args=None) -> int:
    return run_node(LinkageStatePublisher, args=args, lean=True)


if __name__ == "__main__":
    raise SystemExit(main())
