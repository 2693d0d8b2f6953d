"""Where a bag's storage files are, how they are stored, and whether this reader reads them.

A bag is a directory (metadata.yaml and its storage files, in ``relative_file_paths`` order;
without metadata.yaml, the ``NAME_<i>.mcap`` files in split order) or a bare storage file.
Read, as rosbag2 Jazzy writes them:

- storage_identifier ``mcap``: ``NAME_<i>.mcap``, MCAP chunks uncompressed, zstd or lz4
  (``ros2 bag record -s mcap --storage-preset-profile zstd_fast`` and the mcap library's own
  chunk compression; decoded in :mod:`delta_bag.integrity`);
- file compression (``ros2 bag record --compression-mode file --compression-format zstd``):
  metadata ``compression_mode: FILE`` (rosbag2 writes it upper-case and reads it in any case)
  and ``compression_format: zstd``; each storage file ``NAME_<i>.mcap.zstd`` is the zstd stream
  of the whole closed MCAP file (``relative_file_paths`` names the .zstd files, ``files[].path``
  keeps the .mcap names: rosbag2_compression's SequentialCompressionWriter). It is decompressed
  in memory; a stream that ends before its zstd frame does is a cut file, read as far as it
  decompresses and reported as such.

Refused with :class:`~delta_bag.errors.BagUnsupportedError`, naming what is not supported:
another storage (``sqlite3``, ``.db3`` files), per-message compression (``compression_mode:
MESSAGE``, which rosbag2's MCAP storage refuses too), another file-compression format or mode.
What a file's first bytes are decides how it is read (MCAP magic, zstd frame magic, SQLite
header); anything else is "not an MCAP file (bad magic)".
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from delta_bag.errors import BagFormatError, BagUnsupportedError
from delta_bag.metadata import METADATA_FILENAME, BagMetadata, parse_metadata_yaml

__all__ = [
    "MCAP_MAGIC",
    "StorageFile",
    "BagLayout",
    "resolve_bag",
    "ordered_storage_files",
    "load_storage_file",
    "sniff",
]

MCAP_MAGIC = b"\x89MCAP0\r\n"
ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
SQLITE_MAGIC = b"SQLite format 3\x00"
FILE_COMPRESSIONS = {"zstd": ".zstd"}
"""File-compression formats read, and the suffix rosbag2's compressor gives the file."""
_INDEX = re.compile(r"_(\d+)\.mcap(?:\.zstd)?$")


def sniff(head: bytes) -> str:
    """``"mcap"``, ``"zstd"``, ``"sqlite3"`` or ``"unknown"``, from a file's first bytes."""
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(ZSTD_MAGIC):
        return "zstd"
    if head.startswith(SQLITE_MAGIC):
        return "sqlite3"
    return "unknown"


@dataclass(frozen=True)
class StorageFile:
    """One storage file of a bag."""

    path: Path  # on disk
    compression: str = ""  # file compression named by metadata.yaml ("" or "zstd")

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def mcap_name(self) -> str:
        """The name of the MCAP file itself (``files[].path`` in metadata.yaml)."""
        for suffix in FILE_COMPRESSIONS.values():
            if self.name.endswith(".mcap" + suffix):
                return self.name[: -len(suffix)]
        return self.name


@dataclass(frozen=True)
class BagLayout:
    """A bag's directory, its metadata.yaml (if any) and its storage files in order."""

    path: Path  # as given: the directory or the bare file
    bag_dir: Path | None  # None for a bare storage file
    metadata: BagMetadata | None  # parsed metadata.yaml, None when there is none
    files: tuple[StorageFile, ...]


def _check_supported(metadata: BagMetadata, where: Path) -> str:
    """The file compression the metadata asks for ("" or "zstd"), or BagUnsupportedError."""
    if metadata.storage_identifier != "mcap":
        raise BagUnsupportedError(
            f"{where}: storage '{metadata.storage_identifier}' is not supported "
            "(only rosbag2's 'mcap' storage is read)"
        )
    mode = metadata.compression_mode.upper()
    fmt = metadata.compression_format.lower()
    if mode in ("", "NONE"):
        return ""
    if mode == "MESSAGE":
        raise BagUnsupportedError(
            f"{where}: compression_mode '{metadata.compression_mode}' (per-message "
            f"{metadata.compression_format or '?'} compression) is not supported; rosbag2's "
            "MCAP storage refuses it too (use chunk or file compression)"
        )
    if mode != "FILE":
        raise BagUnsupportedError(
            f"{where}: compression_mode '{metadata.compression_mode}' is not supported (none, FILE)"
        )
    if fmt not in FILE_COMPRESSIONS:
        raise BagUnsupportedError(
            f"{where}: file compression_format '{metadata.compression_format}' is not "
            f"supported (only {sorted(FILE_COMPRESSIONS)})"
        )
    return fmt


def ordered_storage_files(directory: Path) -> list[Path]:
    """The MCAP storage files (``*.mcap``, ``*.mcap.zstd``) of a directory in rosbag2's split
    order (NAME_0, NAME_1, ...); BagUnsupportedError if it holds only sqlite3 ``.db3`` files."""
    directory = Path(directory)
    files = [*directory.glob("*.mcap"), *directory.glob("*.mcap.zstd")]
    if not files and any(directory.glob("*.db3")):
        raise BagUnsupportedError(
            f"{directory} holds sqlite3 storage (.db3 files): not supported "
            "(only rosbag2's 'mcap' storage is read)"
        )
    return sorted(
        files,
        key=lambda p: (int(m.group(1)) if (m := _INDEX.search(p.name)) else -1, p.name),
    )


def resolve_bag(path: str | Path) -> BagLayout:
    """The layout of the bag at ``path`` (a directory or a bare storage file).

    Raises
    ------
    BagFormatError
        No bag there, metadata.yaml unreadable or naming a missing file.
    BagUnsupportedError
        A storage or compression this reader does not read.
    """
    path = Path(path)
    if path.is_file():
        if path.suffix == ".db3":
            raise BagUnsupportedError(
                f"{path}: sqlite3 storage (.db3) is not supported (only MCAP bags are read)"
            )
        return BagLayout(path, None, None, (StorageFile(path),))
    if not path.is_dir():
        raise BagFormatError(f"no bag at {path}: neither a directory nor a file")
    meta_path = path / METADATA_FILENAME
    if meta_path.is_file():
        metadata = parse_metadata_yaml(meta_path.read_text(encoding="utf-8"))
        compression = _check_supported(metadata, path)
        files = tuple(
            StorageFile(path / Path(p).name, compression) for p in metadata.relative_file_paths
        )
        missing = [str(f.path) for f in files if not f.path.is_file()]
        if missing:
            raise BagFormatError(f"{path}: metadata.yaml lists missing file(s) {missing}")
        return BagLayout(path, path, metadata, files)
    found = ordered_storage_files(path)
    if not found:
        raise BagFormatError(f"{path} holds no metadata.yaml and no .mcap file")
    return BagLayout(
        path,
        path,
        None,
        tuple(StorageFile(f, "zstd" if f.name.endswith(".zstd") else "") for f in found),
    )


def load_storage_file(storage: StorageFile) -> tuple[bytes, str | None]:
    """The MCAP bytes of a storage file and, for a cut compressed stream, what is wrong.

    Raises
    ------
    BagFormatError
        The file is not MCAP, nor a zstd stream of one (bad magic).
    BagUnsupportedError
        It is a sqlite3 database.
    """
    raw = storage.path.read_bytes()
    kind = sniff(raw[:16])
    if kind == "mcap":
        return raw, None
    if kind == "sqlite3":
        raise BagUnsupportedError(
            f"{storage.path}: sqlite3 storage is not supported (only MCAP bags are read)"
        )
    if kind != "zstd":
        expected = " (metadata.yaml says zstd file compression)" if storage.compression else ""
        raise BagFormatError(f"{storage.path} is not an MCAP file (bad magic){expected}")
    return _decompress_zstd(raw, storage.path)


def _decompress_zstd(raw: bytes, path: Path) -> tuple[bytes, str | None]:
    import zstandard

    parts: list[bytes] = []
    rest = raw
    decoded = 0
    while rest:
        decompressor = zstandard.ZstdDecompressor().decompressobj()
        try:
            part = decompressor.decompress(rest)
        except zstandard.ZstdError as error:
            return b"".join(parts), (
                f"{path.name}: the zstd stream breaks after {decoded} decompressed bytes ({error})"
            )
        parts.append(part)
        decoded += len(part)
        if not decompressor.eof:
            return b"".join(parts), (
                f"{path.name}: the zstd stream ends inside its frame ({len(raw)} compressed "
                f"bytes, {decoded} decompressed): the file is cut"
            )
        rest = decompressor.unused_data
    data = b"".join(parts)
    if sniff(data[:16]) != "mcap":
        raise BagFormatError(f"{path}: its zstd stream does not hold an MCAP file (bad magic)")
    return data, None
