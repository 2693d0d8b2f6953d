"""Tracepoints of the realtime step: the wall times of each period's hand-offs, for
``delta_studies.trace_realtime``.

Off unless the environment variable ``DELTA_TRACE_DIR`` names a directory when the process
starts; then ``ON`` is true and every ``record(kind, *fields)`` keeps one row in memory, and the
rows are written to ``DELTA_TRACE_DIR/tracepoints_PID.txt`` (one row per line, fields separated
by spaces) when the process exits normally. A caller tests ``ON`` first, so that a process
without the variable pays one attribute read per tracepoint.

The rows (times are ``time.monotonic_ns()``, the clock the kernel's scheduler trace can be read
in):

``state K HANDED_NS PUBLISHED_NS TID``
    the plant handed state K to DDS (just before its publish call) and its publish call
    returned; TID is the plant's thread.
``period K START_NS JUDGED_NS``
    the plant judged period K, which starts at START_NS (commands taken by then count).
``taken JOINT STAMP_NS TAKEN_NS``
    the plant took JOINT's command answering the state stamped STAMP_NS.
``answer JOINT STAMP_NS ENTERED_NS ANSWERED_NS TID``
    a controller's callback for the state stamped STAMP_NS began, and its command had been
    published; TID is the controller's thread.
``gc GENERATION START_NS STOP_NS``
    a pass of Python's cyclic garbage collector over GENERATION (0, 1 or 2) in this process
    (every process with the tracepoints on; the collector stops the process's Python threads).
"""

from __future__ import annotations

import atexit
import gc
import os
import time
from pathlib import Path

ENV = "DELTA_TRACE_DIR"
"""The environment variable that switches the tracepoints on: the directory to write to."""

DIRECTORY = os.environ.get(ENV) or None
ON = DIRECTORY is not None

_rows: list[tuple] = []


def record(*row: object) -> None:
    """Keep one row (see the module docstring); call only where ``ON``."""
    _rows.append(row)


def write(directory: str | os.PathLike | None = DIRECTORY) -> Path | None:
    """Write the rows kept so far to ``directory``/tracepoints_PID.txt; the file, or None when
    there is nothing to write."""
    if directory is None or not _rows:
        return None
    path = Path(directory) / f"tracepoints_{os.getpid()}.txt"
    path.write_text("".join(" ".join(map(str, row)) + "\n" for row in _rows))
    return path


_gc_started_ns = 0


def _on_gc(phase: str, info: dict) -> None:
    global _gc_started_ns
    if phase == "start":
        _gc_started_ns = time.monotonic_ns()
    else:
        _rows.append(("gc", info["generation"], _gc_started_ns, time.monotonic_ns()))


if ON:
    atexit.register(write)
    gc.callbacks.append(_on_gc)
