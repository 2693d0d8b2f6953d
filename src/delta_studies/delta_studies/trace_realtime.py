"""Where a realtime run's missed periods went: the step's hand-offs and the kernel's scheduler.

``python -m delta_studies.trace_realtime [--duration S] [--scenario NAME] [--out DIR]`` runs the
default realtime graph (recorder and TF on, SCHED_FIFO) with the step's tracepoints on
(``delta_ros.tracepoints``) and, where the kernel's trace file system is mounted and this process
may write to it (root), the scheduler's ``sched_switch`` events in the same
clock (``trace_clock`` mono). It prints:

- the median period: when the state went out after the period's start, when each
  controller's callback began after that, how long it took, and when the plant took its
  command after it went out;
- the Python garbage collector's passes in each process during the run, and how many missed
  windows they overlap;
- the misses, counted as the plant counts them (the command answering state k-1 not taken by
  the plant at the start of period k), and for each the hand-off that took longest: the
  state's delivery to the controller's callback, the controller's computation and
  publication, or the command's delivery back to the plant;
- with the scheduler's trace: the share of the two CPUs each thread had in the windows of
  missed periods (from the state's hand-over to the next period's start) against on-time ones;
  the runs of a thread longer than ``LONG_RUN_US`` per second; and how many missed windows
  overlap such a run of each thread (what ran instead).

The kernel trace's settings (clock, buffer size, the event) are put back as they
were afterwards. The rows and the trace are kept in ``--out`` (a temporary directory by
default). The measurements made with it are in docs/performance.md.
"""

from __future__ import annotations

import argparse
import bisect
import collections
import os
import re
import statistics
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from delta_ros.tracepoints import ENV

TRACEFS = Path("/sys/kernel/tracing")
EVENTS = ("sched/sched_switch",)
BUFFER_KB = 200_000  # per CPU: about 60 s of a 1 kHz graph's scheduler events
LONG_RUN_US = 150.0
"""A thread running this long without a switch is reported (a 1 kHz period is 1000 us)."""

_SWITCH = re.compile(
    r"\[(\d+)\]\s+\S+\s+(\d+\.\d+): sched_switch: .*? ==> next_comm=(.*?) next_pid=(\d+) "
)


@dataclass
class Tracepoints:
    """The step's tracepoint rows of one run (``delta_ros.tracepoints``), by kind."""

    states: dict[int, tuple[int, int]] = field(default_factory=dict)  # k: (handed, published)
    periods: dict[int, int] = field(default_factory=dict)  # k: start [ns]
    judged: dict[int, int] = field(default_factory=dict)  # k: when the plant judged it [ns]
    taken: dict[str, dict[int, int]] = field(default_factory=dict)  # joint: {k: taken [ns]}
    answers: dict[str, dict[int, tuple[int, int]]] = field(default_factory=dict)
    gc: dict[int, list[tuple[int, int]]] = field(default_factory=dict)  # pid: [(start, stop)]
    period_ns: int = 1_000_000

    @classmethod
    def load(cls, directory: Path, period_ns: int) -> Tracepoints:
        """The rows of every ``tracepoints_*.txt`` in ``directory``."""
        t = cls(period_ns=period_ns)
        for path in sorted(directory.glob("tracepoints_*.txt")):
            pid = int(path.stem.split("_")[-1])
            for line in path.read_text().splitlines():
                kind, *f = line.split()
                if kind == "state":
                    t.states[int(f[0])] = (int(f[1]), int(f[2]))
                elif kind == "period":
                    t.periods[int(f[0])] = int(f[1])
                    t.judged[int(f[0])] = int(f[2])
                elif kind == "taken":  # the first take of an answer counts
                    t.taken.setdefault(f[0], {}).setdefault(int(f[1]) // period_ns, int(f[2]))
                elif kind == "answer":
                    t.answers.setdefault(f[0], {})[int(f[1]) // period_ns] = (int(f[2]), int(f[3]))
                elif kind == "gc":
                    t.gc.setdefault(pid, []).append((int(f[1]), int(f[2])))
        return t


@dataclass(frozen=True)
class Miss:
    """A joint's command that the plant had not taken at the start of period ``k``."""

    k: int
    joint: str
    budget_ns: int  # from the state's hand-over to the period's start
    to_controller_ns: int | None  # hand-over -> the controller's callback
    controller_ns: int | None  # its callback -> its command published
    to_plant_ns: int | None  # published -> taken by the plant

    @property
    def longest(self) -> str:
        """The hand-off that took longest (or 'no answer' when the controller never ran)."""
        parts = {
            "delivery to the controller": self.to_controller_ns,
            "the controller's computation": self.controller_ns,
            "delivery to the plant": self.to_plant_ns,
        }
        known = {name: v for name, v in parts.items() if v is not None}
        return max(known, key=known.get) if known else "no answer"


def misses(t: Tracepoints) -> tuple[list[Miss], int]:
    """Every miss from period 2 on (periods 0 and 1 apply the start's handshake), and the number
    of commands judged."""
    found, judged = [], 0
    for k in sorted(t.periods):
        if k < 2 or k - 1 not in t.states:
            continue
        start, (handed, _) = t.periods[k], t.states[k - 1]
        for joint in sorted(t.answers):
            judged += 1
            taken = t.taken.get(joint, {}).get(k - 1)
            if taken is not None and taken <= start:
                continue
            answer = t.answers[joint].get(k - 1)
            entered, answered = answer if answer else (None, None)
            found.append(
                Miss(
                    k,
                    joint,
                    start - handed,
                    entered - handed if entered is not None else None,
                    answered - entered if answer else None,
                    taken - answered if answer and taken is not None else None,
                )
            )
    return found, judged


@dataclass
class SchedTrace:
    """Per CPU, the runs of each thread from the scheduler's switches: lists of (start, end,
    tid), times in ns; ``names`` the comm of each tid."""

    runs: dict[int, list[tuple[int, int, int]]]
    names: dict[int, str]

    @classmethod
    def parse(cls, lines) -> SchedTrace:
        """Runs from the ``sched_switch`` lines of the trace (other lines are skipped)."""
        runs: dict[int, list] = collections.defaultdict(list)
        names: dict[int, str] = {}
        current: dict[int, tuple[int, int]] = {}
        for line in lines:
            m = _SWITCH.search(line)
            if not m:
                continue
            cpu, t = int(m[1]), round(float(m[2]) * 1e9)
            tid = int(m[4])
            names[tid] = m[3]
            if cpu in current:
                start, running = current[cpu]
                runs[cpu].append((start, t, running))
            current[cpu] = (t, tid)
        return cls(dict(runs), names)

    def share(self, windows: list[tuple[int, int]]) -> collections.Counter:
        """CPU time [ns] of each tid within ``windows`` (start, end), summed over CPUs."""
        used: collections.Counter = collections.Counter()
        for runs in self.runs.values():
            starts = [r[0] for r in runs]
            for lo, hi in windows:
                i = max(0, bisect.bisect_left(starts, lo) - 1)
                while i < len(runs) and runs[i][0] < hi:
                    start, end, tid = runs[i]
                    overlap = min(end, hi) - max(start, lo)
                    if overlap > 0:
                        used[tid] += overlap
                    i += 1
        return used

    def long_runs(self, threshold_us: float = LONG_RUN_US) -> dict[int, list[tuple[int, int]]]:
        """Runs of a thread (not the idle task) of at least ``threshold_us``, by tid."""
        out: dict[int, list] = collections.defaultdict(list)
        for runs in self.runs.values():
            for start, end, tid in runs:
                if tid and end - start >= threshold_us * 1e3:
                    out[tid].append((start, end))
        return dict(out)


def overlapping(windows: list[tuple[int, int]], runs: list[tuple[int, int]]) -> int:
    """How many ``windows`` overlap at least one of ``runs`` (both lists of (start, end))."""
    runs = sorted(runs)
    ends = [end for _, end in runs]
    count = 0
    for lo, hi in windows:
        i = bisect.bisect_left(ends, lo + 1)  # the first run that ends after lo
        count += i < len(runs) and runs[i][0] < hi
    return count


def windows_of(t: Tracepoints, ks) -> list[tuple[int, int]]:
    """For periods ``ks``: from the hand-over of state k-1 to the start of period k."""
    return [(t.states[k - 1][0], t.periods[k]) for k in ks if k - 1 in t.states and k in t.periods]


def chain(t: Tracepoints) -> list[str]:
    """The median period: when the state went out after the period's start, and per joint when
    its controller's callback began after the hand-over, how long it took, and when the plant
    took its command after it went out [us]."""
    steps = sorted(set(t.periods) & set(t.states) - {0})  # state 0 goes out before the clock

    def med(values) -> str:
        values = list(values)
        return f"{statistics.median(values) / 1e3:.0f}" if values else "-"

    lines = [
        "the median period [us]: the state handed over "
        f"{med(t.states[k][0] - t.periods[k] for k in steps)} after the period's start"
    ]
    for joint in sorted(t.answers):
        answers = {k: a for k, a in t.answers[joint].items() if k in t.states}
        taken = t.taken.get(joint, {})
        lines.append(
            f"  {joint}: its callback {med(a[0] - t.states[k][0] for k, a in answers.items())} "
            f"after the hand-over, {med(a[1] - a[0] for a in answers.values())} long; taken "
            f"{med(taken[k] - a[1] for k, a in answers.items() if k in taken)} after it went out"
        )
    return lines


def report(t: Tracepoints, sched: SchedTrace | None, labels: dict[int, str]) -> list[str]:
    """The report's lines (module docstring); ``labels`` names threads by tid
    (``process:thread``)."""
    found, judged = misses(t)
    lines = chain(t) + [
        f"commands judged {judged}, missed {len(found)} ({100 * len(found) / max(judged, 1):.2f} %)"
    ]
    if not found:
        return lines
    by_part = collections.Counter(m.longest for m in found)
    lines.append(
        "longest hand-off of each miss: " + ", ".join(f"{p} {n}" for p, n in by_part.most_common())
    )

    def us(values) -> str:
        values = [v / 1e3 for v in values if v is not None]
        return f"{statistics.median(values):.0f}" if values else "-"

    lines.append(
        f"missed commands, medians [us]: budget {us(m.budget_ns for m in found)}, "
        f"to the controller {us(m.to_controller_ns for m in found)}, "
        f"the controller {us(m.controller_ns for m in found)}, "
        f"to the plant {us(m.to_plant_ns for m in found)}"
    )
    missed_ks = sorted({m.k for m in found})
    lines += collector_lines(t, windows_of(t, missed_ks), labels)
    if sched is None:
        return lines
    on_time = [k for k in sorted(t.periods) if k >= 2 and k not in set(missed_ks)]
    missed_w, on_time_w = windows_of(t, missed_ks), windows_of(t, on_time[::10])
    span_m = sum(hi - lo for lo, hi in missed_w) * len(sched.runs) or 1
    span_o = sum(hi - lo for lo, hi in on_time_w) * len(sched.runs) or 1
    used_m, used_o = sched.share(missed_w), sched.share(on_time_w)

    def name(tid: int) -> str:
        return "idle" if tid == 0 else labels.get(tid, f"{sched.names.get(tid, '?')}/{tid}")

    lines.append("share of the CPUs in missed windows / on-time windows [%]:")
    for tid, _ in used_m.most_common(12):
        lines.append(
            f"  {name(tid):44s} {100 * used_m[tid] / span_m:5.1f} {100 * used_o[tid] / span_o:5.1f}"
        )
    first, last = min(t.periods.values()), max(t.periods.values())
    seconds = (last - first) / 1e9 or 1.0
    long = {
        tid: [r for r in runs if first <= r[0] <= last] for tid, runs in sched.long_runs().items()
    }
    lines.append(
        f"runs longer than {LONG_RUN_US:.0f} us: per second, median length [us], "
        "missed windows they overlap:"
    )
    for tid, runs in sorted(long.items(), key=lambda kv: -len(kv[1]))[:12]:
        if runs:
            lines.append(
                f"  {name(tid):44s} {len(runs) / seconds:6.1f} "
                f"{statistics.median(e - s for s, e in runs) / 1e3:6.0f} "
                f"{overlapping(missed_w, runs):5d}"
            )
    return lines


def collector_lines(
    t: Tracepoints, missed_w: list[tuple[int, int]], labels: dict[int, str]
) -> list[str]:
    """Per process, the garbage collector's passes during the run (from period 0): how many,
    the longest [us], and how many of the missed windows ``missed_w`` they overlap."""
    if not t.periods:
        return []
    first, last = min(t.periods.values()), max(t.periods.values())
    lines = []
    for pid, passes in sorted(t.gc.items()):
        during = [(a, b) for a, b in passes if first <= a <= last]
        if during:
            name = labels.get(pid, f"pid {pid}").split(":")[0]
            lines.append(
                f"  {name:44s} {len(during):6d} {max(b - a for a, b in during) / 1e3:6.0f} "
                f"{overlapping(missed_w, during):5d}"
            )
    return (
        ["garbage-collector passes in the run: count, longest [us], missed windows they overlap:"]
        + lines
        if lines
        else []
    )


class KernelTrace:
    """The scheduler's events, recorded in the monotonic clock while the context is open; the
    trace's settings are restored on exit. ``available`` is False (and nothing is touched)
    where the trace file system is not mounted or not writable."""

    SETTINGS = ("trace_clock", "buffer_size_kb", "tracing_on") + tuple(
        f"events/{e}/enable" for e in EVENTS
    )

    def __init__(self, root: Path = TRACEFS) -> None:
        self.root = root
        self.available = (root / "trace").is_file() and _writable(root / "tracing_on")
        self.saved: dict[str, str] = {}

    def __enter__(self) -> KernelTrace:
        if self.available:
            for name in self.SETTINGS:
                text = (self.root / name).read_text()
                # the clock is listed with the chosen one in brackets; a buffer never used
                # reads "7 (expanded: 1408)"
                chosen = re.search(r"\[(\S+)\]|expanded: (\d+)", text)
                self.saved[name] = (chosen[1] or chosen[2]) if chosen else text.split()[0]
            self._write("tracing_on", "0")
            self._write("trace_clock", "mono")
            self._write("buffer_size_kb", str(BUFFER_KB))
            for event in EVENTS:
                self._write(f"events/{event}/enable", "1")
            self._write("trace", "")
            self._write("tracing_on", "1")
        return self

    def stop(self, path: Path) -> None:
        """Stop recording and copy the trace to ``path``."""
        if self.available:
            self._write("tracing_on", "0")
            with (self.root / "trace").open() as src, path.open("w") as dst:
                for line in src:
                    dst.write(line)

    def __exit__(self, *exc) -> None:
        if self.available:
            self._write("tracing_on", "0")
            self._write("trace", "")
            for name, value in self.saved.items():
                self._write(name, value)

    def _write(self, name: str, value: str) -> None:
        (self.root / name).write_text(value + "\n" if value else "")


def _writable(path: Path) -> bool:
    return path.is_file() and os.access(path, os.W_OK)


def run(duration_s: float, scenario_name: str, out: Path, say=print) -> list[str]:
    """One traced realtime run of ``scenario_name`` (LADRC, the default graph); the report."""
    from delta_bringup.floor import cpu_times, steal_fraction
    from delta_bringup.graph import run_graph
    from delta_bringup.scenario import load_scenario
    from delta_studies.bench.threads import ThreadSampler

    scenario = load_scenario(scenario_name, mode="realtime", duration_s=duration_s)
    rows = out / "tracepoints"
    rows.mkdir(parents=True, exist_ok=True)
    labels = {tid: f"trace_realtime:{name}" for tid, name in _own_threads().items()}
    sampler = ThreadSampler()  # one look at the graph's threads when it connects, for names
    before = cpu_times()
    with KernelTrace() as kernel:
        if not kernel.available:
            say(f"[trace] {TRACEFS} is not mounted or not writable: tracepoints only")
        say(f"[trace] {scenario_name}, realtime, {duration_s:g} s, the default graph ...")

        def follow(line: str) -> None:
            if "graph connected" in line:
                labels.update({key.tid: f"{key.process}:{key.thread}" for key in sampler.mark()})

        result = run_graph(
            scenario,
            "ladrc",
            out / "run",
            record=True,
            env={**os.environ, ENV: str(rows)},
            say=follow,
        )
        kernel.stop(out / "sched.txt")
    steal = steal_fraction(before, cpu_times())
    if result.returncode != 0:
        raise SystemExit(f"trace_realtime: the run failed: {result.failure}")
    t = Tracepoints.load(rows, round(scenario.control_period_s * 1e9))
    sched = None
    if kernel.available:
        with (out / "sched.txt").open() as lines:
            sched = SchedTrace.parse(lines)
    stolen = f"{100 * steal:.1f} %" if steal is not None else "unknown"
    return [f"the host's stolen CPU time during the run: {stolen}", *report(t, sched, labels)]


def _own_threads() -> dict[int, str]:
    """This process's threads (the runner's): tid -> name."""
    names = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            names[int(tid)] = Path(f"/proc/self/task/{tid}/comm").read_text().strip()
        except OSError:
            continue
    return names


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m delta_studies.trace_realtime",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    parser.add_argument("--scenario", default="figure8")
    parser.add_argument("--out", type=Path, help="keep the rows and the trace here")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        for line in run(args.duration, args.scenario, out):
            print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
