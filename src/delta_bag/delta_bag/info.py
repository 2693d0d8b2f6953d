"""``ros2 bag info`` for this project's bags: what rosbag2's ``ros2 bag info`` prints, plus the
integrity verdict of delta_bag's reader.

Like rosbag2 it reports what metadata.yaml says (files, size, storage, distribution, duration,
start and end, message count, per topic its type, count and serialization format, and the
compression); without a metadata.yaml it reports what the storage files hold, as
``ros2 bag reindex`` would write it. Below that, one line more than rosbag2 gives: the bag's
integrity (every chunk's CRC, lengths and counts checked against what metadata.yaml promises,
``delta_bag.integrity``). Times are log times, printed in UTC as ``Mon DD YYYY HH:MM:SS.fff``
with the seconds since the epoch in brackets, as rosbag2 prints them.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

from delta_bag.errors import BagError
from delta_bag.metadata import BagMetadata
from delta_bag.reader import rebuild_metadata, scan_bag

__all__ = ["format_info", "main"]

LABEL_WIDTH = 19  # rosbag2 aligns its values one column after "Topic information: "


def _size(n_bytes: int) -> str:
    """Bytes in rosbag2's units (B, KiB, MiB, GiB), one decimal."""
    value = float(n_bytes)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024.0 or unit == "GiB":
            return f"{value:.1f} {unit}" if unit != "B" else f"{n_bytes} B"
        value /= 1024.0
    raise AssertionError("unreachable")


def _time(ns: int) -> str:
    """``Mon DD YYYY HH:MM:SS.mmm (s.nnnnnnnnn)`` in UTC."""
    moment = datetime.fromtimestamp(ns // 1_000_000_000, UTC)
    frac = ns % 1_000_000_000
    return f"{moment:%b %d %Y %H:%M:%S}.{frac // 1_000_000:03d} ({ns // 1_000_000_000}.{frac:09d})"


def format_info(metadata: BagMetadata, files: Sequence[Path], integrity: str) -> list[str]:
    """The lines of ``bag info`` for a bag described by ``metadata`` with storage ``files``."""

    def row(label: str, value: str) -> str:
        return f"{label + ':':<{LABEL_WIDTH}}{value}"

    lines = [row("Files", ", ".join(f.name for f in files) if files else "(none)")]
    lines.append(row("Bag size", _size(sum(f.stat().st_size for f in files if f.is_file()))))
    lines.append(row("Storage id", metadata.storage_identifier))
    lines.append(row("ROS Distro", metadata.ros_distro))
    lines.append(row("Duration", f"{metadata.duration_ns / 1e9:.9f}s"))
    start, end = metadata.starting_time_ns, metadata.starting_time_ns + metadata.duration_ns
    lines.append(row("Start", _time(start) if metadata.message_count else "-"))
    lines.append(row("End", _time(end) if metadata.message_count else "-"))
    lines.append(row("Messages", str(metadata.message_count)))
    topics = [
        f"Topic: {t.topic_metadata.name} | Type: {t.topic_metadata.type} | "
        f"Count: {t.message_count} | Serialization Format: {t.topic_metadata.serialization_format}"
        for t in metadata.topics_with_message_count
    ]
    lines.append(row("Topic information", topics[0] if topics else ""))
    lines += [" " * LABEL_WIDTH + t for t in topics[1:]]
    compression = (
        f"{metadata.compression_format} ({metadata.compression_mode})"
        if metadata.compression_format
        else "none"
    )
    lines.append(row("Compression", compression))
    lines.append(row("Integrity", integrity))
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run delta_bag info BAG`` (``ros2 bag info BAG`` in the stand-in)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if "--ros-args" in args:
        args = args[: args.index("--ros-args")]
    parser = argparse.ArgumentParser(
        prog="ros2 bag info", description=__doc__.split("\n\n")[0].replace("``", "")
    )
    parser.add_argument("bag", help="bag directory (or a bare .mcap file)")
    options = parser.parse_args(args)
    try:
        scanned = scan_bag(options.bag)
    except (BagError, OSError) as error:
        print(f"[bag info] refused: {error}", file=sys.stderr)
        return 2
    metadata = scanned.metadata_yaml or rebuild_metadata(scanned.scans, scanned.compressions)
    verdict = scanned.integrity
    text = "intact (CRCs, lengths and counts checked)" if verdict.ok else verdict.summary()
    if scanned.metadata_yaml is None:
        text += "; no metadata.yaml: the figures above are what the files hold"
    print("\n".join(format_info(metadata, list(scanned.files), text)))
    return 0 if verdict.ok else 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
