"""Scheduling for a node process: SCHED_FIFO and locked memory for a realtime run, SCHED_BATCH
for the middleware's helper threads otherwise.

``apply_realtime(priority, lock_memory)`` puts every thread of the process (the node's thread and
the middleware's receive and event threads, which exist once the node does) under SCHED_FIFO at
``priority``, so that a message wakes its reader ahead of any normal process (the middleware's
threads one level above the calling thread, so that they deliver a message while the node's own
thread polls for a deadline on the same CPU: a FIFO thread is never preempted by one of its own
level), and locks the
process's memory (``lock_memory``: what is mapped now, and later pages as they are first
touched) so that no page of it is swapped out from under a running period.
Threads started later inherit the policy from the thread that starts them. Where the process is
not allowed (no CAP_SYS_NICE, RLIMIT_RTPRIO 0, RLIMIT_MEMLOCK too small), nothing fails: the
returned sentence says what the process got and what it was refused, for the node's log.

``batch_middleware()`` is for a process under normal scheduling (every lockstep run): it puts
the middleware's event threads under SCHED_BATCH, which the kernel never lets preempt a running
thread when they wake. Fast DDS wakes its event thread for a timer after every sample a writer
hands to a reliable reader in another process; woken on the publishing thread's CPU, it took
the CPU in the middle of the publication only to wait for the writer's lock the publisher held,
two task switches per sample. Under SCHED_BATCH it runs when the node's thread waits, with the
same share of the CPU. A process off the step's critical path (the recorder) batches every
middleware thread (``MIDDLEWARE_THREADS``: its receive thread, woken by every sample, preempted
the publishing writer the same way) and its own thread (``batch_calling_thread()``).

The kernel's realtime throttling (``/proc/sys/kernel/sched_rt_runtime_us``, 0.95 s of every
second by default) still leaves other processes 5 % of each CPU, should a FIFO thread spin.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import threading

from delta_ros.param_spec import ParamSpec

MCL_CURRENT = 1
MCL_FUTURE = 2
MCL_ONFAULT = 4


NORMAL_THREADS = ("dds.asyn",)
"""Name prefixes of the middleware threads left under normal scheduling: Fast DDS's asynchronous
writer thread is off the critical path (publication is synchronous), and it spins while a
matched reader's shared-memory port is full (a reader stopped with Ctrl-Z): above the node's
thread on its CPU it would starve it for good."""


EVENT_THREADS = ("dds.ev.",)
"""Name prefixes of Fast DDS's event threads (timers: nack suppression, heartbeats,
announcements): what ``batch_middleware`` puts under SCHED_BATCH by default."""
MIDDLEWARE_THREADS = ("dds.",)
"""Name prefixes of every Fast DDS thread (event, receive, watchdog): what a process off the
step's critical path (the recorder) puts under SCHED_BATCH, so that its receive thread, woken
by each sample a writer pushes, does not preempt that writer on its CPU either."""


def _threads() -> list[int]:
    try:
        return sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError:
        return [0]


def _thread_name(tid: int) -> str:
    try:
        with open(f"/proc/self/task/{tid}/comm") as stream:
            return stream.read().strip()
    except OSError:
        return ""


def set_fifo(priority: int) -> tuple[int, str]:
    """SCHED_FIFO at ``priority`` for the calling thread and ``priority + 1`` for the others
    (but ``NORMAL_THREADS``); (threads changed, refusal or '')."""
    if not hasattr(os, "SCHED_FIFO"):
        return 0, "SCHED_FIFO does not exist on this system"
    me = threading.get_native_id()
    changed, refusal = 0, ""
    for tid in _threads():
        if tid != me and _thread_name(tid).startswith(NORMAL_THREADS):
            continue
        level = priority if tid == me else priority + 1
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(level))
            changed += 1
        except PermissionError as error:
            refusal = f"SCHED_FIFO refused ({error.strerror}; needs CAP_SYS_NICE or RLIMIT_RTPRIO)"
            break
        except ProcessLookupError:
            continue  # a thread that ended meanwhile
        except OSError as error:
            refusal = f"SCHED_FIFO refused ({error.strerror})"
            break
    return changed, refusal


def lock_memory() -> str:
    """Lock the process's memory: what is mapped now, populated at once
    (``mlockall(MCL_CURRENT)``), and every page mapped later as it is first touched
    (``MCL_FUTURE | MCL_ONFAULT``); '' when it worked, else why not.

    ``MCL_FUTURE`` alone would populate each new mapping whole when it is made: a 1 MiB arena
    of Python's allocator became 256 page faults in one call, 3-5 ms that stalled the periods
    around it (docs/performance.md, "Locked memory and reference windows")."""
    name = ctypes.util.find_library("c")
    if name is None:
        return "memory not locked (no C library found)"
    libc = ctypes.CDLL(name, use_errno=True)
    if libc.mlockall(MCL_CURRENT) != 0:
        errno = ctypes.get_errno()
        return f"memory not locked (mlockall: {os.strerror(errno)}; needs CAP_IPC_LOCK)"
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) != 0:
        errno = ctypes.get_errno()
        return f"memory locked, later mappings not (mlockall: {os.strerror(errno)})"
    return ""


def batch_middleware(prefixes: tuple[str, ...] = EVENT_THREADS) -> int:
    """SCHED_BATCH for the middleware threads named ``prefixes...`` (by default the event
    threads) that run under SCHED_OTHER; a realtime process's FIFO threads are left as they are.
    Returns how many threads were changed (0 where the kernel refuses)."""
    return sum(_batch(tid) for tid in _threads() if _thread_name(tid).startswith(prefixes))


def batch_calling_thread() -> bool:
    """SCHED_BATCH for the calling thread if it runs under SCHED_OTHER; whether it changed."""
    return _batch(0)


def _batch(tid: int) -> bool:
    """SCHED_BATCH for thread ``tid`` (0: the calling one) if it runs under SCHED_OTHER."""
    try:
        if os.sched_getscheduler(tid) != os.SCHED_OTHER:
            return False
        os.sched_setscheduler(tid, os.SCHED_BATCH, os.sched_param(0))
    except OSError:  # the thread ended meanwhile, or a policy the kernel does not allow
        return False
    return True


def apply_realtime(priority: int, memory: bool) -> str:
    """SCHED_FIFO at ``priority`` (0: leave the scheduling alone) and, if ``memory``, locked
    memory, for the whole process; returns one sentence saying what it got."""
    got, refused = [], []
    if priority > 0:
        changed, refusal = set_fifo(priority)
        if refusal:
            refused.append(refusal)
        if changed:
            got.append(f"SCHED_FIFO priority {priority} on {changed} thread(s)")
    if memory:
        refusal = lock_memory()
        if refusal:
            refused.append(refusal)
        else:
            got.append("memory locked")
    if not got and not refused:
        return "scheduling: normal (SCHED_OTHER), memory not locked"
    text = "scheduling: " + (", ".join(got) if got else "normal (SCHED_OTHER)")
    return text + (f"; {'; '.join(refused)}" if refused else "")


REALTIME_PARAMETERS = (
    ParamSpec(
        "realtime_priority",
        0,
        "SCHED_FIFO priority of the node's thread (its middleware threads one above); "
        "0: normal scheduling [-]",
        0,
        97,
    ),
    ParamSpec("lock_memory", False, "lock the process's memory (mlockall)"),
)
"""The scheduling parameters of the nodes on the control loop (plant, controllers)."""
