"""``swingboard-bag reindex BAG``: make a bag cut off by a crash whole again (like ``ros2 bag reindex``).

A SIGKILLed recorder leaves .mcap files without summary and footer (only a sequential reader
reads them: rosbags fails with "File end magic is invalid", mcap's indexed reader finds 0
messages) and a metadata.yaml up to ``metadata_interval`` old. Reindexing reads every file with
the project's tolerant reader (:class:`~swingboard_recorder.bag_reader.Bag`: every intact chunk,
damaged ones skipped), rewrites each file that has no footer with the same schemas, channels,
metadata records and messages plus a summary, indexes and footer (atomically: a temporary file
renamed over the old one), and writes a metadata.yaml that counts what the files now hold.
Files that already end properly and hold no damaged chunk are left as they are; a file with a
damaged chunk is rewritten without it (the rest kept). No rclpy.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import sys

import yaml
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, IndexType, Writer

from .bag_reader import Bag, BagReadError
from .bag_writer import LIBRARY, PROFILE
from .rosbag2_format import (ROS_DISTRO, ROSBAG2_METADATA_RECORD, FileInfo, TopicInfo, bag_metadata,
                             dump_bag_metadata, write_metadata_file)


def _qos(channel) -> list:
    text = (channel.metadata or {}).get("offered_qos_profiles", "")
    try:
        value = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []
    return value if isinstance(value, list) else []


def reindex(directory: str | pathlib.Path) -> dict:
    """Rewrite the bag in ``directory`` with summaries and a true metadata.yaml; the new metadata.

    Raises
    ------
    BagReadError
        No readable .mcap file in the directory.
    """
    directory = pathlib.Path(directory)
    if not directory.is_dir():
        raise BagReadError(f"{directory}: not a bag directory")
    files = sorted(directory.glob("*.mcap"))
    if not files:
        raise BagReadError(f"{directory}: no .mcap file")
    topics: dict[str, TopicInfo] = {}
    infos: list[FileInfo] = []
    problems: list[str] = []
    for path in files:
        bag = Bag(path)
        messages = list(bag.messages())
        problems += bag.problems
        info = FileInfo(path=path.name)
        for message in messages:
            info.add(message.log_time)
            topic = topics.get(message.topic)
            if topic is None:
                topic = topics[message.topic] = TopicInfo(
                    name=message.topic, type=message.type_name, offered_qos_profiles=_qos(message.channel),
                    type_description_hash=(message.channel.metadata or {}).get("topic_type_hash", ""))
            topic.message_count += 1
        infos.append(info)
        if path in bag.complete_files and path not in bag.damaged_files:
            continue
        _rewrite(path, messages, bag.records, infos, topics)
    metadata = bag_metadata(infos, list(topics.values()))
    write_metadata_file(directory, metadata)
    metadata["problems"] = problems
    return metadata


def _rewrite(path: pathlib.Path, messages, records: dict, infos, topics) -> None:
    temporary = path.with_name(path.name + ".reindex.tmp")
    with open(temporary, "wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD, index_types=IndexType.ALL, enable_crcs=True)
        writer.start(profile=PROFILE, library=f"{LIBRARY} {LIBRARY_IDENTIFIER} (reindexed)")
        schema_ids, channel_ids = {}, {}
        for name, data in records.items():
            if name != ROSBAG2_METADATA_RECORD:
                writer.add_metadata(name, data)
        for message in messages:
            schema = message.schema
            key = (schema.name, schema.encoding, schema.data) if schema else None
            if key not in schema_ids:
                schema_ids[key] = writer.register_schema(schema.name, schema.encoding, schema.data) if schema else 0
            channel = message.channel
            ckey = (channel.topic, channel.message_encoding, key)
            if ckey not in channel_ids:
                channel_ids[ckey] = writer.register_channel(channel.topic, channel.message_encoding,
                                                            schema_ids[key], dict(channel.metadata or {}))
            writer.add_message(channel_ids[ckey], log_time=message.log_time, data=message.data,
                               publish_time=message.publish_time)
        metadata = bag_metadata(infos, list(topics.values()))
        writer.add_metadata(ROSBAG2_METADATA_RECORD, {"serialized_metadata": dump_bag_metadata(metadata),
                                                      "ROS_DISTRO": ROS_DISTRO})
        writer.finish()
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(temporary, path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="swingboard-bag", description="bag maintenance")
    commands = parser.add_subparsers(dest="command", required=True)
    command = commands.add_parser("reindex", help="rewrite a bag cut off by a crash with summaries and a "
                                  "true metadata.yaml")
    command.add_argument("bag", type=pathlib.Path)
    args = parser.parse_args(argv)
    try:
        metadata = reindex(args.bag)
    except BagReadError as error:
        print(f"swingboard-bag: {error}", file=sys.stderr)
        return 1
    for problem in metadata["problems"]:
        print(f"swingboard-bag: note: {problem}", file=sys.stderr)
    print(f"{args.bag}: {metadata['message_count']} messages on {len(metadata['topics_with_message_count'])} "
          f"topics in {len(metadata['files'])} file(s), metadata.yaml rewritten")
    return 0


if __name__ == "__main__":
    sys.exit(main())
