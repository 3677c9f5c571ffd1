"""Writing a rosbag2-layout MCAP bag directory (no rclpy): ``<dir>/<name>_<i>.mcap`` + metadata.yaml.

:class:`BagWriter` does the file work (schemas, channels, chunked compressed messages, splits,
the ``rosbag2`` metadata record, summary at close). Messages are written in non-decreasing log
time (what ``mcap doctor --strict-message-order`` and rosbag2's players expect): the caller
hands them in that order, and one that comes later than a newer one is written with the newest
log time so far (counted in :attr:`BagWriter.late_messages`). :class:`BackgroundBagWriter` puts it on its
own thread behind a lock-free queue so a ROS callback only appends ``(topic, bytes, time)``.

Crash safety: every record the MCAP writer emits goes to the OS at once (no user-space buffer), a
chunk is closed at the latest every ``chunk_interval`` seconds, and metadata.yaml is rewritten
every ``metadata_interval`` seconds, so a SIGKILL loses only the chunk being filled; the file
then lacks its summary and footer, and a sequential reader (mcap's StreamReader) reads every
complete chunk before the truncation.
"""
from __future__ import annotations

import collections
import logging
import os
import pathlib
import shutil
import threading
import time
from typing import Any, Callable

from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, IndexType, Writer

from . import definitions
from .rosbag2_format import (ROS_DISTRO, ROSBAG2_METADATA_RECORD, FileInfo, TopicInfo, bag_metadata,
                             dump_bag_metadata, dump_qos_profiles, write_metadata_file)

LIBRARY = "swingboard_recorder/0.1.0"
PROFILE = "ros2"
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}

_log = logging.getLogger(__name__)


class BagError(RuntimeError):
    """The bag cannot be written (existing bag in the directory, unknown topic, I/O)."""


class _DirectFile:
    """Write-through file for the MCAP writer: each write reaches the OS at once (crash safety)."""

    def __init__(self, path: pathlib.Path):
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._position = 0

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        self._position += len(data)
        return len(data)

    def tell(self) -> int:
        return self._position

    def flush(self) -> None:
        """Nothing is buffered here."""

    def close(self) -> None:
        os.fsync(self._fd)
        os.close(self._fd)


def free_space_warning(directory: pathlib.Path, minimum_free_bytes: int) -> str | None:
    """A warning text when the file system of ``directory`` has less than ``minimum_free_bytes``."""
    free = shutil.disk_usage(directory).free
    if free < minimum_free_bytes:
        return (f"only {free / 2**20:.0f} MiB free at {directory} (warning below "
                f"{minimum_free_bytes / 2**20:.0f} MiB): the recording may stop when the disk is full")
    return None


class BagWriter:
    """A rosbag2 bag directory of MCAP files, written by one thread.

    Parameters
    ----------
    directory : path
        Bag directory; created, and must not already hold a bag.
    name : str
        File name stem: files are ``<name>_0.mcap``, ``<name>_1.mcap``, ...
    compression : {"zstd", "lz4", "none"}
        Chunk compression.
    chunk_size : int
        Bytes of uncompressed messages after which a chunk is closed.
    chunk_interval : float
        s; a chunk is also closed this long after its first message (bounds crash loss in time).
    max_file_size : int
        Bytes after which the next message starts a new file; 0 = no size split.
    max_file_duration : float
        s of message time after which a new file starts; 0 = no duration split.
    custom_data : dict of str, optional
        rosbag2 ``custom_data`` (session id, ...).
    metadata_interval : float
        s between rewrites of metadata.yaml while recording.
    clock : callable
        Monotonic seconds, for the interval timers.
    """

    def __init__(self, directory, name: str, compression: str = "zstd", chunk_size: int = 1 << 20,
                 chunk_interval: float = 1.0, max_file_size: int = 0, max_file_duration: float = 0.0,
                 custom_data: dict[str, str] | None = None, metadata_interval: float = 5.0,
                 clock: Callable[[], float] = time.monotonic):
        if compression not in COMPRESSIONS:
            raise BagError(f"compression {compression!r} is not one of {', '.join(COMPRESSIONS)}")
        self.directory = pathlib.Path(directory)
        self.name = name
        self._compression = COMPRESSIONS[compression]
        self._chunk_size = int(chunk_size)
        self._chunk_interval = float(chunk_interval)
        self._max_file_size = int(max_file_size)
        self._max_file_duration_ns = int(max_file_duration * 1e9)
        self._metadata_interval = float(metadata_interval)
        self._clock = clock
        self.custom_data = dict(custom_data or {})
        self.topics: dict[str, TopicInfo] = {}
        self.files: list[FileInfo] = []
        self._file_metadata: list[tuple[str, dict[str, str]]] = []
        self._channels: dict[str, int] = {}
        self._fixed: set[str] = set()   # topics whose channel record (with its QoS) was written
        self._last_log_time = 0
        self.late_messages = 0
        self._writer: Writer | None = None
        self._stream: _DirectFile | None = None
        self._chunk_started: float | None = None
        self._metadata_written = clock()
        self._prepare_directory()
        self._open_file()
        self.write_metadata()   # the directory is a (still empty) bag from the start

    def _prepare_directory(self) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        existing = [p.name for p in self.directory.iterdir()
                    if p.suffix == ".mcap" or p.name == "metadata.yaml"]
        if existing:
            raise BagError(f"{self.directory} already holds a bag ({', '.join(sorted(existing))}); "
                           "choose another session id or directory")

    # -- files ------------------------------------------------------------------------------
    def _open_file(self) -> None:
        info = FileInfo(path=f"{self.name}_{len(self.files)}.mcap")
        self._stream = _DirectFile(self.directory / info.path)
        self._writer = Writer(self._stream, chunk_size=self._chunk_size, compression=self._compression,
                              index_types=IndexType.ALL, enable_crcs=True)
        self._writer.start(profile=PROFILE, library=f"{LIBRARY} {LIBRARY_IDENTIFIER}")
        self.files.append(info)
        self._channels = {}
        self._schemas: dict[str, int] = {}
        for topic in self.topics.values():
            if topic.name in self._fixed:
                self._register(topic)
        for name, data in self._file_metadata:
            self._writer.add_metadata(name, data)

    def _close_file(self) -> None:
        for topic in self.topics.values():   # every declared topic has a channel, also one without messages
            if topic.name not in self._channels:
                self._register(topic)
        writer, self._writer = self._writer, None
        metadata = bag_metadata(self.files, list(self.topics.values()), self.custom_data)
        writer.add_metadata(ROSBAG2_METADATA_RECORD, {"serialized_metadata": dump_bag_metadata(metadata),
                                                      "ROS_DISTRO": ROS_DISTRO})
        writer.finish()
        self._stream.close()
        self._stream = None
        self._chunk_started = None

    def _should_split(self, log_time: int) -> bool:
        current = self.files[-1]
        if not current.message_count:
            return False
        if self._max_file_size and self._stream.tell() >= self._max_file_size:
            return True
        return bool(self._max_file_duration_ns and
                    log_time - current.starting_time >= self._max_file_duration_ns)

    # -- topics and messages -----------------------------------------------------------------
    def add_topic(self, topic: str, type_name: str, offered_qos_profiles: list[dict[str, Any]] = (),
                  type_description_hash: str | None = None) -> None:
        """Declare ``topic`` of ``type_name`` (``pkg/msg/Type``) before writing its messages.

        Raises DefinitionError when the type's .msg files are not installed.
        """
        if topic in self.topics:
            return
        definitions.full_definition(type_name)   # fail here, not at the first message
        info = TopicInfo(name=topic, type=type_name, offered_qos_profiles=list(offered_qos_profiles),
                         type_description_hash=(type_description_hash if type_description_hash
                                                else definitions.type_description_hash(type_name)))
        self.topics[topic] = info

    def update_topic(self, topic: str, offered_qos_profiles: list[dict[str, Any]]) -> None:
        """The publishers' offered QoS of a declared topic, learnt after its declaration.

        A topic's MCAP channel record is written with its first message (or at the close), and
        from then on its QoS stays as written, in every file and in metadata.yaml: readers such as
        ``rosbags`` match a channel to its metadata.yaml entry by them. Later offers are ignored.
        """
        if topic not in self._fixed:
            self.topics[topic].offered_qos_profiles = list(offered_qos_profiles)

    def _register(self, topic: TopicInfo) -> int:
        schema_id = self._schemas.get(topic.type)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                name=topic.type, encoding=definitions.SCHEMA_ENCODING,
                data=definitions.full_definition(topic.type).encode())
            self._schemas[topic.type] = schema_id
        self._fixed.add(topic.name)
        channel_id = self._channels[topic.name] = self._writer.register_channel(
            topic=topic.name, message_encoding=definitions.MESSAGE_ENCODING, schema_id=schema_id,
            metadata={"offered_qos_profiles": dump_qos_profiles(topic.offered_qos_profiles),
                      "topic_type_hash": topic.type_description_hash})
        return channel_id

    def write(self, topic: str, data: bytes, log_time: int, publish_time: int | None = None,
              sequence: int = 0) -> None:
        """Append one serialized (CDR) message; times in ns since the Unix epoch."""
        info = self.topics.get(topic)
        if info is None:
            raise BagError(f"message on undeclared topic {topic}")
        if log_time < self._last_log_time:
            log_time = self._last_log_time
            self.late_messages += 1
        self._last_log_time = log_time
        if self._should_split(log_time):
            self._close_file()
            self._open_file()
        now = self._clock()
        if self._chunk_started is None:
            self._chunk_started = now
        channel_id = self._channels.get(topic)
        if channel_id is None:
            channel_id = self._register(info)
        self._writer.add_message(channel_id, log_time=log_time, data=data,
                                 publish_time=log_time if publish_time is None else publish_time,
                                 sequence=sequence)
        info.message_count += 1
        self.files[-1].add(log_time)
        self.tick(now)

    def tick(self, now: float | None = None) -> None:
        """Close a chunk older than ``chunk_interval`` and refresh metadata.yaml when due."""
        now = self._clock() if now is None else now
        if self._chunk_started is not None and now - self._chunk_started >= self._chunk_interval:
            self._writer.flush()
            self._chunk_started = None
        if now - self._metadata_written >= self._metadata_interval:
            self.write_metadata()
            self._metadata_written = now

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Store a key-value MCAP Metadata record now and in every later split file."""
        data = {str(k): str(v) for k, v in data.items()}
        self._file_metadata.append((name, data))
        self._writer.add_metadata(name, data)

    def metadata(self) -> dict[str, Any]:
        """The rosbag2 BagMetadata of what was written so far."""
        return bag_metadata(self.files, list(self.topics.values()), self.custom_data)

    def write_metadata(self) -> pathlib.Path:
        return write_metadata_file(self.directory, self.metadata())

    def close(self) -> dict[str, Any]:
        """Finish the current file (summary, indexes, footer) and write the final metadata.yaml."""
        if self._writer is not None:
            self._close_file()
            self.write_metadata()
        return self.metadata()


class BackgroundBagWriter:
    """A :class:`BagWriter` on its own thread; :meth:`write` only appends to a queue.

    ``add_topic`` and ``add_metadata`` are queued too, so they keep their order with the
    messages. Errors of the writer thread are kept in :attr:`error` and stop the recording.
    """

    def __init__(self, make_writer: Callable[[], BagWriter], idle_sleep: float = 0.005):
        self._queue: collections.deque = collections.deque()
        self._writer = make_writer()
        self._idle_sleep = idle_sleep
        self._stop = threading.Event()
        self.error: BaseException | None = None
        self.written = 0
        self._thread = threading.Thread(target=self._run, name="bag-writer", daemon=True)
        self._thread.start()

    @property
    def directory(self) -> pathlib.Path:
        return self._writer.directory

    def add_topic(self, topic, type_name, offered_qos_profiles=(), type_description_hash=None):
        """Queue a topic declaration; raises DefinitionError here, in the caller's thread."""
        definitions.full_definition(type_name)
        self._queue.append(("topic", (topic, type_name, list(offered_qos_profiles), type_description_hash)))

    def update_topic(self, topic, offered_qos_profiles):
        """Queue new offered QoS of a declared topic (see :meth:`BagWriter.update_topic`)."""
        self._queue.append(("update", (topic, list(offered_qos_profiles))))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._queue.append(("metadata", (name, dict(data))))

    @property
    def late_messages(self) -> int:
        return self._writer.late_messages

    def write(self, topic: str, data: bytes, log_time: int, publish_time: int | None = None) -> None:
        self._queue.append((topic, data, log_time, publish_time))

    @property
    def backlog(self) -> int:
        return len(self._queue)

    def _run(self) -> None:
        queue, writer = self._queue, self._writer
        try:
            while True:
                if not queue:
                    if self._stop.is_set():
                        break
                    writer.tick()
                    time.sleep(self._idle_sleep)
                    continue
                item = queue.popleft()
                if item[0] == "topic":
                    writer.add_topic(*item[1])
                elif item[0] == "metadata":
                    writer.add_metadata(*item[1])
                elif item[0] == "update":
                    writer.update_topic(*item[1])
                else:
                    writer.write(*item)
                    self.written += 1
        except BaseException as error:  # kept for the node to report; the thread must not die silently
            self.error = error
            _log.error("bag writer stopped: %s", error)

    def close(self, timeout: float = 30.0) -> dict[str, Any]:
        """Drain the queue, finish the bag (also after a writer error) and return its metadata."""
        self._stop.set()
        self._thread.join(timeout)
        if self._thread.is_alive():
            raise BagError(f"bag writer did not drain {len(self._queue)} queued messages in {timeout} s")
        metadata = self._writer.close()
        if self.error is not None:
            raise BagError(f"bag writer failed: {self.error}")
        return metadata
