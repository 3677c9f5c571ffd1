"""Session recorder node: every configured topic, as serialized CDR, into a rosbag2-layout MCAP bag.

A thin rclpy shell around :mod:`swingboard_recorder.bag_writer`. At start it subscribes to every
topic of the bed (``swingboard_common.names.TOPIC_TYPES``) that matches ``topics`` (glob
patterns), before any publisher exists, so the first message of even a short-lived publisher (a
hand-switch press) is recorded; it polls the ROS graph for further matching topics and
subscribes to those with the recorder QoS adapted to what their publishers offer. Subscriptions
are ``raw=True`` (no deserialization) in a :class:`~swingboard_common.intake.TakenByThread`
group of this one node: its intake thread takes the queued messages of all topics, and hands
them to the background writer thread in log-time (receive-time) order. It also snapshots the
parameters of the swingboard nodes (standard ListParameters/GetParameters services) into MCAP
metadata records ``swingboard/parameters/<node>``, so a bag describes the session settings.
"""
from __future__ import annotations

import datetime
import fnmatch
import heapq
import importlib
import json
import math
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
from swingboard_common.intake import TakenByThread, taken_by_thread
from swingboard_common.parameters import ParameterSpec, declare_parameters, validate_choices
from swingboard_common.qos import RECORDER, STATUS

from .bag_writer import COMPRESSIONS, BackgroundBagWriter, BagWriter, free_space_warning
from .definitions import DefinitionError
from .rosbag2_format import qos_record

DEFAULT_TOPICS = [names.NAMESPACE + "/*", names.DIAGNOSTICS, names.PARAMETER_EVENTS, names.ROSOUT]
# s the recorder, ending, waits for the driver's board-state publisher to go (below the bring-up's
# 5 s grace between SIGINT, SIGTERM and SIGKILL; the driver's quick stop may wait a 2 s stall limit)
FINISH_WAIT = 4.0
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
    ParameterSpec("chunk_interval", 0.04, "s; a chunk is closed at least this often (bounds what a "
                  "crash can lose)", minimum=0.01, maximum=60.0, read_only=True),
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
    ParameterSpec("reorder_window", 0.05, "s a taken message is held back so that messages of other "
                  "topics received before it are written first (log-time order)",
                  minimum=0.0, maximum=5.0, read_only=True),
    ParameterSpec("parameter_nodes", [names.TRAJECTORY_GENERATOR, names.CONTROLLER,
                                      names.SAFETY_MONITOR, names.DRIVER],
                  "nodes whose parameters are stored in the bag when they appear", read_only=True),
)}


def message_class(type_name: str):
    """The Python message class of ``pkg/msg/Type``."""
    package, namespace, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{namespace}"), name)


def known_topic_qos(topic: str) -> QoSProfile:
    """What the recorder subscribes a topic of the bed with before any publisher is seen.

    Reliable (every publisher of the bed is, and a reliable reader gets every sample a reliable
    writer still holds); transient-local for the latched topics, so their last value arrives.
    """
    latched = topic in names.LATCHED_TOPICS
    return QoSProfile(history=RECORDER.history, depth=RECORDER.depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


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
        self.late_messages = 0
        self._sources: tuple = ()
        # The intake thread, not the executor, takes the messages of these subscriptions.
        self._intake_group = TakenByThread()
        self._stop_intake = threading.Event()
        self._recorded: dict[str, object] = {}
        self._types: dict[str, str] = {}
        self._offers_seen: dict[str, int] = {}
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
        for topic, type_name in names.TOPIC_TYPES.items():
            if self._wanted(topic):
                self._subscribe(topic, type_name, [], known_topic_qos(topic))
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
            if topic in self._refused or not self._wanted(topic):
                continue
            if topic in self._recorded:
                self._check_offers(topic)
                continue
            offers = self.get_publishers_info_by_topic(topic)
            if not offers:
                continue  # learn type and QoS from a publisher, as rosbag2 does
            if len(types) != 1:
                self._refuse(topic, f"has several types ({', '.join(types)})")
                continue
            self._subscribe(topic, types[0], offers, subscription_qos(offers))
        self._snapshot_new_nodes()

    def _learn_offers(self, topic: str) -> None:
        """The offered QoS of a topic's publishers, for the bag, at its first message."""
        offers = self.get_publishers_info_by_topic(topic)
        if offers:
            self.writer.update_topic(topic, [qos_record(o.qos_profile) for o in offers])

    def _check_offers(self, topic: str) -> None:
        """A subscribed topic's publishers: their offered QoS into the bag, mismatches said once."""
        offers = self.get_publishers_info_by_topic(topic)
        if len(offers) == self._offers_seen.get(topic, 0):
            return
        self._offers_seen[topic] = len(offers)
        if not offers:
            return
        self.writer.update_topic(topic, [qos_record(o.qos_profile) for o in offers])
        subscription = self._recorded[topic]
        for offer in offers:
            who = f"{offer.node_namespace.rstrip('/')}/{offer.node_name}"
            if offer.topic_type != self._types[topic]:
                self.get_logger().error(f"{topic}: publisher {who} has type {offer.topic_type}, recorded "
                                        f"is {self._types[topic]}: its messages are not recorded")
            elif (subscription.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                  and offer.qos_profile.reliability != ReliabilityPolicy.RELIABLE):
                self.get_logger().error(f"{topic}: publisher {who} offers best effort, the recorder "
                                        "subscribed reliable: its messages are not recorded")

    def _refuse(self, topic: str, reason: str) -> None:
        self._refused.add(topic)
        self.get_logger().error(f"not recording {topic}: {reason}")

    def _subscribe(self, topic: str, type_name: str, offers, qos: QoSProfile) -> None:
        """Subscribe ``topic``; ``offers`` (may be empty) are its publishers' QoS, for the bag.

        Without offers, those of the publishers seen when the first message is taken go into the
        bag (or, for a publisher already gone, the QoS the recorder subscribed with).
        """
        try:
            msg_type = message_class(type_name)
            type_hash = next((_hash_string(o.topic_type_hash) for o in offers
                              if o.topic_type_hash.version > 0), None)
            self.writer.add_topic(topic, type_name, [qos_record(o.qos_profile) for o in offers]
                                  or [qos_record(qos)], type_hash)
        except (DefinitionError, ImportError, AttributeError, ValueError) as error:
            self._refuse(topic, f"type {type_name}: {error}")
            return
        subscription = self.create_subscription(msg_type, topic, taken_by_thread, qos, raw=True,
                                                callback_group=self._intake_group)
        self._recorded[topic] = subscription
        self._types[topic] = type_name
        self._offers_seen[topic] = len(offers)
        self._sources = self._sources + ((topic, subscription),)
        self.get_logger().info(f"recording {topic} ({type_name})")

    def _take_loop(self) -> None:
        """Intake thread: every ``intake_period`` take all queued messages of every topic.

        Taking in batches from the DDS queues (depth RECORDER.depth) costs a fraction of an
        executor round per message; a batch that fills a whole queue means messages may have
        been overwritten before they were taken, and is counted in ``queue_overflows``.

        Log-time order: the topics are taken one after the other, so a sweep ends with messages
        of the first topics that arrived after those of the last. Taken messages wait in a heap
        by receive time; once a sweep has begun at time T, every message received before T has
        been taken, so everything received before ``T - reorder_window`` is written, oldest
        first. (The window covers a receive time stamped a moment before its message reaches
        the queue; a message later still is written with the last written log time, counted in
        ``late_messages`` by the bag writer.)
        """
        write, clock, period = self.writer.write, time.time_ns, self.settings["intake_period"]
        window_ns = int(self.settings["reorder_window"] * 1e9)
        depth = RECORDER.depth
        pending: list = []
        push, pop = heapq.heappush, heapq.heappop
        seen: set[str] = set()
        order = 0
        stopping = False
        try:
            while not stopping:
                stopping = self._stop_intake.wait(period)   # after the stop: one last full take
                sweep_start = clock()
                for topic, subscription in self._sources:
                    handle, msg_type, taken_here = subscription.handle, subscription.msg_type, 0
                    with handle:
                        while (taken := handle.take_message(msg_type, True)) is not None:
                            data, info = taken
                            order += 1
                            push(pending, (info.get("received_timestamp") or clock(), order, topic, data,
                                           info.get("source_timestamp") or None))
                            taken_here += 1
                    self.received += taken_here
                    if taken_here and topic not in seen:
                        seen.add(topic)
                        self._learn_offers(topic)
                    if taken_here >= depth:
                        self.queue_overflows += 1
                horizon = math.inf if stopping else sweep_start - window_ns
                while pending and pending[0][0] < horizon:
                    log_time, _, topic, data, publish_time = pop(pending)
                    write(topic, data, log_time, publish_time)
        except Exception as error:  # e.g. the context shut down under us: say so, stop taking
            self.intake_error = error
            if not self._stop_intake.is_set():
                self.get_logger().error(f"intake stopped, nothing more is recorded: {error}")
        finally:
            while pending:   # what was taken is written, also when the intake stops on an error
                log_time, _, topic, data, publish_time = pop(pending)
                write(topic, data, log_time, publish_time)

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
            ("backlog", self.writer.backlog), ("queue_overflows", self.queue_overflows),
            ("late_messages", self.writer.late_messages))]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)

    def destroy_node(self) -> None:
        """Record what the driver still publishes (at most ``FINISH_WAIT`` s), then stop receiving
        and finish the bag (summary, metadata) before the node goes.

        When every node gets its signal at once (the supervisor died: PR_SET_PDEATHSIG), the
        driver stops the crank first and publishes those steps; the recorder waits for the
        driver's board-state publisher to leave the graph, so the record ends with the stop. In
        the ordered shutdown the driver has gone before and nothing is waited for.
        """
        if self._stop_intake.is_set():
            return
        deadline = time.monotonic() + FINISH_WAIT
        try:
            while (self.context.ok() and time.monotonic() < deadline and self.intake_error is None
                   and self.count_publishers(names.BOARD_STATE) > 0):
                time.sleep(0.05)
        except Exception:     # the context went meanwhile: close what was taken
            pass
        self._stop_intake.set()
        self._intake_thread.join()
        self._sources = ()
        for subscription in self._recorded.values():
            self.destroy_subscription(subscription)
        self._recorded.clear()
        try:
            metadata = self.writer.close()
            self.get_logger().info(f"bag {self.directory}: {metadata['message_count']} messages, "
                                   f"{self.queue_overflows} queue overflows")
        finally:
            super().destroy_node()


def _hash_string(type_hash) -> str:
    """rclpy TypeHash -> REP-2011 text form ``RIHS01_<hex>``."""
    return f"RIHS{type_hash.version:02d}_{bytes(type_hash.value).hex()}"


def _jsonable(value):
    return list(value) if not isinstance(value, (str, bytes, bool, int, float, type(None))) else value


def main(args=None) -> int:
    from swingboard_common.entry import run_node
    return run_node(RecorderNode, args=args, lean=True, finish_first=True)


if __name__ == "__main__":
    sys.exit(main())
