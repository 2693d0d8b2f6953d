"""delta_studies.trace_realtime: the misses from the step's tracepoints, and the scheduler's
runs, against hand-worked periods and lines (no kernel trace needed)."""

from __future__ import annotations

import random

from delta_studies.trace_realtime import (
    SchedTrace,
    Tracepoints,
    collector_lines,
    misses,
    overlapping,
    report,
    windows_of,
)

MS = 1_000_000


def _rows(tmp_path, rows: list[str], name: str = "tracepoints_1.txt") -> None:
    (tmp_path / name).write_text("".join(line + "\n" for line in rows))


def test_a_command_taken_after_its_period_started_is_a_miss_and_its_slowest_hand_off_named(
    tmp_path,
):
    # state k handed at k ms + 0.1 ms; period k starts at k ms
    rows = [f"state {k} {k * MS + 100_000} {k * MS + 150_000} 7" for k in range(5)]
    rows += [f"period {k} {k * MS} {k * MS + 20_000}" for k in range(5)]
    # joint1 answers every state 0.3 ms after it; joint2 answers state 2 1.1 ms after it
    for k in range(4):
        rows.append(f"answer joint1 {k * MS} {k * MS + 200_000} {k * MS + 380_000} 8")
        rows.append(f"taken joint1 {k * MS} {k * MS + 400_000}")
        late = 1_100_000 if k == 2 else 300_000
        rows.append(f"answer joint2 {k * MS} {k * MS + 150_000} {k * MS + late} 8")
        rows.append(f"taken joint2 {k * MS} {k * MS + late + 30_000}")
    rows.append(f"taken joint2 {2 * MS} {2 * MS + 5_000_000}")  # a repeat: the first take counts
    _rows(tmp_path, rows)
    t = Tracepoints.load(tmp_path, MS)
    found, judged = misses(t)
    assert judged == 3 * 2  # periods 2, 3, 4 for two joints
    assert [(m.k, m.joint) for m in found] == [(3, "joint2")]
    (miss,) = found
    assert miss.budget_ns == 3 * MS - (2 * MS + 100_000)
    assert miss.to_controller_ns == 50_000
    assert miss.controller_ns == 950_000
    assert miss.to_plant_ns == 30_000
    assert miss.longest == "the controller's computation"
    assert windows_of(t, [3]) == [(2 * MS + 100_000, 3 * MS)]
    lines = report(t, None, {})
    assert lines[:3] == [
        "the median period [us]: the state handed over 100 after the period's start",
        "  joint1: its callback 100 after the hand-over, 180 long; taken 20 after it went out",
        "  joint2: its callback 50 after the hand-over, 150 long; taken 30 after it went out",
    ]
    assert lines[3] == "commands judged 6, missed 1 (16.67 %)"
    assert "the controller's computation 1" in lines[4]


def test_a_command_never_answered_is_a_miss_without_hand_offs(tmp_path):
    rows = [f"state {k} {k * MS + 100_000} {k * MS + 150_000} 7" for k in range(4)]
    rows += [f"period {k} {k * MS} {k * MS}" for k in range(4)]
    rows += [f"answer joint1 {k * MS} {k * MS + 200_000} {k * MS + 300_000} 8" for k in (0, 1)]
    rows += [f"taken joint1 {k * MS} {k * MS + 350_000}" for k in (0, 1)]
    _rows(tmp_path, rows)
    found, judged = misses(Tracepoints.load(tmp_path, MS))
    assert judged == 2 and [m.k for m in found] == [3]
    assert found[0].longest == "no answer" and found[0].to_plant_ns is None


def test_collector_passes_of_each_process_in_the_run_and_the_missed_windows_they_overlap(
    tmp_path,
):
    periods = [f"period {k} {k * MS} {k * MS}" for k in range(10)]
    _rows(tmp_path, periods, "tracepoints_40.txt")
    # process 41: a pass before the run (not counted), two in it; one overlaps window (3.1, 4)
    _rows(
        tmp_path,
        [f"gc 2 {-5 * MS} {-4 * MS}", "gc 0 3500000 3800000", "gc 1 7000000 7050000"],
        "tracepoints_41.txt",
    )
    t = Tracepoints.load(tmp_path, MS)
    assert t.gc == {41: [(-5 * MS, -4 * MS), (3_500_000, 3_800_000), (7_000_000, 7_050_000)]}
    lines = collector_lines(t, [(3_100_000, 4 * MS), (5_100_000, 6 * MS)], {41: "plant:python3"})
    assert lines[1].split() == ["plant", "2", "300", "1"]
    assert collector_lines(Tracepoints(), [], {}) == []


def _switch(cpu: int, t_s: float, prev: int, nxt: int, name: str = "x") -> str:
    return (
        f"  a-{prev}     [{cpu:03d}] d..2. {t_s:.6f}: sched_switch: prev_comm=a "
        f"prev_pid={prev} prev_prio=120 prev_state=S ==> next_comm={name} next_pid={nxt} "
        "next_prio=19"
    )


def test_runs_from_switches_and_their_share_of_windows_against_a_direct_sum():
    rng = random.Random(3)
    lines = []
    for cpu in (0, 1):
        t_us, running = 1_000_000, 0
        for _ in range(200):
            nxt = rng.choice([0, 11, 12, 13])
            lines.append(_switch(cpu, t_us / 1e6, running, nxt, f"n{nxt}"))
            t_us += rng.choice([10, 50, 200, 400])
            running = nxt
    lines.insert(5, "  tracer: nop (not a switch)")
    sched = SchedTrace.parse(lines)
    assert set(sched.runs) == {0, 1}
    # every run but each CPU's last (still running at the end) is kept, in order
    assert sum(len(r) for r in sched.runs.values()) == 2 * 199
    windows = [(1_000_100_000, 1_010_000_000), (1_020_000_000, 1_030_000_000)]
    used = sched.share(windows)
    # the same sums counted on a 1 us grid (every time here is a whole microsecond)
    direct: dict[int, int] = {}
    for runs in sched.runs.values():
        for start, end, tid in runs:
            for lo, hi in windows:
                inside = len(range(max(start, lo), min(end, hi), 1000))
                direct[tid] = direct.get(tid, 0) + 1000 * inside
    assert {tid: v for tid, v in direct.items() if v} == {t: v for t, v in used.items() if v}
    assert sched.names[11] == "n11"
    long = sched.long_runs(150.0)
    assert long and all(end - start >= 150_000 for runs in long.values() for start, end in runs)
    assert 0 not in long  # the idle task is not a thread's run


def test_a_run_is_the_switched_to_thread_until_the_next_switch_on_its_cpu():
    lines = [
        _switch(0, 1.000000, 0, 42, "dds.ev.0"),
        _switch(1, 1.000100, 0, 7, "python3"),
        # a line as the trace prints it with the tgid option on (someone else's setting)
        "  dds.ev.0-42 (  40) [000] d..2. 1.000400: sched_switch: prev_comm=dds.ev.0 prev_pid=42 "
        "prev_prio=18 prev_state=S ==> next_comm=swapper/0 next_pid=0 next_prio=120",
    ]
    sched = SchedTrace.parse(lines)
    assert sched.runs == {0: [(1_000_000_000, 1_000_400_000, 42)]}
    assert sched.names == {42: "dds.ev.0", 7: "python3", 0: "swapper/0"}


def test_overlapping_counts_each_window_once():
    windows = [(0, 10), (20, 30), (40, 50), (60, 70)]
    runs = [(5, 25), (45, 46), (71, 80), (-5, -1)]
    assert overlapping(windows, runs) == 3
    assert overlapping(windows, []) == 0
    assert overlapping([], runs) == 0


def test_the_kernel_trace_settings_are_set_for_the_run_and_put_back(tmp_path):
    from delta_studies.trace_realtime import KernelTrace

    root = tmp_path / "tracing"
    files = {
        "trace": "",
        "tracing_on": "0",
        "trace_clock": "[local] global counter uptime perf mono",
        "buffer_size_kb": "7 (expanded: 1408)",
        "events/sched/sched_switch/enable": "0",
        "events/sched/sched_wakeup/enable": "1",  # not ours: left as it is
    }
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text + "\n")
    with KernelTrace(root) as kernel:
        assert kernel.available
        assert (root / "trace_clock").read_text().strip() == "mono"
        assert (root / "tracing_on").read_text().strip() == "1"
        assert (root / "events/sched/sched_switch/enable").read_text().strip() == "1"
        (root / "trace").write_text("a line\n")
        kernel.stop(tmp_path / "copy.txt")
        assert (tmp_path / "copy.txt").read_text() == "a line\n"
        assert (root / "tracing_on").read_text().strip() == "0"
    restored = {name: (root / name).read_text().strip() for name in files}
    assert restored == {
        "trace": "",
        "tracing_on": "0",
        "trace_clock": "local",
        "buffer_size_kb": "1408",
        "events/sched/sched_switch/enable": "0",
        "events/sched/sched_wakeup/enable": "1",
    }


def test_without_a_trace_file_system_nothing_is_touched(tmp_path):
    from delta_studies.trace_realtime import KernelTrace

    with KernelTrace(tmp_path / "absent") as kernel:
        assert not kernel.available
        kernel.stop(tmp_path / "copy.txt")
    assert not (tmp_path / "copy.txt").exists() and not (tmp_path / "absent").exists()
