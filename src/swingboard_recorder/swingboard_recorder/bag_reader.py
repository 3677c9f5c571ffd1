"""Reading a recorded bag (directory or single .mcap) with mcap's sequential reader, no rclpy.

The sequential reader is used on purpose: it needs no summary section, so a file cut off by a
crash is read up to its last complete record, and damage (truncation, bad CRC, garbage) ends the
reading of that file with a problem noted instead of losing the whole bag. Every problem found is
kept in :attr:`Bag.problems` for the tools to print, and so is a file whose messages are not in
log-time order (what ``mcap doctor --strict-message-order`` checks; rosbag2 and the recorder
write them in that order).
"""
from __future__ import annotations

import dataclasses
import pathlib
import re
import struct
import zlib

import zstandard
from typing import Any, Iterator

from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

from .rosbag2_format import METADATA_FILE, MetadataError, read_metadata_file

# What damaged data raises while it is read: a corrupted chunk fails in zstd or lz4 (lz4.frame
# raises a plain RuntimeError, so RuntimeError is caught around decompression but BagReadError,
# also a RuntimeError, is always raised outside these try blocks).
_READ_ERRORS = (McapError, EOFError, struct.error, ValueError, zlib.error, OSError, MemoryError,
                UnicodeDecodeError, KeyError, IndexError, zstandard.ZstdError, RuntimeError)


class BagReadError(RuntimeError):
    """Nothing usable could be read from the bag; the message says why."""


@dataclasses.dataclass(frozen=True)
class RawMessage:
    """One recorded message: topic, ROS type, times (ns since the epoch), CDR bytes."""

    topic: str
    type_name: str
    log_time: int
    publish_time: int
    data: bytes
    schema: Schema
    channel: Channel


def _file_index(path: pathlib.Path) -> tuple[int, str]:
    match = re.search(r"_(\d+)\.mcap$", path.name)
    return (int(match.group(1)) if match else -1, path.name)


class Bag:
    """A recorded bag: its files, rosbag2 metadata (if any) and what was found wrong with it.

    Parameters
    ----------
    path : path
        A bag directory (with metadata.yaml and .mcap files) or one .mcap file.

    Raises
    ------
    BagReadError
        The path holds no MCAP file at all.
    """

    def __init__(self, path):
        self.path = pathlib.Path(path)
        self.problems: list[str] = []
        self.metadata: dict[str, Any] | None = None
        self.records: dict[str, dict[str, str]] = {}   # MCAP Metadata records by name
        self.complete_files: list[pathlib.Path] = []
        self.files = self._find_files()

    def _note(self, problem: str) -> None:
        if problem not in self.problems:   # a second pass over the bag finds the same ones
            self.problems.append(problem)

    def _find_files(self) -> list[pathlib.Path]:
        if not self.path.exists():
            raise BagReadError(f"{self.path}: no such file or directory")
        if self.path.is_file():
            return [self.path]
        try:
            self.metadata = read_metadata_file(self.path)
        except MetadataError as error:
            self._note(f"{error}; reading the .mcap files found in the directory")
        found = sorted(self.path.glob("*.mcap"), key=_file_index)
        if self.metadata is not None:
            listed, outside = [], []
            root = self.path.resolve()
            for entry in self.metadata.get("relative_file_paths") or []:
                candidate = (self.path / str(entry)).resolve()
                # a path in metadata.yaml never leads out of the bag (absolute, "..", symlinks)
                if candidate.parent != root or candidate.suffix != ".mcap":
                    outside.append(str(entry))
                else:
                    listed.append(self.path / candidate.name)
            if outside:
                self._note(f"{METADATA_FILE} names files outside the bag, not read: {', '.join(outside)}")
            missing = [p.name for p in listed if not p.is_file()]
            if missing:
                self._note(f"{METADATA_FILE} lists missing files: {', '.join(missing)}")
            found = [p for p in listed if p.is_file()] + [p for p in found if p not in listed]
        if not found:
            raise BagReadError(f"{self.path}: no .mcap file in the bag directory")
        return found

    def messages(self, topics=None) -> Iterator[RawMessage]:
        """Every readable message in file order (= arrival order), optionally only ``topics``.

        Raises BagReadError when no file of the bag is a readable ROS 2 MCAP file.
        """
        wanted = None if topics is None else set(topics)
        usable = 0
        for path in self.files:
            try:
                for message in self._read_file(path, wanted):
                    yield message
                usable += 1
            except BagReadError as error:
                self._note(str(error))
        if usable == 0:
            raise BagReadError("; ".join(self.problems[-len(self.files):]) or f"{self.path}: unreadable")

    def _read_file(self, path: pathlib.Path, wanted) -> Iterator[RawMessage]:
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        count, complete = 0, False
        order = _OrderCheck()
        try:
            stream = open(path, "rb")
        except OSError as error:
            raise BagReadError(f"{path.name}: cannot open ({error.strerror})") from None
        with stream:
            records = StreamReader(stream, validate_crcs=True, record_size_limit=1 << 30).records
            try:
                first = next(records)
            except _READ_ERRORS as error:
                raise BagReadError(f"{path.name}: not an MCAP file ({_describe(error)})") from None
            if not isinstance(first, Header):
                raise BagReadError(f"{path.name}: no MCAP header record")
            if first.profile != "ros2":
                raise BagReadError(f"{path.name}: MCAP profile {first.profile!r}, expected 'ros2' "
                                   "(not a ROS 2 bag)")
            try:
                for record in records:
                    if isinstance(record, Message):
                        channel = channels.get(record.channel_id)
                        if channel is None:
                            continue
                        count += 1
                        order.see(record.log_time, count)
                        if wanted is None or channel.topic in wanted:
                            schema = schemas.get(channel.schema_id)
                            yield RawMessage(channel.topic, schema.name if schema else "",
                                             record.log_time, record.publish_time, record.data,
                                             schema, channel)
                    elif isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                    elif isinstance(record, Metadata):
                        self.records.setdefault(record.name, dict(record.metadata))
                    elif isinstance(record, Footer):
                        complete = True
            except _READ_ERRORS as error:
                position = stream.tell() if not stream.closed else "?"
                self._note(
                    f"{path.name}: damaged or cut off near byte {position} ({_describe(error)}); "
                    f"kept the {count} messages before it")
                order.note(self._note, path)
                return
        order.note(self._note, path)
        if complete:
            if path not in self.complete_files:
                self.complete_files.append(path)
        else:
            self._note(f"{path.name}: ends without summary and footer (recording was cut "
                                 f"off); kept the {count} messages of its complete chunks")

    def decoded(self, topics=None) -> Iterator[tuple[RawMessage, Any]]:
        """``(raw, decoded)`` for every readable message; undecodable ones become problems."""
        decoders: dict[tuple, Any] = {}   # by schema content: ids differ between split files
        failures: dict[str, int] = {}
        for raw in self.messages(topics):
            try:
                key = (raw.channel.message_encoding, raw.type_name,
                       raw.schema.encoding if raw.schema else "", raw.schema.data if raw.schema else b"")
                decoder = decoders.get(key)
                if decoder is None:
                    decoder = DecoderFactory().decoder_for(raw.channel.message_encoding, raw.schema)
                    if decoder is None:
                        raise McapError(f"no ROS 2 CDR decoder for {raw.type_name or 'no schema'}")
                    decoders[key] = decoder
                yield raw, decoder(raw.data)
            except _READ_ERRORS + (TypeError, AttributeError) as error:
                if raw.topic not in failures:
                    self._note(f"{raw.topic}: cannot decode ({_describe(error)})")
                failures[raw.topic] = failures.get(raw.topic, 0) + 1
        for topic, n in failures.items():
            if n > 1:
                self._note(f"{topic}: {n} messages could not be decoded")


class _OrderCheck:
    """Counts messages whose log time is earlier than an earlier message's in the same file."""

    def __init__(self):
        self.latest = None
        self.out_of_order = 0
        self.first = None   # (message number, its log time, the latest log time before it)

    def see(self, log_time: int, number: int) -> None:
        if self.latest is not None and log_time < self.latest:
            self.out_of_order += 1
            if self.first is None:
                self.first = (number, log_time, self.latest)
        else:
            self.latest = log_time

    def note(self, note, path: pathlib.Path) -> None:
        if self.out_of_order:
            number, log_time, latest = self.first
            note(f"{path.name}: {self.out_of_order} messages out of log-time order (the first, "
                 f"message {number}, is {(latest - log_time) * 1e-6:.3f} ms older than one before it)")


def _describe(error: BaseException) -> str:
    if isinstance(error, EndOfFile):
        return "the file ends inside a record"
    text = str(error).strip()
    return f"{error.__class__.__name__}: {text}" if text else error.__class__.__name__


def bag_topics(bag: Bag) -> dict[str, dict[str, Any]]:
    """``{topic: {"type": ..., "offered_qos_profiles": [...]}}`` of the bag.

    From metadata.yaml when the bag has one, else from the channel records of its files (a
    full read of the files).
    """
    import yaml

    topics: dict[str, dict[str, Any]] = {}
    if bag.metadata is not None:
        for entry in bag.metadata.get("topics_with_message_count") or []:
            meta = entry.get("topic_metadata", {}) if isinstance(entry, dict) else {}
            if "name" in meta and "type" in meta:
                profiles = meta.get("offered_qos_profiles") or []
                if isinstance(profiles, str):   # metadata versions < 9 stored a YAML string
                    profiles = yaml.safe_load(profiles) or []
                topics[meta["name"]] = {"type": meta["type"], "offered_qos_profiles": profiles}
        if topics:
            return topics
    for message in bag.messages():
        if message.topic not in topics:
            try:
                profiles = yaml.safe_load(message.channel.metadata.get("offered_qos_profiles", "")) or []
            except yaml.YAMLError:
                profiles = []
            topics[message.topic] = {"type": message.type_name, "offered_qos_profiles": profiles}
    return topics
