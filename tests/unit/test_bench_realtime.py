"""The realtime benchmark's arithmetic (delta_studies.bench.realtime) against hand-computed
numbers: the issue's goal for the default graph, max(3x the floor's misses, 0.3 %), and the
paired ratios of its summary lines. No DDS: the rounds are made up."""

from __future__ import annotations

import pytest

from delta_bringup.floor import Floor
from delta_studies.bench.realtime import (
    DEFAULT_GRAPH,
    Rounds,
    paired_ratio,
    parse_args,
    rec_goal,
    rec_summary,
)


def floor(miss_rate: float) -> Floor:
    return Floor("realtime", 3000, 80.0, 200.0, 100.0, True, "SCHED_FIFO", 1000.0, miss_rate)


class Bare:
    """The part of a BareRun the summary reads."""

    def __init__(self, miss_rate: float) -> None:
        self.stats = {"deadline_miss_rate": miss_rate}


def rounds(rec: list[float], floors: list[float], bares: list[float]) -> Rounds:
    made = Rounds()
    made.results[DEFAULT_GRAPH] = [{"deadline_miss_rate": m} for m in rec]
    made.floors["fifo"] = [floor(m) for m in floors]
    made.bares = [Bare(m) for m in bares]
    return made


def test_the_goal_is_three_floors_above_a_tenth_of_a_percent_floor():
    # floor 0.2 %: 3x is 0.6 %, above 0.3 %
    assert rec_goal(0.0059, 0.002) == (pytest.approx(0.006), True)
    assert rec_goal(0.0060, 0.002)[1]  # on the bound is within it
    assert rec_goal(0.0061, 0.002) == (pytest.approx(0.006), False)


def test_the_goal_is_three_tenths_of_a_percent_below_that():
    # floor 0.05 %: 3x is 0.15 %, under 0.3 %, so 0.3 % is the bound
    assert rec_goal(0.0025, 0.0005) == (0.003, True)
    assert rec_goal(0.0031, 0.0005) == (0.003, False)
    assert rec_goal(0.0, 0.0) == (0.003, True)  # a floor that missed nothing


def test_the_paired_ratio_is_the_median_of_the_rounds_ratios():
    # ratios 2.0, 5.0, 1.5: median 2.0 (the ratio of the medians would be 0.004 / 0.001 = 4.0)
    assert paired_ratio([0.004, 0.005, 0.003], [0.002, 0.001, 0.002], "floor") == "2.00"
    # a floor that missed nothing in one round: the ratio of the medians, written out
    assert paired_ratio([0.004, 0.005, 0.003], [0.002, 0.0, 0.002], "floor") == "2.00"
    assert paired_ratio([0.001], [0.0], "floor") == "inf (the floor missed nothing)"
    assert paired_ratio([0.0], [0.0], "floor") == "1.00 (neither missed)"


def test_the_summary_lines_of_the_default_graph():
    made = rounds(rec=[0.004, 0.005, 0.003], floors=[0.002, 0.001, 0.002], bares=[0.004] * 3)
    lines = rec_summary(0.004, made)
    keys = [text.split("=", 1)[0] for text in lines]
    assert keys == [
        "realtime_rec_miss_rate",
        "miss_over_floor_rec",
        "miss_over_bare_rec",
        "goal_rec",
    ]
    # median floor 0.2 %: bound 0.6 %, the median 0.4 % meets it
    assert lines[0].startswith("realtime_rec_miss_rate=0.0040 (goal <= max(3x floor, 0.3 %) ")
    assert "= 0.0060;" in lines[0]
    assert lines[1].startswith("miss_over_floor_rec=2.00 (goal <= max(3x floor, 0.3 %); ")
    assert "SCHED_FIFO, default graph with recorder" in lines[1]
    assert lines[2].startswith("miss_over_bare_rec=1.00 ")  # 1.0, 1.25, 0.75
    assert lines[3] == "goal_rec=met"
    # 0.7 % is over 0.6 %
    assert rec_summary(0.007, made)[3] == "goal_rec=not met"


def test_the_default_graph_runs_unless_asked_not_to():
    assert parse_args([]).default_graph
    assert not parse_args(["--no-default-graph"]).default_graph


@pytest.mark.parametrize(
    ("misses", "decided"),
    [
        ([], None),
        ([0.001], None),
        ([0.001, 0.002], True),  # two of three under 1 %: the third cannot change it
        ([0.02, 0.03], False),
        ([0.001, 0.02], None),
        ([0.001, 0.02, 0.005], True),
        ([0.001, 0.02, 0.01], False),  # 1 % itself does not hold
    ],
)
def test_a_rate_holds_when_most_of_its_tries_miss_under_one_percent(misses, decided):
    from delta_studies.bench.realtime import rate_holds

    assert rate_holds(misses, 3) is decided


def test_the_search_tries_each_rate_until_decided_and_stops_at_the_first_that_fails(
    monkeypatch, tmp_path, capsys
):
    from delta_studies.bench import realtime

    tries = {250.0: [0.001, 0.002], 500.0: [0.02, 0.001, 0.003], 1000.0: [0.03, 0.001, 0.02]}
    runs: list[float] = []

    def fake_run(rate, duration_s, options, workdir, default_graph=False):
        runs.append(rate)
        return {"deadline_miss_rate": tries[rate][runs.count(rate) - 1], "steal_fraction": 0.0}

    monkeypatch.setattr(realtime, "realtime_run", fake_run)
    best = realtime.search_rates([250.0, 500.0, 1000.0, 2000.0], 1.0, tmp_path, tries=3)
    assert best == 500.0
    assert runs == [250.0, 250.0, 500.0, 500.0, 500.0, 1000.0, 1000.0, 1000.0]
    assert "1000 Hz, try 3: deadline_miss_rate=0.0200" in capsys.readouterr().out
    assert parse_args([]).search_tries == 3
