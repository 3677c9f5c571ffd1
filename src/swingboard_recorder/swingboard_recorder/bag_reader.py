"""Reading a recorded bag (directory or single .mcap) record by record with mcap's record types, no rclpy.

The records are walked in file order on purpose: that needs no summary section, so a file cut
off by a crash is read up to its last complete record, and damage does not lose the rest: a
chunk that fails to decompress or its CRC is skipped and the reading goes on with the next
record; where the record framing itself is broken, the reading goes on at the next intact chunk
(one whose CRC holds); only a cut-off end stops it. Every problem found is
kept in :attr:`Bag.problems` for the tools to print, and so is a file whose messages are not in
log-time order (what ``mcap doctor --strict-message-order`` checks; rosbag2 and the recorder
write them in that order).
"""
from __future__ import annotations

import dataclasses
import io
import mmap
import os
import pathlib
import re
import struct
import zlib

import zstandard
from typing import Any, Iterator

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, ChunkIndex, DataEnd, Footer, Header,
                          Message, MessageIndex, Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)
from mcap.stream_reader import breakup_chunk
from mcap_ros2.decoder import DecoderFactory

from .rosbag2_format import METADATA_FILE, MetadataError, read_metadata_file

# What damaged data raises while it is read: a corrupted chunk fails in zstd or lz4 (lz4.frame
# raises a plain RuntimeError, so RuntimeError is caught around decompression but BagReadError,
# also a RuntimeError, is always raised outside these try blocks).
_READ_ERRORS = (McapError, EOFError, struct.error, ValueError, zlib.error, OSError, MemoryError,
                UnicodeDecodeError, KeyError, IndexError, zstandard.ZstdError, RuntimeError)


_MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")            # opcode, content length
_FOOTER_SIZE = 8 + 8 + 4                       # summary start, summary offset start, summary CRC
_CHUNK_OPCODE = bytes([Opcode.CHUNK])
_COMPRESSIONS = ("", "zstd", "lz4")
_RECORD_TYPES = {Opcode.HEADER: Header, Opcode.FOOTER: Footer, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel,
                 Opcode.MESSAGE: Message, Opcode.CHUNK: Chunk, Opcode.MESSAGE_INDEX: MessageIndex,
                 Opcode.CHUNK_INDEX: ChunkIndex, Opcode.ATTACHMENT: Attachment,
                 Opcode.ATTACHMENT_INDEX: AttachmentIndex, Opcode.STATISTICS: Statistics,
                 Opcode.METADATA: Metadata, Opcode.METADATA_INDEX: MetadataIndex, Opcode.DATA_END: DataEnd,
                 Opcode.SUMMARY_OFFSET: SummaryOffset}


def _span(chunk: Chunk) -> str:
    """The log-time span a chunk header claims, for a problem text."""
    return (f"log time {chunk.message_start_time * 1e-9:.3f}..{chunk.message_end_time * 1e-9:.3f} s, "
            f"{len(chunk.data)} bytes")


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
        self.damaged_files: list[pathlib.Path] = []    # files with a skipped damaged part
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
        try:
            stream = open(path, "rb")
        except OSError as error:
            raise BagReadError(f"{path.name}: cannot open ({error.strerror})") from None
        with stream:
            size = os.fstat(stream.fileno()).st_size
            if size < len(_MAGIC) + _RECORD_HEAD.size:
                raise BagReadError(f"{path.name}: not an MCAP file (only {size} bytes)")
            with mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ) as data:
                yield from self._read_records(path, data, wanted)

    def _read_records(self, path: pathlib.Path, data, wanted) -> Iterator[RawMessage]:
        """Every message of one mapped file; a damaged chunk is skipped, the reading goes on.

        The records are walked one by one (opcode, length, content). A chunk whose content does
        not decompress or fails its CRC is a problem and its messages are lost, the next record
        is read after it. Where the framing itself is broken (a length that leads nowhere, an
        unknown opcode), the next intact chunk is searched for byte by byte and the reading goes
        on there; only when none follows does the file end at the damage.
        """
        if data[:len(_MAGIC)] != _MAGIC:
            raise BagReadError(f"{path.name}: not an MCAP file (no MCAP magic)")
        first = self._record_at(data, len(_MAGIC))
        if first is None or not isinstance(first[0], Header):
            raise BagReadError(f"{path.name}: no MCAP header record")
        if first[0].profile != "ros2":
            raise BagReadError(f"{path.name}: MCAP profile {first[0].profile!r}, expected 'ros2' "
                               "(not a ROS 2 bag)")
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        self._summary_records(data, schemas, channels)   # channels of a damaged chunk stay known
        count, complete, skipped_chunks = 0, False, 0
        order = _OrderCheck()
        position = first[1]
        size = len(data)
        while position < size:
            found = self._record_at(data, position)
            if found is None or isinstance(found, BaseException):
                reason = "the file ends inside a record" if found is None else _describe(found)
                resumed = self._next_chunk(data, position + 1)
                if resumed is None:
                    self._note(f"{path.name}: damaged or cut off near byte {position} ({reason}); "
                               f"kept the {count} messages before it")
                    break
                self._note(f"{path.name}: damaged near byte {position} ({reason}); skipped "
                           f"{resumed - position} bytes to the next intact chunk and read on")
                skipped_chunks += 1
                position = resumed
                continue
            record, following = found
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except _READ_ERRORS as error:
                    self._note(f"{path.name}: damaged chunk at byte {position} ({_describe(error)}): its "
                               f"messages ({_span(record)}) skipped, the rest kept")
                    skipped_chunks += 1
                    position = following
                    continue
            else:
                inner = [record]
            for item in inner:
                if isinstance(item, Message):
                    channel = channels.get(item.channel_id)
                    if channel is None:
                        continue
                    count += 1
                    order.see(item.log_time, count)
                    if wanted is None or channel.topic in wanted:
                        schema = schemas.get(channel.schema_id)
                        yield RawMessage(channel.topic, schema.name if schema else "", item.log_time,
                                         item.publish_time, item.data, schema, channel)
                elif isinstance(item, Schema):
                    schemas[item.id] = item
                elif isinstance(item, Channel):
                    channels[item.id] = item
                elif isinstance(item, Metadata):
                    self.records.setdefault(item.name, dict(item.metadata))
                elif isinstance(item, Footer):
                    complete = True
            if complete:
                break
            position = following
        order.note(self._note, path)
        if complete:
            if path not in self.complete_files:
                self.complete_files.append(path)
        else:
            self._note(f"{path.name}: ends without summary and footer (recording was cut "
                       f"off); kept the {count} messages of its complete chunks")
        if skipped_chunks:
            if path not in self.damaged_files:
                self.damaged_files.append(path)
            self._note(f"{path.name}: {count} messages kept around {skipped_chunks} damaged part(s)")

    @staticmethod
    def _record_at(data, position: int):
        """``(record, next position)`` of the record at ``position``; None at the end of the data,
        the exception when it is not a readable record."""
        head = data[position:position + _RECORD_HEAD.size]
        if len(head) < _RECORD_HEAD.size:
            return None
        opcode, length = _RECORD_HEAD.unpack(head)
        start = position + _RECORD_HEAD.size
        if opcode not in _RECORD_TYPES:
            return McapError(f"unknown record opcode 0x{opcode:02x}")
        if length > len(data) - start:
            return None                      # cut off inside it, or a damaged length
        try:
            content = ReadDataStream(io.BytesIO(data[start:start + length]))
            kind = _RECORD_TYPES[opcode]
            record = kind.read(content, length) if kind is Message else kind.read(content)
        except _READ_ERRORS as error:
            return error
        return record, start + length

    def _next_chunk(self, data, position: int) -> int | None:
        """Position of the next chunk at or after ``position`` that reads with a valid CRC."""
        while True:
            position = data.find(_CHUNK_OPCODE, position)
            if position < 0:
                return None
            found = self._record_at(data, position)
            if found is not None and not isinstance(found, BaseException) and isinstance(found[0], Chunk) \
                    and found[0].compression in _COMPRESSIONS:
                try:
                    breakup_chunk(found[0], validate_crc=True)
                    return position
                except _READ_ERRORS:
                    pass
            position += 1

    def _summary_records(self, data, schemas: dict, channels: dict) -> None:
        """Schemas and channels from the summary section, when the file has an intact footer."""
        end = len(data) - len(_MAGIC)
        footer_at = end - _RECORD_HEAD.size - _FOOTER_SIZE
        if footer_at <= len(_MAGIC) or data[end:] != _MAGIC:
            return
        found = self._record_at(data, footer_at)
        if found is None or isinstance(found, BaseException) or not isinstance(found[0], Footer):
            return
        position = found[0].summary_start
        if not len(_MAGIC) < position < footer_at:
            return
        while position < footer_at:
            found = self._record_at(data, position)
            if found is None or isinstance(found, BaseException):
                return
            record, position = found
            if isinstance(record, Schema):
                schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                channels.setdefault(record.id, record)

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
