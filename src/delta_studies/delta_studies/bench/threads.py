"""Where the CPU of a run goes: per process and per thread, sampled from /proc.

A benchmark's ``cpu_per_step_us`` says how much CPU a step costs; when a goal is out of reach,
the question is which process and which thread spends it (the node's own thread in Python, or
the middleware's receive and event threads). ``ThreadSampler`` walks the descendants of this
process every ``period_s`` (default 0.25 s) and keeps, for every thread it has seen, its latest
user + system time (``/proc/PID/task/TID/stat`` fields 14 and 15, in clock ticks), its name
(``comm``) and its process's node name (from the ``__node:=`` / ``__ns:=`` remaps or the
executable on its command line). ``mark()`` takes a snapshot now (e.g. when the graph has
connected); ``since(mark)`` gives the CPU each thread used from that snapshot to its last
sample, so a thread that has ended still counts what it used up to at most one period before
it ended.
"""

from __future__ import annotations

import os
import re
import threading
from collections import defaultdict
from dataclasses import dataclass

_NODE = re.compile(r"__node:=(\S+)")
_NS = re.compile(r"__ns:=(\S+)")


@dataclass(frozen=True)
class ThreadKey:
    pid: int
    tid: int
    process: str  # the node (or program) the process runs
    thread: str  # the thread's comm name


def descendants(root: int) -> list[int]:
    """The pids of every running descendant of ``root`` (from /proc/PID/task/TID/children)."""
    found, todo = [], [root]
    while todo:
        parent = todo.pop()
        try:
            tasks = os.listdir(f"/proc/{parent}/task")
        except OSError:
            continue
        for task in tasks:
            try:
                with open(f"/proc/{parent}/task/{task}/children") as stream:
                    kids = [int(k) for k in stream.read().split()]
            except OSError:
                continue
            for kid in kids:
                if kid not in found:
                    found.append(kid)
                    todo.append(kid)
    return found


def process_label(pid: int) -> str:
    """The node a process runs (``/joint1/controller``), or its program's name."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as stream:
            argv = [a.decode(errors="replace") for a in stream.read().split(b"\0") if a]
    except OSError:
        return str(pid)
    text = " ".join(argv)
    programs = [os.path.basename(a) for a in argv if not a.startswith("-")]
    # the interpreter's first argument (the console script, or the module after -m)
    program = next((p for p in programs if not p.startswith("python")), str(pid))
    node, ns = _NODE.search(text), _NS.search(text)
    if node or ns:
        space = ns.group(1).rstrip("/") if ns else ""
        return f"{space}/{node.group(1) if node else program}"
    return program


class ThreadSampler:
    """Samples the CPU time of every thread of this process's descendants (module docstring)."""

    def __init__(self, period_s: float = 0.25, root: int | None = None) -> None:
        self.period_s = period_s
        self.root = root or os.getpid()
        self.tick = os.sysconf("SC_CLK_TCK")
        self.latest: dict[ThreadKey, float] = {}
        self._labels: dict[int, str] = {}
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def __enter__(self) -> ThreadSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def sample(self) -> None:
        for pid in descendants(self.root):
            label = self._labels.get(pid) or self._labels.setdefault(pid, process_label(pid))
            try:
                tids = os.listdir(f"/proc/{pid}/task")
            except OSError:
                continue
            for tid in tids:
                try:
                    with open(f"/proc/{pid}/task/{tid}/stat") as stream:
                        text = stream.read()
                except OSError:
                    continue
                name = text[text.find("(") + 1 : text.rfind(")")]
                fields = text.rsplit(")", 1)[1].split()
                cpu_s = (int(fields[11]) + int(fields[12])) / self.tick
                with self._lock:
                    self.latest[ThreadKey(pid, int(tid), label, name)] = cpu_s

    def _loop(self) -> None:
        while not self._stop.wait(self.period_s):
            self.sample()

    def mark(self) -> dict[ThreadKey, float]:
        self.sample()
        with self._lock:
            return dict(self.latest)

    def since(self, mark: dict[ThreadKey, float]) -> dict[ThreadKey, float]:
        """CPU seconds each thread used from ``mark`` to its latest sample."""
        with self._lock:
            return {key: cpu - mark.get(key, 0.0) for key, cpu in self.latest.items()}


def breakdown_lines(used: dict[ThreadKey, float], steps: int, top: int = 4) -> list[str]:
    """One line per process: its CPU per step [us] and its ``top`` threads'."""
    per_process: dict[str, dict[str, float]] = defaultdict(lambda: defaultdict(float))
    for key, seconds in used.items():
        per_process[key.process][key.thread] += seconds
    lines = []
    for process, threads in sorted(per_process.items(), key=lambda kv: -sum(kv[1].values())):
        total = sum(threads.values()) / steps * 1e6
        if total < 0.5:
            continue
        parts = ", ".join(
            f"{name} {seconds / steps * 1e6:.0f}"
            for name, seconds in sorted(threads.items(), key=lambda kv: -kv[1])[:top]
        )
        lines.append(f"  {process}: {total:.0f} us per step ({parts})")
    return lines
