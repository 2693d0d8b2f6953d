"""Fast DDS shared-memory port files that a killed process left half made.

Every participant listens on shared-memory ports, files ``/dev/shm/fastrtps_portN`` with a lock
file ``fastrtps_portN_el`` held by the listener. A process killed while it was creating a port
leaves the segment without its lock file and not initialised: every later participant that picks
port N (the same domain and participant index) waits for that initialisation forever, inside
``rclpy.create_node``. Fast DDS's own ``fastdds shm clean`` removes the ports of dead listeners,
not these. ``stale_port_segments`` finds them: no lock file, mapped by no process, and older than
a creation could take.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterable
from pathlib import Path

SHM_DIR = Path("/dev/shm")
_PORT = re.compile(r"fastrtps_port\d+")


def mapped_files(proc: Path = Path("/proc")) -> set[str]:
    """Names of the files under /dev/shm that some process has mapped."""
    names: set[str] = set()
    for maps in proc.glob("[0-9]*/maps"):
        try:
            text = maps.read_text()
        except OSError:  # a process that ended meanwhile, or not ours to read
            continue
        for line in text.splitlines():
            _, sep, path = line.partition("/dev/shm/")
            if sep:
                names.add(path.split(" ")[0])
    return names


def stale_port_segments(
    directory: Path = SHM_DIR,
    min_age_s: float = 60.0,
    mapped: Iterable[str] | None = None,
    now: float | None = None,
) -> list[Path]:
    """Port segments with no lock file, mapped by no process, unchanged for ``min_age_s`` [s].

    Parameters
    ----------
    directory : Path
        Where the segments live (``/dev/shm``).
    min_age_s : float
        Leave younger segments alone: a port being created has no lock file for a moment.
    mapped : iterable of str, optional
        File names mapped by some process (default: read from /proc).
    now : float, optional
        The current time as ``time.time()`` gives it (default: now).

    Returns
    -------
    list of Path
        The stale segments, sorted by name.
    """
    in_use = set(mapped_files() if mapped is None else mapped)
    now = time.time() if now is None else now
    stale = []
    for path in sorted(directory.glob("fastrtps_port*")):
        if not _PORT.fullmatch(path.name) or path.name in in_use:
            continue
        if (directory / f"{path.name}_el").exists():
            continue
        try:
            age = now - path.stat().st_mtime
        except OSError:
            continue
        if age >= min_age_s:
            stale.append(path)
    return stale


def remove_stale_port_segments(directory: Path = SHM_DIR, min_age_s: float = 60.0) -> list[str]:
    """Remove what :func:`stale_port_segments` finds, with each one's mutex; returns the names."""
    removed = []
    for path in stale_port_segments(directory, min_age_s):
        for victim in (path, directory / f"sem.{path.name}_mutex"):
            victim.unlink(missing_ok=True)
        removed.append(path.name)
    return removed
