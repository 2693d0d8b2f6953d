"""A node's teardown that a middleware deadlock cannot hang, nor turn into another verdict.

``end_nodes(nodes, exit_code)`` destroys the nodes and shuts rclpy down, as every node's
``main`` does last, after ``bound_exit(exit_code)``: from then on the process ends by
``TEARDOWN_LIMIT_S`` at the latest, with ``exit_code``, whatever the teardown is doing.

Why: Fast DDS 2.14 (Jazzy's) can deadlock inside a participant's destruction while peers of the
graph are tearing down theirs at the same moment (a terminal's Ctrl-C reaches every process of
its group at once; ``ros2 launch`` signals them all together): the main thread spins for ever
in ``DomainParticipant::set_listener`` under ``rmw_destroy_node``, holding Python's lock, while
a discovery thread waits for a mutex inside a listener callback (docs/reliability.md,
"Stopping nodes"). No Python thread can run then, so the bound is kept by two C-level timers:
faulthandler's (every thread's Python stack to stderr, the node's log,
``TEARDOWN_STACKS_LEAD_S`` before the limit; its text begins "Timeout (") and a POSIX timer
whose thread calls ``_exit(exit_code)``. Output not yet flushed at that moment is lost, so
everything is flushed first. Where the POSIX timer cannot be made (not Linux), faulthandler
ends the process instead, with exit code 1.
"""

from __future__ import annotations

import contextlib
import ctypes
import faulthandler
import platform
import re
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rclpy.node import Node

TEARDOWN_LIMIT_S = 4.0
"""Longest a node's teardown may take before the process ends anyway [s]: under the 5 s a
runner of ours (``NodeProcesses.stop_all``) or ``ros2 launch`` waits after SIGINT before
sending SIGTERM, which would end it as killed (-15)."""

TEARDOWN_STACKS_LEAD_S = 0.5
"""How long before the limit the threads' stacks are written [s]."""

HUNG_TEARDOWN = re.compile(r"^Timeout \(\d+:\d\d:\d\d(\.\d+)?\)!$", re.MULTILINE)
"""faulthandler's first line, in the log of a node whose teardown reached the limit's lead."""

_SIGEV_THREAD = 2  # <signal.h>
_CLOCK_MONOTONIC = 1  # <time.h>
_SIGVAL_IN_REGISTER = ("x86_64", "aarch64")
"""Where a ``union sigval`` argument is passed as ``_exit``'s int is (the first integer
register), so that the timer's thread may call ``_exit`` as its notify function."""


class _Sigevent(ctypes.Structure):
    """``struct sigevent`` of Linux (64 bytes) with ``SIGEV_THREAD``'s members."""

    _fields_ = [
        ("sigev_value", ctypes.c_void_p),  # union sigval: the notify function's argument
        ("sigev_signo", ctypes.c_int),
        ("sigev_notify", ctypes.c_int),
        ("sigev_notify_function", ctypes.c_void_p),
        ("sigev_notify_attributes", ctypes.c_void_p),
        ("_pad", ctypes.c_int * 8),
    ]


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("it_interval", _Timespec), ("it_value", _Timespec)]


def exit_timer(exit_code: int, after_s: float) -> bool:
    """Arm a one-shot POSIX timer whose own thread calls ``_exit(exit_code)`` ``after_s``
    seconds from now (``SIGEV_THREAD``: it needs neither Python's lock nor the main thread).
    False where it cannot be made. Never disarmed: the process is ending."""
    if (
        not sys.platform.startswith("linux")
        or platform.machine() not in _SIGVAL_IN_REGISTER
        or ctypes.sizeof(_Sigevent) != 64
    ):
        return False
    try:
        libc = ctypes.CDLL(None)  # the process's own symbols, libc's among them
        timer_create, timer_settime = libc.timer_create, libc.timer_settime
        exit_now = ctypes.cast(libc._exit, ctypes.c_void_p).value
    except (OSError, AttributeError):
        return False
    # union sigval is passed in the first integer register, where _exit reads its int
    event = _Sigevent(
        sigev_value=exit_code & 0xFF,
        sigev_notify=_SIGEV_THREAD,
        sigev_notify_function=exit_now,
    )
    timer = ctypes.c_void_p()
    if timer_create(_CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)) != 0:
        return False
    seconds = int(after_s)
    when = _Itimerspec(it_value=_Timespec(seconds, int((after_s - seconds) * 1e9)))
    return timer_settime(timer, 0, ctypes.byref(when), None) == 0


def bound_exit(exit_code: int, limit_s: float = TEARDOWN_LIMIT_S) -> None:
    """From now on the process ends within ``limit_s`` [s] with ``exit_code``, its threads'
    stacks written to stderr first if it is still running ``TEARDOWN_STACKS_LEAD_S`` before."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError, AttributeError):
            stream.flush()
    lead = min(TEARDOWN_STACKS_LEAD_S, limit_s / 2.0)
    if exit_timer(exit_code, limit_s):
        faulthandler.dump_traceback_later(limit_s - lead, exit=False)
    else:
        faulthandler.dump_traceback_later(limit_s, exit=True)


def end_nodes(nodes: Sequence[Node | None], exit_code: int) -> None:
    """Destroy ``nodes`` (None: never made) and shut rclpy down, bounded by ``bound_exit``."""
    import rclpy

    bound_exit(exit_code)
    for node in nodes:
        if node is not None:
            node.destroy_node()
    rclpy.try_shutdown()
