"""``ros2 run delta_bag reindex BAG``: repair a bag whose recorder was killed.

A recorder stopped by SIGKILL (or a power cut) leaves its MCAP file without summary and
footer, possibly ending in a torn chunk, and leaves no metadata.yaml. Every chunk before the
tear is complete in the file (the writer hands whole chunks to the OS). Reindexing:

1. scans each ``*.mcap`` of the directory record by record and keeps the complete records
   (a chunk counts only if it is whole and its CRC checks: :class:`delta_bag.reader.McapScan`);
2. rewrites each file that has no footer into a complete MCAP (same schemas, channels,
   messages, order and timestamps; a final ``rosbag2`` record; summary with statistics and
   indexes) through a temporary file and an atomic rename, unless ``--no-rewrite``;
3. writes metadata.yaml (version 9) rebuilt from the records: topics from the channels (QoS
   and type hash from their metadata), counts and times from the messages.

Like ``ros2 bag reindex``, which rebuilds metadata.yaml from the storage files.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Channel, Message, Schema

from delta_bag.errors import BagError
from delta_bag.metadata import METADATA_FILENAME, BagMetadata, write_metadata
from delta_bag.reader import McapScan, ordered_mcap_files, scan_bag
from delta_bag.writer import _McapBagFile

__all__ = ["ReindexResult", "reindex", "main"]


@dataclass(frozen=True)
class ReindexResult:
    """What reindexing did."""

    metadata: BagMetadata  # the metadata.yaml written
    rewritten: tuple[str, ...]  # files that had no footer and were rewritten
    problems: tuple[str, ...]  # per file, why its scan stopped early


def _rewrite(path: Path, custom_data: dict[str, str], ros_distro: str) -> int:
    """Rewrite ``path`` keeping its complete records; returns the messages kept."""
    tmp = path.with_name(f".{path.name}.reindex.tmp")
    if tmp.exists():
        tmp.unlink()
    out = _McapBagFile(
        tmp,
        custom_data=custom_data,
        ros_distro=ros_distro,
        initial_record=False,
        file_name=path.name,
    )
    try:
        schemas: dict[int, Schema] = {}
        topics: dict[int, str] = {}
        for record in McapScan(path).records():
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                schema = schemas.get(record.schema_id)
                if schema is None:
                    continue  # rosbag2 never writes a channel without a schema
                out.add_topic(
                    record.topic,
                    schema.name,
                    type_hash=record.metadata.get("topic_type_hash", ""),
                    message_definition=schema.data.decode("utf-8"),
                    serialization_format=record.message_encoding,
                    definition_encoding=schema.encoding,
                    raw_qos=record.metadata.get("offered_qos_profiles", ""),
                    offered_qos_profiles=_profiles(record),
                )
                topics[record.id] = record.topic
            elif isinstance(record, Message) and record.channel_id in topics:
                out.write(
                    topics[record.channel_id], record.data, record.log_time, record.publish_time
                )
        out.close()
    except BaseException:
        out.abandon()
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(path)
    return out.message_count


def _profiles(channel: Channel) -> list:
    from delta_bag.qos import parse_qos_profiles

    return parse_qos_profiles(channel.metadata.get("offered_qos_profiles", ""))


def reindex(bag_dir: str | Path, *, rewrite: bool = True) -> ReindexResult:
    """Rebuild ``bag_dir/metadata.yaml`` (and, by default, complete torn MCAP files).

    Parameters
    ----------
    bag_dir : str or Path
        The bag directory.
    rewrite : bool
        Rewrite files without a footer into complete MCAP files (default True).

    Returns
    -------
    ReindexResult
        The metadata written, the files rewritten, and why each torn scan stopped.

    Raises
    ------
    BagFormatError
        No .mcap file in the directory, or a file is not MCAP at all.
    """
    bag_dir = Path(bag_dir)
    if not bag_dir.is_dir():
        raise BagError(f"reindex needs a bag directory, {bag_dir} is not one")
    files = ordered_mcap_files(bag_dir)
    if not files:
        raise BagError(f"{bag_dir} holds no .mcap file")
    scanned = scan_bag(files)
    problems = tuple(f"{s.path.name}: {s.problem}" for s in scanned.scans if s.problem)
    rewritten = []
    if rewrite:
        for scan in scanned.scans:
            if not scan.complete:
                _rewrite(scan.path, dict(scanned.metadata.custom_data), scanned.metadata.ros_distro)
                rewritten.append(scan.path.name)
    write_metadata(bag_dir, scanned.metadata)
    return ReindexResult(metadata=scanned.metadata, rewritten=tuple(rewritten), problems=problems)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run delta_bag reindex BAG [--no-rewrite]``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if "--ros-args" in args:
        args = args[: args.index("--ros-args")]
    parser = argparse.ArgumentParser(prog="reindex", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", help="bag directory")
    parser.add_argument(
        "--no-rewrite",
        action="store_true",
        help="only write metadata.yaml; leave torn .mcap files as they are",
    )
    options = parser.parse_args(args)
    try:
        result = reindex(options.bag, rewrite=not options.no_rewrite)
    except (BagError, OSError) as error:
        print(f"[reindex] {error}", file=sys.stderr)
        return 1
    meta = result.metadata
    for problem in result.problems:
        print(f"[reindex] {problem}")
    for name in result.rewritten:
        print(f"[reindex] rewrote {name} up to its last complete chunk")
    print(
        f"[reindex] {options.bag}: {meta.message_count} messages on "
        f"{len(meta.topics_with_message_count)} topics, duration {meta.duration_ns / 1e9:.3f} s; "
        f"wrote {Path(options.bag) / METADATA_FILENAME}"
    )
    for info in meta.topics_with_message_count:
        print(f"  {info.topic_metadata.name} ({info.topic_metadata.type}): {info.message_count}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
