"""``foxglove_bridge`` node: the bed's topics live in Foxglove, over the Foxglove WebSocket protocol.

A WebSocket server of the ``foxglove-sdk`` package (bound to ``host``, 127.0.0.1 by default)
advertises one channel per wanted ROS topic on the graph (``topics``: names or glob patterns),
with the type's ``ros2msg`` definition as schema (the same text rosbag2 stores in MCAP,
:func:`swingboard_recorder.definitions.full_definition`) and ``cdr`` messages: the serialized
ROS message is passed on untouched (raw subscription, no decoding), so Foxglove decodes exactly
what was on the wire. ``max_rate`` thins each topic to at most that many messages per second of
the node's clock (a 1 kHz board state needs no more than a screen's rate); latched topics
(``/robot_description``) are sent again when a client subscribes. Messages go out only while a
client listens. Parameters: docs/panel-and-live-view.md.
"""
from __future__ import annotations

import fnmatch
import importlib
import threading

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from swingboard_common import names
from swingboard_common.entry import run_node
from swingboard_common.parameters import ParameterSpec, declare_parameters, validate_parameters

NODE_NAME = "foxglove_bridge"
LOOPBACK = ("127.0.0.1", "localhost", "::1")
DEFAULT_TOPICS = [names.NAMESPACE + "/*", names.TF, names.ROBOT_DESCRIPTION, names.DIAGNOSTICS]

SPECS = (
    ParameterSpec("host", "127.0.0.1", "address the WebSocket server binds (loopback by default; "
                  "another address makes the bed's data readable from the network)", read_only=True),
    ParameterSpec("port", 8765, "TCP port of the WebSocket server (0 = any free port, logged)", 0, 65535,
                  read_only=True),
    ParameterSpec("topics", DEFAULT_TOPICS, "topics to stream: names or glob patterns (fnmatch)",
                  read_only=True),
    ParameterSpec("max_rate", 50.0, "Hz, most messages per second forwarded per topic (0 = every "
                  "message)", 0.0, 10000.0),
    ParameterSpec("discovery_period", 1.0, "s between looks at the ROS graph for new topics", 0.05, 60.0,
                  read_only=True),
)


def message_class(type_name: str):
    """The Python message class of ``pkg/msg/Type``."""
    package, namespace, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{namespace}"), name)


def wanted(topic: str, patterns) -> bool:
    """True when ``topic`` matches one of the glob ``patterns``."""
    return any(fnmatch.fnmatchcase(topic, pattern) for pattern in patterns)


class Throttle:
    """At most ``rate`` messages per second of a clock given in ns (0 = all)."""

    def __init__(self, rate: float):
        self.rate = rate
        self._last: int | None = None

    def take(self, now_ns: int) -> bool:
        """True when a message arriving at ``now_ns`` is to be forwarded."""
        if self.rate <= 0.0 or self._last is None or now_ns < self._last \
                or now_ns - self._last >= int(1e9 / self.rate):
            self._last = now_ns
            return True
        return False


def subscription_qos(offers) -> QoSProfile:
    """Reliable/transient-local only when every publisher offers it (else nothing would match)."""
    profiles = [offer.qos_profile for offer in offers]
    reliable = bool(profiles) and all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = bool(profiles) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class _Listener:
    """foxglove ServerListener: notes which latched topics a client just subscribed to."""

    def __init__(self, bridge: "FoxgloveBridge"):
        self._bridge = bridge

    def on_subscribe(self, client, channel) -> None:
        with self._bridge.lock:
            self._bridge.resend.add(channel.topic)

    def on_unsubscribe(self, client, channel) -> None:
        pass


class FoxgloveBridge(Node):
    """The Foxglove WebSocket server on the graph (see the module docstring)."""

    def __init__(self, context=None, **kwargs):
        super().__init__(NODE_NAME, context=context, **kwargs)
        import foxglove

        from swingboard_recorder.definitions import full_definition

        self._foxglove = foxglove
        self._definition = full_definition
        self.values = declare_parameters(self, SPECS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.lock = threading.Lock()
        self.resend: set[str] = set()
        self._channels: dict[str, object] = {}
        self._throttles: dict[str, Throttle] = {}
        self._latched: dict[str, bytes] = {}
        self._refused: set[str] = set()
        self._subscriptions = []
        self.server = foxglove.start_server(name="swingboard", host=self.values["host"],
                                            port=self.values["port"], server_listener=_Listener(self))
        self.port = self.server.port
        where = "" if self.values["host"] in LOOPBACK else " (not loopback: reachable from the network)"
        self.get_logger().info(f"Foxglove WebSocket server on ws://{self.values['host']}:{self.port}{where}")
        self.discover()
        self.create_timer(self.values["discovery_period"], self.discover)
        self.create_timer(0.25, self._resend_latched)

    def _on_set_parameters(self, parameters):
        from rcl_interfaces.msg import SetParametersResult

        checked = validate_parameters({spec.name: spec for spec in SPECS}, parameters)
        if not checked.successful:     # '' and values by epsilon beyond a range, which rclpy lets through
            return checked
        for parameter in parameters:
            if parameter.name == "max_rate":
                for throttle in self._throttles.values():
                    throttle.rate = parameter.value
        return SetParametersResult(successful=True)

    def discover(self) -> None:
        """Advertise and subscribe every new wanted topic on the graph."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._channels or topic in self._refused or not wanted(topic, self.values["topics"]):
                continue
            offers = self.get_publishers_info_by_topic(topic)
            if not offers:
                continue
            if len(types) != 1:
                self._refuse(topic, f"has several types ({', '.join(types)})")
                continue
            try:
                msg_type = message_class(types[0])
                schema = self._foxglove.Schema(name=types[0], encoding="ros2msg",
                                               data=self._definition(types[0]).encode())
            except (LookupError, ImportError, AttributeError, ValueError) as error:
                self._refuse(topic, f"type {types[0]}: {error}")
                continue
            qos = subscription_qos(offers)
            channel = self._foxglove.Channel(topic, schema=schema, message_encoding="cdr")
            self._channels[topic] = channel
            self._throttles[topic] = Throttle(self.values["max_rate"])
            latched = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
            self._subscriptions.append(self.create_subscription(
                msg_type, topic, lambda data, t=topic, keep=latched: self._forward(t, data, keep), qos, raw=True))
            self.get_logger().info(f"streaming {topic} ({types[0]})")

    def _refuse(self, topic: str, reason: str) -> None:
        self._refused.add(topic)
        self.get_logger().error(f"not streaming {topic}: {reason}")

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _forward(self, topic: str, data: bytes, latched: bool) -> None:
        if latched:
            self._latched[topic] = data
        channel = self._channels[topic]
        if not channel.has_sinks():
            return
        now = self._now_ns()
        if latched or self._throttles[topic].take(now):
            channel.log(data, log_time=now)

    def _resend_latched(self) -> None:
        with self.lock:
            topics, self.resend = self.resend, set()
        for topic in topics:
            if topic in self._latched:
                self._channels[topic].log(self._latched[topic], log_time=self._now_ns())

    def destroy_node(self):
        self.server.stop()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(FoxgloveBridge, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
