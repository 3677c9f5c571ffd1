"""Session recorder node: every configured topic, as serialized CDR, into a rosbag2-layout MCAP bag.

A thin rclpy shell around :mod:`swingboard_recorder.bag_writer`: it polls the ROS graph for
topics matching ``topics`` (glob patterns), subscribes to each with ``raw=True`` (no
deserialization) using the recorder QoS adapted to what the publishers offer, and hands
``(topic, bytes, receive time)`` to the background writer thread. It also snapshots the
parameters of the swingboard nodes (standard ListParameters/GetParameters services) into MCAP
metadata records ``swingboard/parameters/<node>``, so a bag describes the session settings.
"""
from __future__ import annotations

import datetime
import fnmatch
import importlib
import json
import pathlib
import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from swingboard_common import names
from swingboard_common.parameters import ParameterSpec, declare_parameters, validate_choices
from swingboard_common.qos import RECORDER, STATUS

from .bag_writer import COMPRESSIONS, BackgroundBagWriter, BagWriter, free_space_warning
from .definitions import DefinitionError
from .rosbag2_format import qos_record

DEFAULT_TOPICS = [names.NAMESPACE + "/*", names.DIAGNOSTICS, names.PARAMETER_EVENTS, names.ROSOUT]
SESSION_RECORD = "swingboard/session"
PARAMETERS_RECORD = "swingboard/parameters/"

SPECS = {spec.name: spec for spec in (
    ParameterSpec("topics", DEFAULT_TOPICS,
                  "topics to record: names or glob patterns (fnmatch, '*' also crosses '/')",
                  read_only=True),
    ParameterSpec("output_directory", "runs",
                  "directory that receives the bag directory <output_directory>/<session_id>/",
                  read_only=True),
    ParameterSpec("session_id", "", "bag directory and file name; '' = session-<UTC time>",
                  read_only=True),
    ParameterSpec("compression", "zstd", "MCAP chunk compression", read_only=True,
                  choices=tuple(COMPRESSIONS)),
    ParameterSpec("chunk_size", 1 << 20, "bytes of messages per MCAP chunk", minimum=4096,
                  maximum=1 << 30, read_only=True),
    ParameterSpec("chunk_interval", 1.0, "s; a chunk is closed at least this often (bounds what a "
                  "crash can lose)", minimum=0.05, maximum=60.0, read_only=True),
    ParameterSpec("max_file_size", 0, "bytes after which a new .mcap file starts; 0 = no split",
                  minimum=0, maximum=1 << 40, read_only=True),
    ParameterSpec("max_file_duration", 0.0, "s after which a new .mcap file starts; 0 = no split",
                  minimum=0.0, maximum=1e6, read_only=True),
    ParameterSpec("min_free_space", 1 << 30, "bytes; warn at start when less is free", minimum=0,
                  maximum=1 << 50, read_only=True),
    ParameterSpec("discovery_period", 0.5, "s between looks at the ROS graph for new topics",
                  minimum=0.05, maximum=60.0, read_only=True),
    ParameterSpec("intake_period", 0.005, "s between takes of the queued messages (batched intake)",
                  minimum=0.0005, maximum=0.5, read_only=True),
    ParameterSpec("parameter_nodes", [names.TRAJECTORY_GENERATOR, names.CONTROLLER,
                                      names.SAFETY_MONITOR, names.DRIVER],
                  "nodes whose parameters are stored in the bag when they appear", read_only=True),
)}


def message_class(type_name: str):
    """The Python message class of ``pkg/msg/Type``."""
    package, namespace, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{namespace}"), name)


def subscription_qos(offers) -> QoSProfile:
    """RECORDER (reliable, deep) adapted to the publishers' offers, as rosbag2 adapts its request.

    Reliable only when every publisher is reliable (else a best-effort one would not match) and
    transient-local when every publisher is (so latched status is received).
    """
    profiles = [offer.qos_profile for offer in offers]
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = bool(profiles) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                     for p in profiles)
    return QoSProfile(history=RECORDER.history, depth=RECORDER.depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class RecorderNode(Node):
    """Records the configured topics of the bed into ``<output_directory>/<session_id>/``."""

    def __init__(self, context=None, **kwargs):
        super().__init__(names.RECORDER, context=context, **kwargs)
        self.settings = declare_parameters(self, SPECS.values())
        self.add_on_set_parameters_callback(lambda params: validate_choices(SPECS, params))
        if self.settings["compression"] not in COMPRESSIONS:
            raise ValueError(f"compression={self.settings['compression']!r} is not one of "
                             f"{', '.join(COMPRESSIONS)}")
        started = datetime.datetime.now(datetime.timezone.utc)
        self.session_id = self.settings["session_id"] or started.strftime("session-%Y%m%dT%H%M%SZ")
        if "/" in self.session_id or self.session_id in (".", ".."):
            raise ValueError(f"session_id {self.session_id!r} must be a plain directory name")
        directory = pathlib.Path(self.settings["output_directory"]).expanduser() / self.session_id
        directory.parent.mkdir(parents=True, exist_ok=True)
        warning = free_space_warning(directory.parent, self.settings["min_free_space"])
        if warning:
            self.get_logger().warning(warning)
        self.queue_overflows = 0
        self.received = 0
        self.intake_error: Exception | None = None
        self._sources: tuple = ()
        # Subscriptions live on a node no executor spins: the intake thread takes their messages.
        self._intake = Node(f"{names.RECORDER}_intake", context=self.context,
                            start_parameter_services=False, enable_rosout=False)
        self._stop_intake = threading.Event()
        self._recorded: dict[str, object] = {}
        self._refused: set[str] = set()
        self._parameter_clients: dict[str, AsyncParameterClient] = {}
        self._parameters_requested: set[str] = set()
        self.parameters_stored: set[str] = set()
        self.writer = BackgroundBagWriter(lambda: BagWriter(
            directory, self.session_id, compression=self.settings["compression"],
            chunk_size=self.settings["chunk_size"], chunk_interval=self.settings["chunk_interval"],
            max_file_size=self.settings["max_file_size"],
            max_file_duration=self.settings["max_file_duration"],
            custom_data={"swingboard.session_id": self.session_id,
                         "swingboard.started": started.isoformat()}))
        self.writer.add_metadata(SESSION_RECORD, {
            "session_id": self.session_id, "started": started.isoformat(),
            "recorder_parameters": json.dumps(self.settings)})
        self._diagnostics = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, STATUS)
        self.create_timer(self.settings["discovery_period"], self.discover)
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(f"recording {', '.join(self.settings['topics'])} to {directory}")
        self._intake_thread = threading.Thread(target=self._take_loop, name="recorder-intake", daemon=True)
        self._intake_thread.start()
        self.discover()

    @property
    def directory(self) -> pathlib.Path:
        return self.writer.directory

    def _wanted(self, topic: str) -> bool:
        return any(fnmatch.fnmatchcase(topic, pattern) for pattern in self.settings["topics"])

    def discover(self) -> None:
        """Subscribe to every new wanted topic on the graph and snapshot new nodes' parameters."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded or topic in self._refused or not self._wanted(topic):
                continue
            offers = self.get_publishers_info_by_topic(topic)
            if not offers:
                continue  # learn type and QoS from a publisher, as rosbag2 does
            if len(types) != 1:
                self._refuse(topic, f"has several types ({', '.join(types)})")
                continue
            self._subscribe(topic, types[0], offers)
        self._snapshot_new_nodes()

    def _refuse(self, topic: str, reason: str) -> None:
        self._refused.add(topic)
        self.get_logger().error(f"not recording {topic}: {reason}")

    def _subscribe(self, topic: str, type_name: str, offers) -> None:
        try:
            msg_type = message_class(type_name)
            type_hash = next((_hash_string(o.topic_type_hash) for o in offers
                              if o.topic_type_hash.version > 0), None)
            self.writer.add_topic(topic, type_name, [qos_record(o.qos_profile) for o in offers],
                                  type_hash)
        except (DefinitionError, ImportError, AttributeError, ValueError) as error:
            self._refuse(topic, f"type {type_name}: {error}")
            return
        subscription = self._intake.create_subscription(
            msg_type, topic, _never_called, subscription_qos(offers), raw=True)
        self._recorded[topic] = subscription
        self._sources = self._sources + ((topic, subscription),)
        self.get_logger().info(f"recording {topic} ({type_name})")

    def _take_loop(self) -> None:
        """Intake thread: every ``intake_period`` take all queued messages of every topic.

        Taking in batches from the DDS queues (depth RECORDER.depth) costs a fraction of an
        executor round per message; a batch that fills a whole queue means messages may have
        been overwritten before they were taken, and is counted in ``queue_overflows``.
        """
        write, clock, period = self.writer.write, time.time_ns, self.settings["intake_period"]
        depth = RECORDER.depth
        stopping = False
        try:
            while not stopping:
                stopping = self._stop_intake.wait(period)   # after the stop: one last full take
                for topic, subscription in self._sources:
                    handle, msg_type, taken_here = subscription.handle, subscription.msg_type, 0
                    with handle:
                        while (taken := handle.take_message(msg_type, True)) is not None:
                            data, info = taken
                            write(topic, data, info.get("received_timestamp") or clock(),
                                  info.get("source_timestamp") or None)
                            taken_here += 1
                    self.received += taken_here
                    if taken_here >= depth:
                        self.queue_overflows += 1
        except Exception as error:  # e.g. the context shut down under us: say so, stop taking
            self.intake_error = error
            if not self._stop_intake.is_set():
                self.get_logger().error(f"intake stopped, nothing more is recorded: {error}")

    # -- session parameters ------------------------------------------------------------------
    def _snapshot_new_nodes(self) -> None:
        """Ask each wanted node for its parameters once its parameter services are matched."""
        wanted = set(self.settings["parameter_nodes"])
        for name, namespace in self.get_node_names_and_namespaces():
            full = namespace.rstrip("/") + "/" + name
            if name in wanted and full not in self._parameter_clients:
                self._parameter_clients[full] = AsyncParameterClient(self, full)
        for full, client in self._parameter_clients.items():
            if full not in self._parameters_requested and client.services_are_ready():
                self._parameters_requested.add(full)
                client.list_parameters().add_done_callback(
                    lambda future, node=full: self._on_list(node, future))

    def _on_list(self, node: str, future) -> None:
        result = future.result()
        if result is None:
            return
        parameter_names = sorted(result.result.names)
        self._parameter_clients[node].get_parameters(parameter_names).add_done_callback(
            lambda f: self._on_get(node, parameter_names, f))

    def _on_get(self, node: str, parameter_names: list[str], future) -> None:
        result = future.result()
        if result is None:
            return
        values = {name: json.dumps(_jsonable(parameter_value_to_python(value)))
                  for name, value in zip(parameter_names, result.values)}
        self.writer.add_metadata(PARAMETERS_RECORD + node.lstrip("/"), values)
        self.parameters_stored.add(node)
        self.get_logger().info(f"stored {len(values)} parameters of {node}")

    # -- status and shutdown -----------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus(name=f"{names.RECORDER}: bag", hardware_id=str(self.directory))
        error = self.writer.error or self.intake_error
        status.level = DiagnosticStatus.ERROR if error else (
            DiagnosticStatus.WARN if self.queue_overflows else DiagnosticStatus.OK)
        status.message = (f"recording failed: {error}" if error else
                          f"{len(self._recorded)} topics, {self.writer.written} messages written")
        status.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ("received", self.received), ("written", self.writer.written),
            ("backlog", self.writer.backlog), ("queue_overflows", self.queue_overflows))]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)

    def destroy_node(self) -> None:
        """Stop receiving, then finish the bag (summary, metadata) before the node goes."""
        if self._stop_intake.is_set():
            return
        self._stop_intake.set()
        self._intake_thread.join()
        self._sources = ()
        self._intake.destroy_node()
        self._recorded.clear()
        try:
            metadata = self.writer.close()
            self.get_logger().info(f"bag {self.directory}: {metadata['message_count']} messages, "
                                   f"{self.queue_overflows} queue overflows")
        finally:
            super().destroy_node()


def _never_called(_message) -> None:
    """Callback of the intake subscriptions, which no executor runs."""


def _hash_string(type_hash) -> str:
    """rclpy TypeHash -> REP-2011 text form ``RIHS01_<hex>``."""
    return f"RIHS{type_hash.version:02d}_{bytes(type_hash.value).hex()}"


def _jsonable(value):
    return list(value) if not isinstance(value, (str, bytes, bool, int, float, type(None))) else value


def main(args=None) -> int:
    from swingboard_common.entry import run_node
    return run_node(RecorderNode, args=args)


if __name__ == "__main__":
    sys.exit(main())
