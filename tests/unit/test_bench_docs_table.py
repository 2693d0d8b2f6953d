"""The figures table of docs/performance.md (delta_studies.bench.docs_table): read from the
benches' printed lines, rendered against the goals, put between the page's markers."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from delta_studies.bench.docs_table import (
    BEGIN,
    END,
    graph_figures,
    realtime_figures,
    render_table,
    replace_section,
)
from delta_studies.bench.graph import Rounds, variant_lines


def graph_output() -> str:
    """bench_graph's per-variant lines, made by bench_graph itself from three rounds."""
    rounds = Rounds(["default", "default+rec"])
    for name, rtfs, against in (
        ("default", (2.27, 2.41, 2.1), [(1.30, 1.51), (1.2, 1.4), (1.4, 1.6)]),
        ("default+rec", (1.58, 1.5, 1.6), [(1.62, 1.61), (1.7, 1.7), (1.5, 1.5)]),
    ):
        rounds.runs[name] = [SimpleNamespace(rtf=r) for r in rtfs]
        rounds.against[name] = against
    return "startup_s=2.13\nstep_over_bare=1.30 (default)\n" + "\n".join(variant_lines(rounds))


REALTIME = """\
realtime_miss_rate=0.0157
floor_miss_rate=0.0043
bare_miss_rate=0.0066
realtime_rec_miss_rate=0.0133 (goal <= max(3x floor, 0.3 %) = 0.0130; SCHED_FIFO)
miss_over_floor_rec=3.08 (goal <= max(3x floor, 0.3 %))
miss_over_bare_rec=2.02 (SCHED_FIFO, default graph with recorder; median of the rounds' ratios)
goal_rec=not met
highest_rate_under_1pct_misses_hz=1000 (of 250, 500)
"""


def test_the_medians_and_the_realtime_summary_are_read() -> None:
    figures = graph_figures(graph_output())
    assert list(figures) == ["default", "default+rec"]  # the first variant's lines are not one
    # the medians of the three rounds
    assert figures["default"] == {"rtf": 2.27, "step_over_bare": 1.30, "cpu_over_bare": 1.51}
    assert figures["default+rec"] == {"rtf": 1.58, "step_over_bare": 1.62, "cpu_over_bare": 1.61}
    rt = realtime_figures(REALTIME)
    assert rt["realtime_rec_miss_rate"] == "0.0133" and rt["goal_rec"] == "not met"
    assert rt["highest_rate_under_1pct_misses_hz"] == "1000"
    with pytest.raises(ValueError, match="no per-variant figures"):
        graph_figures("nothing")
    with pytest.raises(ValueError, match="lacks goal_rec"):
        realtime_figures(REALTIME.replace("goal_rec=not met\n", ""))


def test_the_table_holds_both_runs_their_difference_and_the_goals() -> None:
    one = graph_figures(graph_output())
    two = {k: dict(v) for k, v in one.items()}
    two["default"]["step_over_bare"] = 1.17  # 1.30 vs 1.17: 11 % apart; 1.17 alone would meet
    rt_one = realtime_figures(REALTIME)
    rt_two = realtime_figures(
        REALTIME.replace("realtime_rec_miss_rate=0.0133", "realtime_rec_miss_rate=0.0266")
        .replace("floor_miss_rate=0.0043", "floor_miss_rate=0.0000")
        .replace("miss_over_floor_rec=3.08", "miss_over_floor_rec=inf")
        .replace("goal_rec=not met", "goal_rec=met")
        .replace("hz=1000 (of", "hz=750 (of")
    )
    table = render_table([one, two], [rt_one, rt_two], "2026-12-25", "cmd")
    rows = {tuple(c.strip() for c in line.split("|")[1:3]): line for line in table.splitlines()}
    wall = rows[("default", "wall per step / bare")]
    assert "| 1.30 | 1.17 | 11 % | <= 1.25 (not met) |" in wall
    cpu = rows[("default+rec", "CPU / bare")]
    assert "| 1.61 | 1.61 | 0 % | <= 1.5 (not met) |" in cpu
    realtime = {line.split("|")[1].strip(): line for line in table.splitlines() if "|" in line}
    # 0.0133 and 0.0266 as percentages, 100 % apart; one run not met, so not met
    assert (
        "| 1.33 % | 2.66 % | 100 % | <= max(3x the floor's, 0.3 %) (not met) |"
        in realtime["misses at 1 kHz, default graph"]
    )
    assert "| 0.43 % | 0.00 % | - |" in realtime["misses of the floor"]  # no ratio to 0
    assert "| 3.08 | inf | - |" in realtime["default graph / floor"]
    assert "| 2.02 | 2.02 | 0 % |" in realtime["default graph / bare step"]
    assert (
        "| 1000 | 750 | 33 % | >= 1000 (not met) |"
        in (realtime["highest rate under 1 % misses (Hz)"])
    )
    met = render_table([one], [rt_two | {"highest_rate_under_1pct_misses_hz": "1250"}], "", "")
    assert "(met) |" in met.splitlines()[-6] and ">= 1000 (met)" in met.splitlines()[-1]


def test_the_section_between_the_markers_is_replaced_and_nothing_else() -> None:
    page = f"# Title\n\nbefore\n{BEGIN}\nold table\n{END}\nafter\n"
    new = replace_section(page, "| new |\n")
    assert new == f"# Title\n\nbefore\n{BEGIN}\n\n| new |\n\n{END}\nafter\n"
    assert replace_section(new, "| new |\n") == new  # idempotent
    with pytest.raises(ValueError, match="no section"):
        replace_section("# no markers\n", "x")
