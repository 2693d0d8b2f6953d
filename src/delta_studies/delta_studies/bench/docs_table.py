"""The speed figures of docs/performance.md, measured and written by one command.

``scripts/bench_docs [--write]`` runs ``scripts/bench_graph`` twice and ``scripts/bench_realtime``
twice (so the tables show whether two runs agree), in turn, and prints the tables of their
ratios to the yardsticks against the goals; ``--write`` puts it into docs/performance.md
between the markers ``BEGIN`` and ``END`` (the section "The figures now").

The pure part (``graph_figures``, ``realtime_figures``, ``render_table``, ``replace_section``)
reads the benches' ``KEY=VALUE`` lines and is tested without running them.
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import os
import re
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

BEGIN = "<!-- bench_docs: begin (scripts/bench_docs --write) -->"
END = "<!-- bench_docs: end -->"

_KEY = re.compile(r"^(?P<key>[a-z_0-9]+(?:\[[^\]]+\])?)=(?P<value>.*)$", re.MULTILINE)
_VARIANT = re.compile(r"^rtf\[(?P<name>[^\]]+)\]$")

GRAPH_GOALS = {"step_over_bare": 1.25, "cpu_over_bare": 1.5}
"""The lockstep goals (issue 32): at most this, with and without the recorder."""


def summary_values(text: str) -> dict[str, str]:
    """The ``KEY=VALUE`` lines of a bench's output (the value: the rest of the line)."""
    return {m["key"]: m["value"].strip() for m in _KEY.finditer(text)}


def graph_figures(text: str) -> dict[str, dict[str, float]]:
    """Per variant of a ``bench_graph`` output (its ``rtf[NAME]=``, ``step_over_bare[NAME]=``,
    ``cpu_over_bare[NAME]=`` lines), its medians ``rtf``, ``step_over_bare``, ``cpu_over_bare``."""
    values = summary_values(text)
    names = [m["name"] for key in values if (m := _VARIANT.match(key))]
    if not names:
        raise ValueError("no per-variant figures in the bench_graph output")
    keys = ("rtf", "step_over_bare", "cpu_over_bare")
    return {name: {k: float(values[f"{k}[{name}]"].split()[0]) for k in keys} for name in names}


def realtime_figures(text: str) -> dict[str, str]:
    """The summary of a ``bench_realtime`` output that the table shows."""
    values = summary_values(text)
    keys = (
        "realtime_rec_miss_rate",
        "floor_miss_rate",
        "bare_miss_rate",
        "miss_over_floor_rec",
        "miss_over_bare_rec",
        "goal_rec",
        "highest_rate_under_1pct_misses_hz",
    )
    missing = [k for k in keys if k not in values]
    if missing:
        raise ValueError(f"bench_realtime output lacks {', '.join(missing)}")
    # a figure is the value's first word; the goal's verdict is the whole value (met, not met)
    return {k: values[k] if k == "goal_rec" else values[k].split()[0] for k in keys}


def _agreement(a: float, b: float) -> str:
    """How far apart two runs' figures are, relative to the smaller ('-' if that is not > 0)."""
    if not (min(a, b) > 0 and math.isfinite(a) and math.isfinite(b)):
        return "-"
    return f"{abs(a - b) / min(a, b) * 100:.0f} %"


def _number(text: str) -> float:
    """A figure's value, NaN where the bench printed a word (``inf`` stays infinite)."""
    try:
        return float(text)
    except ValueError:
        return math.nan


def _realtime_rows(runs: Sequence[Mapping[str, str]]) -> list[str]:
    """The realtime table: the default graph's misses with the recorder, its yardsticks and the
    highest rate under 1 % misses, per run, against the goals."""
    head = " | ".join(f"run {i + 1}" for i in range(len(runs)))
    lines = [
        f"| realtime, SCHED_FIFO | {head} | two runs differ by | goal |",
        "|---|" + "---|" * len(runs) + "---|---|",
    ]
    verdicts = [run["goal_rec"] for run in runs]
    goal_rec = "met" if all(v == "met" for v in verdicts) else "not met"
    for key, label, percent, goal in (
        (
            "realtime_rec_miss_rate",
            "misses at 1 kHz, default graph",
            True,
            f"<= max(3x the floor's, 0.3 %) ({goal_rec})",
        ),
        ("floor_miss_rate", "misses of the floor", True, ""),
        ("bare_miss_rate", "misses of the bare step", True, ""),
        ("miss_over_floor_rec", "default graph / floor", False, ""),
        ("miss_over_bare_rec", "default graph / bare step", False, ""),
        (
            "highest_rate_under_1pct_misses_hz",
            "highest rate under 1 % misses (Hz)",
            False,
            ">= 1000 ("
            + (
                "met"
                if all(_number(r["highest_rate_under_1pct_misses_hz"]) >= 1000 for r in runs)
                else "not met"
            )
            + ")",
        ),
    ):
        values = [_number(run[key]) * (100 if percent else 1) for run in runs]
        cells = " | ".join(
            (f"{v:.2f} %" if percent else f"{v:g}") if math.isfinite(v) else run[key]
            for v, run in zip(values, runs)
        )
        differ = _agreement(values[0], values[1]) if len(runs) >= 2 else "-"
        lines.append(f"| {label} | {cells} | {differ} | {goal} |")
    return lines


def render_table(
    graph_runs: Sequence[Mapping[str, Mapping[str, float]]],
    realtime_runs: Sequence[Mapping[str, str]],
    when: str,
    command: str,
) -> str:
    """The markdown the section holds: lockstep ratios per variant and run (with the two runs'
    difference) against the goals, then the realtime runs' figures the same way."""
    names = list(graph_runs[0])
    runs = len(graph_runs)
    head = " | ".join(f"run {i + 1}" for i in range(runs))
    lines = [
        f"Measured {when} by `{command}` (each bench run: medians of its rounds, ratios to the",
        "yardsticks of the same round; a miss rate over a floor that missed nothing is inf).",
        "",
        f"| variant | figure | {head} | two runs differ by | goal |",
        "|---|---|" + "---|" * runs + "---|---|",
    ]
    for name in names:
        for key, label in (
            ("step_over_bare", "wall per step / bare"),
            ("cpu_over_bare", "CPU / bare"),
        ):
            values = [run[name][key] for run in graph_runs]
            cells = " | ".join(f"{v:.2f}" for v in values)
            differ = _agreement(values[0], values[1]) if runs >= 2 else "-"
            goal = GRAPH_GOALS[key]
            met = "met" if all(v <= goal for v in values) else "not met"
            lines.append(f"| {name} | {label} | {cells} | {differ} | <= {goal} ({met}) |")
        rtf = " | ".join(f"{run[name]['rtf']:.2f}" for run in graph_runs)
        lines.append(f"| {name} | real-time factor | {rtf} | | |")
    lines += ["", *_realtime_rows(realtime_runs)]
    return "\n".join(lines) + "\n"


def replace_section(page: str, table: str) -> str:
    """``page`` with what lies between ``BEGIN`` and ``END`` replaced by ``table``."""
    start, end = page.find(BEGIN), page.find(END)
    if start < 0 or end < start:
        raise ValueError(f"the page has no section between {BEGIN!r} and {END!r}")
    return page[: start + len(BEGIN)] + "\n\n" + table + "\n" + page[end:]


def _run(script: Path, args: Sequence[str]) -> str:
    print(f"[bench_docs] {script.name} {' '.join(args)}", flush=True)
    done = subprocess.run(
        [str(script), *args], capture_output=True, text=True, env=os.environ.copy(), check=False
    )
    if done.returncode != 0:
        sys.stderr.write(done.stdout[-4000:] + done.stderr[-4000:])
        raise SystemExit(f"[bench_docs] {script.name} failed (exit {done.returncode})")
    return done.stdout


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="scripts/bench_docs", description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=3, help="rounds of each bench")
    parser.add_argument("--duration", type=float, default=5.0, help="seconds per graph run")
    parser.add_argument("--write", action="store_true", help="write docs/performance.md")
    parser.add_argument("--repo", type=Path, default=Path.cwd(), help="the repository's root")
    options = parser.parse_args(argv)
    repo = options.repo
    scripts = repo / "scripts"
    graph_args = ["--rounds", str(options.rounds), "--duration", str(options.duration)]
    graph_runs = [graph_figures(_run(scripts / "bench_graph", graph_args)) for _ in range(2)]
    realtime_args = ["--rounds", str(options.rounds)]
    realtime = [realtime_figures(_run(scripts / "bench_realtime", realtime_args)) for _ in range(2)]
    command = f"scripts/bench_docs --rounds {options.rounds} --duration {options.duration:g}"
    table = render_table(graph_runs, realtime, dt.date.today().isoformat(), command)
    print(table, end="")
    if options.write:
        page = repo / "docs" / "performance.md"
        page.write_text(replace_section(page.read_text(), table))
        print(f"[bench_docs] wrote {page.relative_to(repo)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
