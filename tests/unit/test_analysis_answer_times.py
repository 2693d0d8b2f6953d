"""The controllers' answer times of a realtime run (delta_analysis.answer_times) and
timing.png (delta_analysis.figures), against hand-built publish times whose every number is
known: h = 1 ms, steps k = 0..100 (a state published at WALL0 + k h + 37 us, about the
2026 wall clock in ns, so that float64 could not hold the differences), and per joint

    joint1  answers 0.25 h after the state, every step
    joint2  answers k / 100 h after it (0.01 .. 1.00 h): median 0.505 h, p99 0.9901 h
            (np.percentile, linear), max 1 h, none later than 1 h
    joint3  answers 0.3 h after it, 1.5 h at steps 10 and 20, none at step 50: 99 answers,
            median 0.3 h, p99 1.5 h (rank 0.99 x 98 = 97.02 falls between the two 1.5 h),
            max 1.5 h, two later than 1 h

Step 0 (the start's handshake) is answered 40 h late and must be left out; a re-sent state
and a re-sent effort keep their first message; an effort stamped between two steps is no
answer (counted). The plant's summary: command age p50 900 us, p99 1899 us, 3.33 % misses.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import test_analysis_synthetic as syn
from matplotlib.figure import Figure
from rclpy.serialization import serialize_message

from delta_analysis.answer_times import NO_SOURCE_TIMESTAMPS, PublishTimes, answer_times
from delta_analysis.report import analyse_run, analyze_runs
from delta_analysis.runs import load_bag_run
from delta_bag import BagWriter, open_bag
from delta_ros.run_end import RunEnd, build_run_end

H = 1e-3
H_NS = 1_000_000
STEPS = 101  # k = 0..100
WALL0 = 1_798_120_669_718_052_879  # a wall clock [ns] beyond float64's 1 ns resolution
OFFSET_NS = 37_000  # the state of step k is published 37 us after k h
PLANT_TIMING = {
    "periods": 100,
    "commands": 300,
    "command_age_p50_us": 900.0,
    "command_age_p99_us": 1899.0,
    "deadline_miss_rate": 0.0333,
}


def _delays_ns(k: int) -> tuple[int, int, int | None]:
    """Each joint's answer time to the state of step k [ns] (module docstring)."""
    if k == 0:
        return 40 * H_NS, 40 * H_NS, 40 * H_NS
    joint3 = None if k == 50 else (1_500_000 if k in (10, 20) else 300_000)
    return 250_000, k * 10_000, joint3


def _state_publish_ns(stamp_ns: int) -> int:
    return WALL0 + stamp_ns + OFFSET_NS


def _publish_times() -> PublishTimes:
    stamps = [k * H_NS for k in range(STEPS)]
    state_stamps = stamps + [5 * H_NS]  # step 5 re-sent later: the first is its state
    state_pub = [_state_publish_ns(s) for s in stamps] + [_state_publish_ns(5 * H_NS) + 900_000]
    efforts = {}
    for i, joint in enumerate(syn.JOINTS):
        e_stamps, e_pub = [], []
        for k, stamp in enumerate(stamps):
            delay = _delays_ns(k)[i]
            if delay is not None:
                e_stamps.append(stamp)
                e_pub.append(_state_publish_ns(stamp) + delay)
        e_stamps += [7 * H_NS, 7 * H_NS + 500_000]  # a re-send of step 7, an off-grid stamp
        e_pub += [_state_publish_ns(7 * H_NS) + 3 * H_NS, _state_publish_ns(7 * H_NS) + 1]
        efforts[joint] = (np.array(e_stamps, np.int64), np.array(e_pub, np.int64))
    return PublishTimes(
        state_stamp_ns=np.array(state_stamps, np.int64),
        state_publish_ns=np.array(state_pub, np.int64),
        state_log_ns=np.array(state_stamps, np.int64),  # a use_sim_time recording's log times
        efforts=efforts,
    )


def test_answer_times_of_the_hand_built_case():
    answers = answer_times(_publish_times(), H, PLANT_TIMING)
    assert answers.available and answers.joints == syn.JOINTS
    k = np.arange(1, STEPS)
    np.testing.assert_allclose(answers.t, k * H, rtol=0, atol=1e-15)  # step 0 left out
    np.testing.assert_allclose(answers.periods[:, 0], 0.25, rtol=0, atol=1e-9)
    np.testing.assert_allclose(answers.periods[:, 1], k / 100.0, rtol=0, atol=1e-9)
    joint3 = np.where(np.isin(k, (10, 20)), 1.5, 0.3)
    joint3[k == 50] = np.nan
    np.testing.assert_allclose(answers.periods[:, 2], joint3, rtol=0, atol=1e-9)
    assert answers.unknown_stamps == {j: 1 for j in syn.JOINTS}
    summary = answers.summary()
    expected = {
        "joint1": (100, 0.25, 0.25, 0.25, 0),
        "joint2": (100, 0.505, 0.9901, 1.0, 0),
        "joint3": (99, 0.3, 1.5, 1.5, 2),
    }
    for joint, (n, median, p99, top, over) in expected.items():
        got = summary[joint]
        assert got["answers"] == n and got["over_period"] == over
        assert got["median"] == pytest.approx(median, abs=1e-9)
        assert got["p99"] == pytest.approx(p99, abs=1e-9)
        assert got["max"] == pytest.approx(top, abs=1e-9)
        assert got["over_period_fraction"] == pytest.approx(over / n)
    assert answers.plant_age_p50_periods == pytest.approx(0.9)
    assert answers.plant_age_p99_periods == pytest.approx(1.899)
    assert answers.deadline_miss_rate == pytest.approx(0.0333)


def test_without_source_timestamps_there_are_no_answer_times():
    publish = _publish_times()
    same = PublishTimes(
        publish.state_stamp_ns, publish.state_publish_ns, publish.state_publish_ns, publish.efforts
    )
    answers = answer_times(same, H)
    assert answers.unavailable == NO_SOURCE_TIMESTAMPS and not answers.available
    assert not np.any(np.isfinite(answers.periods))
    assert math.isnan(answers.plant_age_p50_periods)  # no plant summary given


# ------------------------------------------------------------------ through a bag
def _parameters(mode: str) -> dict:
    parameters = copy.deepcopy(syn.PARAMETERS)
    parameters["/plant"]["mode"] = mode
    parameters["/plant"]["duration_s"] = (STEPS - 1) * H
    return parameters


def _series() -> dict[str, np.ndarray]:
    return {k: v[:STEPS] for k, v in syn.cached_series().items()}


def _bag(tmp_path: Path, mode: str) -> Path:
    """The synthetic run's first 101 steps as the graph records them in ``mode``, with the
    publish times of the module docstring and the plant's /plant/run_end (timing in
    realtime)."""
    base = syn.write_bag(tmp_path / f"base-{mode}", _series(), parameters=_parameters(mode))
    contents = open_bag(base)
    efforts = {f"/{j}/effort_command": i for i, j in enumerate(syn.JOINTS)}
    messages = []
    for m in contents.messages():
        stamp = m.log_time_ns  # write_bag logs every message at its step's stamp
        publish = _state_publish_ns(stamp)
        if m.topic in efforts:
            delay = _delays_ns(stamp // H_NS)[efforts[m.topic]]
            if delay is None:
                continue
            publish += delay
        messages.append((m.log_time_ns, m.topic, m.data, publish))
    end = RunEnd(
        "completed",
        0,
        STEPS - 1,
        (STEPS - 1) * H,
        "run completed",
        PLANT_TIMING if mode == "realtime" else None,
    )
    last = (STEPS - 1) * H_NS
    messages.append(
        (last + 1, "/plant/run_end", serialize_message(build_run_end(end)), WALL0 + last + H_NS)
    )
    path = tmp_path / mode / "bag"
    with BagWriter(path, custom_data=contents.metadata.custom_data) as bag:
        for topic in contents.topics:
            bag.add_topic(topic.name, topic.type, topic.offered_qos_profiles)
        bag.add_topic("/plant/run_end", "diagnostic_msgs/msg/DiagnosticStatus", [])
        for log_ns, topic, data, publish_ns in messages:
            bag.write(topic, data, log_ns, publish_ns)
    return path


def test_a_realtime_bag_draws_timing_png_with_the_answer_times(tmp_path):
    run = load_bag_run(_bag(tmp_path, "realtime"), "rt")
    assert run.info.mode == "realtime" and run.plant_timing is not None
    captured: dict[str, Figure] = {}
    original = Figure.savefig

    def record(self, fname, *args, **kwargs):
        captured[Path(str(fname)).name] = self
        return original(self, fname, *args, **kwargs)

    mp = pytest.MonkeyPatch()
    mp.setattr(Figure, "savefig", record)
    try:
        result = analyze_runs([run], tmp_path / "out")
    finally:
        mp.undo()
    assert result["figures"]["timing"] == "timing.png"
    assert (tmp_path / "out" / "timing.png").is_file()
    assert "](timing.png)" in (tmp_path / "out" / "report.md").read_text()
    found = result["runs"]["rt"]["loop_timing"]["answer_times"]
    assert found["unit"] == "control periods"
    assert found["joints"]["joint2"]["median"] == pytest.approx(0.505, abs=1e-9)
    assert found["joints"]["joint2"]["p99"] == pytest.approx(0.9901, abs=1e-9)
    assert found["joints"]["joint3"]["over_period"] == 2
    assert found["joints"]["joint3"]["answers"] == 99

    fig = captured["timing.png"]
    assert fig.get_suptitle().startswith(
        "Realtime: controller answer time vs. the control period h = 1 ms"
    )
    assert "3.33 %" in fig.get_suptitle()
    series = [ax for ax in fig.axes if ax.get_ylabel().endswith("answer time [periods h]")]
    assert [ax.get_ylabel().split()[0] for ax in series] == list(syn.JOINTS)
    k = np.arange(1, STEPS)
    expected = [np.full(k.size, 0.25), k / 100.0, np.where(np.isin(k, (10, 20)), 1.5, 0.3)]
    for j, ax in enumerate(series):
        lines = {line.get_label(): line for line in ax.get_lines()}
        dots_label = "answer time, one dot per step (rt)"
        dots = lines[dots_label].get_xydata()
        keep = k != 50 if j == 2 else np.ones(k.size, bool)
        np.testing.assert_allclose(dots[:, 0], k[keep] * H, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dots[:, 1], expected[j][keep], rtol=0, atol=1e-9)
        marks = {label: line.get_ydata()[0] for label, line in lines.items() if label != dots_label}
        assert marks["1 period h: the budget to act in the next period"] == 1.0
        p50 = next(v for label, v in marks.items() if label.startswith("plant's command age p50"))
        p99 = next(v for label, v in marks.items() if label.startswith("plant's command age p99"))
        assert (p50, p99) == (pytest.approx(0.9), pytest.approx(1.899))
        assert ax.get_ylim()[1] > 1.899  # the plant's p99 on the plot
        assert ax.get_xlabel() in ("", "time t_k of the state answered [s]")
    assert series[-1].get_xlabel() == "time t_k of the state answered [s]"
    assert fig.legends and len(fig.legends[0].get_texts()) == 4


def test_a_lockstep_bag_has_no_answer_times_and_no_timing_figure(tmp_path):
    run = load_bag_run(_bag(tmp_path, "lockstep"), "ls")
    assert run.info.mode == "lockstep" and run.publish_times is not None
    analysed = analyse_run(run)
    assert analysed.answers is None
    assert "answer_times" not in analysed.metrics["loop_timing"]
    assert analysed.figure_run().answer_times is None


def test_timing_png_draws_only_the_runs_with_answer_times_each_in_its_colour(tmp_path):
    """A lockstep run beside a realtime one (analyze A B): timing.png draws the realtime run
    only, in the colour it has in every other figure (C1, the second run)."""
    from delta_analysis import figures as figs

    n = 5
    zeros = np.zeros((n, 3))

    def figure_run(label: str) -> figs.FigureRun:
        t = np.arange(n) * H
        return figs.FigureRun(label, t, zeros, zeros, zeros, zeros, zeros, zeros, zeros, None, 0, 1)

    lockstep, realtime = figure_run("lockstep-run"), figure_run("rt")
    realtime.answer_times = answer_times(_publish_times(), H, PLANT_TIMING)
    captured = {}
    original = Figure.savefig

    def record(self, fname, *args, **kwargs):
        captured["fig"] = self
        return original(self, fname, *args, **kwargs)

    mp = pytest.MonkeyPatch()
    mp.setattr(Figure, "savefig", record)
    try:
        figs.timing_figure([lockstep, realtime], tmp_path / "timing.png")
    finally:
        mp.undo()
    fig = captured["fig"]
    dots = [line for ax in fig.axes for line in ax.get_lines() if line.get_marker() == "."]
    assert len(dots) == 3  # one series per joint, the realtime run's
    assert {line.get_label() for line in dots} == {"answer time, one dot per step (rt)"}
    assert {line.get_color() for line in dots} == {"C1"}
    assert "lockstep-run" not in fig.get_suptitle()
