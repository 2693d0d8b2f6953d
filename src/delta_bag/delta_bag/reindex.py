"""``ros2 run delta_bag reindex BAG``: rebuild a bag's metadata.yaml and repair its torn files,
never losing intact data.

Like ``ros2 bag reindex``, which rebuilds metadata.yaml from the storage files. Every storage
file of the directory (``*.mcap``, ``*.mcap.zstd``, in split order; metadata.yaml's own list is
not trusted) is scanned record by record (:mod:`delta_bag.integrity`), then:

- a complete file (its footer intact) is never rewritten, damaged or not: as with rosbag2's
  reindex, only metadata.yaml is. Its damage stays where it is, visible to every reader (which
  refuses the bag, or salvages around the damage); metadata.yaml counts what the file's
  indexes record, the messages of its unreadable chunks included;
- a torn file (no footer: its recorder was killed, or it was cut short) is rewritten into a
  complete MCAP file holding the messages of EVERY intact chunk, before and after any damaged
  stretch, in file order, with their log and publish times, schemas and channels, a final
  ``rosbag2`` record and a full summary (through a temporary file and a rename); the original
  is kept beside it as ``NAME_0.mcap.orig`` (``NAME_0.mcap.orig.1``, ... if that exists), and
  is never deleted. A file-compressed torn file (its zstd stream cut short) is not rewritten:
  metadata.yaml only, and what followed the cut is reported lost;
- metadata.yaml (version 9) is then written from what the files hold.

Exit code: 0 when nothing was lost; 3 when something was (each damaged or cut stretch is named:
file, chunk, byte offset, log-time range, message count where the file tells it; then the
totals); 1 when the directory is not a bag or a file cannot be read at all.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from delta_bag.errors import BagError
from delta_bag.integrity import FileScan, LostRegion, format_log_time, scan_file
from delta_bag.metadata import METADATA_FILENAME, BagMetadata, write_metadata
from delta_bag.qos import parse_qos_profiles
from delta_bag.reader import last_rosbag2_metadata, rebuild_metadata, scan_bag
from delta_bag.storage import ordered_storage_files
from delta_bag.writer import McapBagFile

__all__ = ["EXIT_LOST", "ReindexResult", "reindex", "main"]

EXIT_LOST = 3
"""Exit code of ``reindex`` when something could not be kept."""


@dataclass(frozen=True)
class ReindexResult:
    """What reindexing did and what could not be kept."""

    metadata: BagMetadata  # the metadata.yaml written
    rewritten: tuple[str, ...]  # torn files rewritten into complete ones
    originals: tuple[Path, ...]  # where each rewritten file's original is kept
    kept_damaged: tuple[str, ...]  # complete files with unreadable chunks, left as they are
    problems: tuple[str, ...]  # per file: why it is torn, and each lost stretch
    lost: tuple[LostRegion, ...]  # every stretch that could not be kept (or read)
    warnings: tuple[str, ...]  # damage that lost no message

    @property
    def lost_messages(self) -> int:
        """Messages known to be lost (the stretches whose count the file tells)."""
        return sum(r.messages or 0 for r in self.lost)

    @property
    def anything_lost(self) -> bool:
        return bool(self.lost)

    def loss_summary(self) -> str:
        """One line: how much was lost (messages, chunks, log-time range)."""
        if not self.lost:
            return "nothing lost"
        unknown = sum(r.messages is None for r in self.lost)
        chunks = sum(r.chunk is not None for r in self.lost)
        starts = [r.start_ns for r in self.lost if r.start_ns is not None]
        ends = [r.end_ns for r in self.lost if r.end_ns is not None]
        span = (
            f", log time {format_log_time(min(starts))}-{format_log_time(max(ends))} s"
            if starts and ends
            else ""
        )
        count = f"{self.lost_messages} messages"
        if unknown:
            unknown_part = f"an unknown number of messages in {unknown} stretch(es)"
            count = f"{count} and {unknown_part}" if self.lost_messages else unknown_part
        return f"lost {count} in {chunks} chunk(s){span}"


def _free_name(path: Path) -> Path:
    if not path.exists():
        return path
    k = 1
    while path.with_name(f"{path.name}.{k}").exists():
        k += 1
    return path.with_name(f"{path.name}.{k}")


def _rewrite(path: Path, scan: FileScan, custom_data: dict[str, str], ros_distro: str) -> Path:
    """Rewrite torn ``path`` from its readable records; returns where the original is kept."""
    tmp = path.with_name(f".{path.name}.reindex.tmp")
    tmp.unlink(missing_ok=True)
    out = McapBagFile(
        tmp,
        compression="zstd" if "zstd" in scan.chunk_compressions else "none",
        custom_data=custom_data,
        ros_distro=ros_distro,
        initial_record=False,
        file_name=path.name,
    )
    try:
        topics: dict[int, str] = {}
        for channel_id in sorted(scan.channels):  # registration order
            channel = scan.channels[channel_id]
            schema = scan.schemas.get(channel.schema_id)
            if schema is None:
                continue  # rosbag2 never writes a channel without a schema
            out.add_topic(
                channel.topic,
                schema.name,
                offered_qos_profiles=parse_qos_profiles(
                    channel.metadata.get("offered_qos_profiles", "")
                ),
                type_hash=channel.metadata.get("topic_type_hash", ""),
                message_definition=schema.data.decode("utf-8"),
                serialization_format=channel.message_encoding,
                definition_encoding=schema.encoding,
                raw_qos=channel.metadata.get("offered_qos_profiles", ""),
            )
            topics[channel_id] = channel.topic
        for log_ns, publish_ns, channel_id, data in scan.messages:  # file order
            if channel_id in topics:
                out.write(topics[channel_id], bytes(data), log_ns, publish_ns)
        out.close()
    except BaseException:
        out.abandon()
        tmp.unlink(missing_ok=True)
        raise
    original = _free_name(path.with_name(path.name + ".orig"))
    path.rename(original)
    tmp.replace(path)
    return original


def reindex(bag_dir: str | Path, *, rewrite: bool = True) -> ReindexResult:
    """Rebuild ``bag_dir/metadata.yaml``; by default also rewrite torn files (never a
    complete one), keeping their originals.

    Parameters
    ----------
    bag_dir : str or Path
        The bag directory.
    rewrite : bool
        Rewrite torn files into complete ones (default True); the originals are kept.

    Returns
    -------
    ReindexResult
        The metadata written, the files rewritten and their kept originals, and everything
        that could not be kept.

    Raises
    ------
    BagError
        Not a directory, no storage file in it, or a file that is not MCAP at all.
    """
    bag_dir = Path(bag_dir)
    if not bag_dir.is_dir():
        raise BagError(f"reindex needs a bag directory, {bag_dir} is not one")
    files = ordered_storage_files(bag_dir)
    if not files:
        raise BagError(f"{bag_dir} holds no .mcap file")
    scanned = scan_bag(bag_dir, files)
    previous = last_rosbag2_metadata(scanned.scans)
    custom = dict(previous.custom_data) if previous is not None else {}
    distro = (previous.ros_distro if previous is not None else "") or "jazzy"
    problems: list[str] = []
    lost: list[LostRegion] = []
    final: list[FileScan] = []
    rewritten: list[str] = []
    originals: list[Path] = []
    complete: list[bool] = []
    kept_damaged: list[str] = []
    for path, compression, scan in zip(scanned.files, scanned.compressions, scanned.scans):
        if scan.torn is not None:
            problems.append(scan.torn)
        problems += [r.describe() for r in scan.lost]
        lost += scan.lost
        if scan.cut_stream is not None:  # what followed in the compressed file is lost
            problems.append(scan.cut_stream)
            lost.append(
                LostRegion(
                    file=scan.name,
                    offset=scan.size,
                    length=0,
                    reason="is where its zstd stream breaks off: the rest of the file is lost",
                    start_ns=scan.last_log_ns(),
                    bounded=True,
                )
            )
        complete.append(scan.footer_ok)
        if scan.footer_ok and scan.lost:
            kept_damaged.append(path.name)
        if scan.footer_ok or not rewrite or compression:
            final.append(scan)
            continue
        originals.append(_rewrite(path, scan, custom, distro))
        rewritten.append(path.name)
        final.append(scan_file(path.read_bytes(), path.name))
    metadata = rebuild_metadata(final, scanned.compressions, with_unreadable=complete)
    write_metadata(bag_dir, metadata)
    return ReindexResult(
        metadata=metadata,
        rewritten=tuple(rewritten),
        originals=tuple(originals),
        kept_damaged=tuple(kept_damaged),
        problems=tuple(problems),
        lost=tuple(lost),
        warnings=tuple(w for s in scanned.scans for w in s.warnings),
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run delta_bag reindex BAG [--no-rewrite]``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if "--ros-args" in args:
        args = args[: args.index("--ros-args")]
    parser = argparse.ArgumentParser(
        prog="ros2 run delta_bag reindex", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("bag", help="bag directory")
    parser.add_argument(
        "--no-rewrite",
        action="store_true",
        help="only write metadata.yaml; leave torn files as they are",
    )
    options = parser.parse_args(args)
    try:
        result = reindex(options.bag, rewrite=not options.no_rewrite)
    except (BagError, OSError) as error:
        print(f"[reindex] refused: {error}", file=sys.stderr)
        return 2  # a user error (a path that is no bag, a form it does not read): as analyze
    meta = result.metadata
    for problem in result.problems:
        print(f"[reindex] {problem}")
    for warning in result.warnings:
        print(f"[reindex] note: {warning}")
    for name in result.kept_damaged:
        print(
            f"[reindex] {name} is complete (its footer is intact): not rewritten, as rosbag2's "
            "reindex rewrites only metadata.yaml; its unreadable chunks stay in it, readers "
            "refuse the bag or salvage around them"
        )
    for name, original in zip(result.rewritten, result.originals):
        print(
            f"[reindex] rewrote {name} with every intact chunk; the original is kept as "
            f"{original.name}"
        )
    print(
        f"[reindex] {options.bag}: {meta.message_count} messages on "
        f"{len(meta.topics_with_message_count)} topics, duration {meta.duration_ns / 1e9:.3f} s; "
        f"wrote {Path(options.bag) / METADATA_FILENAME}"
    )
    for info in meta.topics_with_message_count:
        print(f"  {info.topic_metadata.name} ({info.topic_metadata.type}): {info.message_count}")
    if result.anything_lost:
        print(f"[reindex] {result.loss_summary()}: see above", file=sys.stderr)
        return EXIT_LOST
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
