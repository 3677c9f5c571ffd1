"""rosbag2's bag metadata (``metadata.yaml``, version 9 as ROS 2 Jazzy writes it) and QoS records.

The same metadata goes into every MCAP file as the Metadata record named ``rosbag2`` (key
``serialized_metadata``, the YAML of the ``BagMetadata`` without its top-level key), which is how
rosbag2's MCAP plugin reads a file without its ``metadata.yaml``. Channel metadata carries
``offered_qos_profiles`` (YAML list of the publishers' QoS) and ``topic_type_hash``.
"""
from __future__ import annotations

import dataclasses
import os
import pathlib
from typing import Any, Iterable

import yaml

METADATA_VERSION = 9
STORAGE_IDENTIFIER = "mcap"
METADATA_FILE = "metadata.yaml"
ROSBAG2_METADATA_RECORD = "rosbag2"
ROS_DISTRO = os.environ.get("ROS_DISTRO", "jazzy")
# rmw's RMW_DURATION_INFINITE as rosbag2 writes it (sec, nsec).
INFINITE_DURATION = {"sec": 9223372036, "nsec": 854775807}
_INFINITE_NS = 9223372036854775807


class MetadataError(ValueError):
    """A metadata.yaml that is not rosbag2 bag metadata this tool can use."""


def _qos_duration(nanoseconds: int | None) -> dict[str, int]:
    # rclpy reports "unspecified" as 0 ns; DDS treats it as infinite, and so does rosbag2.
    if not nanoseconds or nanoseconds >= _INFINITE_NS:
        return dict(INFINITE_DURATION)
    return {"sec": nanoseconds // 1_000_000_000, "nsec": nanoseconds % 1_000_000_000}


def _policy(value: Any) -> str:
    name = getattr(value, "name", str(value)).lower()
    return "unknown" if name in ("", "unknown") else name


def qos_record(profile: Any) -> dict[str, Any]:
    """A rosbag2 QoS record from a QoS profile with rclpy's attribute names (duck-typed).

    Parameters
    ----------
    profile
        ``rclpy.qos.QoSProfile`` (e.g. from ``get_publishers_info_by_topic``); durations are read
        through their ``nanoseconds`` attribute, policies through their enum ``name``.
    """
    def nanoseconds(attribute: str) -> int | None:
        value = getattr(profile, attribute, None)
        return None if value is None else int(getattr(value, "nanoseconds", value))

    return {
        "history": _policy(profile.history),
        "depth": int(profile.depth),
        "reliability": _policy(profile.reliability),
        "durability": _policy(profile.durability),
        "deadline": _qos_duration(nanoseconds("deadline")),
        "lifespan": _qos_duration(nanoseconds("lifespan")),
        "liveliness": _policy(profile.liveliness),
        "liveliness_lease_duration": _qos_duration(nanoseconds("liveliness_lease_duration")),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def dump_qos_profiles(profiles: Iterable[dict[str, Any]]) -> str:
    """The channel-metadata string ``offered_qos_profiles`` (YAML list, rosbag2 version 9)."""
    return yaml.safe_dump(list(profiles), sort_keys=False, default_flow_style=False)


@dataclasses.dataclass
class TopicInfo:
    """One recorded topic: what rosbag2 keeps as ``topic_metadata`` plus its message count."""

    name: str
    type: str
    offered_qos_profiles: list[dict[str, Any]]
    type_description_hash: str = ""
    serialization_format: str = "cdr"
    message_count: int = 0

    def record(self, message_count: int | None = None) -> dict[str, Any]:
        return {
            "topic_metadata": {
                "name": self.name,
                "type": self.type,
                "serialization_format": self.serialization_format,
                "offered_qos_profiles": list(self.offered_qos_profiles),
                "type_description_hash": self.type_description_hash,
            },
            "message_count": self.message_count if message_count is None else message_count,
        }


@dataclasses.dataclass
class FileInfo:
    """One storage file of the bag: relative path, first message time, duration, count (ns)."""

    path: str
    starting_time: int = 0
    end_time: int = 0
    message_count: int = 0

    def add(self, log_time: int) -> None:
        if self.message_count == 0 or log_time < self.starting_time:
            self.starting_time = log_time
        self.end_time = max(self.end_time, log_time)
        self.message_count += 1

    @property
    def duration(self) -> int:
        return max(0, self.end_time - self.starting_time) if self.message_count else 0

    def record(self) -> dict[str, Any]:
        return {"path": self.path, "starting_time": {"nanoseconds_since_epoch": self.starting_time},
                "duration": {"nanoseconds": self.duration}, "message_count": self.message_count}


def bag_metadata(files: list[FileInfo], topics: list[TopicInfo],
                 custom_data: dict[str, str] | None = None) -> dict[str, Any]:
    """rosbag2 ``BagMetadata`` (version 9) of a bag made of ``files`` holding ``topics``."""
    used = [f for f in files if f.message_count]
    start = min((f.starting_time for f in used), default=0)
    end = max((f.end_time for f in used), default=0)
    return {
        "version": METADATA_VERSION,
        "storage_identifier": STORAGE_IDENTIFIER,
        "duration": {"nanoseconds": max(0, end - start)},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f.message_count for f in files),
        "topics_with_message_count": [t.record() for t in topics],
        "compression_format": "",   # rosbag2 file/message compression: none (MCAP chunks are)
        "compression_mode": "",
        "relative_file_paths": [f.path for f in files],
        "files": [f.record() for f in files],
        "custom_data": dict(custom_data or {}),
        "ros_distro": ROS_DISTRO,
    }


def dump_bag_metadata(metadata: dict[str, Any]) -> str:
    """YAML of ``BagMetadata`` without the top key (the ``serialized_metadata`` of the record)."""
    return yaml.safe_dump(metadata, sort_keys=False, default_flow_style=False)


def write_metadata_file(directory: pathlib.Path, metadata: dict[str, Any]) -> pathlib.Path:
    """Write ``<directory>/metadata.yaml`` atomically (a reader never sees half a file)."""
    path = pathlib.Path(directory) / METADATA_FILE
    temporary = path.with_suffix(".yaml.tmp")
    temporary.write_text(yaml.safe_dump({"rosbag2_bagfile_information": metadata},
                                        sort_keys=False, default_flow_style=False))
    os.replace(temporary, path)
    return path


_REQUIRED = ("version", "storage_identifier", "relative_file_paths", "topics_with_message_count",
             "message_count", "duration", "starting_time")


def read_metadata_file(directory: pathlib.Path) -> dict[str, Any]:
    """Read and check ``<directory>/metadata.yaml``; returns the ``BagMetadata`` mapping.

    Raises
    ------
    MetadataError
        Missing file, not YAML, not rosbag2 metadata, or a storage other than MCAP.
    """
    path = pathlib.Path(directory) / METADATA_FILE
    try:
        document = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise MetadataError(f"{path}: no metadata.yaml") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        raise MetadataError(f"{path}: not readable YAML ({error.__class__.__name__})") from None
    info = document.get("rosbag2_bagfile_information") if isinstance(document, dict) else None
    if not isinstance(info, dict):
        raise MetadataError(f"{path}: no rosbag2_bagfile_information mapping")
    missing = [key for key in _REQUIRED if key not in info]
    if missing:
        raise MetadataError(f"{path}: missing {', '.join(missing)}")
    if info["storage_identifier"] != STORAGE_IDENTIFIER:
        raise MetadataError(f"{path}: storage {info['storage_identifier']!r}, expected mcap")
    return info
