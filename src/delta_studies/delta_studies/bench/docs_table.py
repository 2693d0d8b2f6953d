"""The speed figures of docs/performance.md, measured and written by one command.

``scripts/bench_docs [--write]`` runs ``scripts/bench_graph`` twice (so the table shows whether
two runs agree) and ``scripts/bench_realtime`` once, in turn, and prints the table of their
ratios to the yardsticks against the goals; ``--write`` puts it into docs/performance.md
between the markers ``BEGIN`` and ``END`` (the section "The figures now").

The pure part (``graph_figures``, ``realtime_figures``, ``render_table``, ``replace_section``)
reads the benches' ``KEY=VALUE`` lines and is tested without running them.
"""

from __future__ import annotations

import argparse
import datetime as dt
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
        "goal_rec",
        "highest_rate_under_1pct_misses_hz",
    )
    missing = [k for k in keys if k not in values]
    if missing:
        raise ValueError(f"bench_realtime output lacks {', '.join(missing)}")
    # a figure is the value's first word; the goal's verdict is the whole value (met, not met)
    return {k: values[k] if k == "goal_rec" else values[k].split()[0] for k in keys}


def _agreement(a: float, b: float) -> str:
    return f"{abs(a - b) / min(a, b) * 100:.0f} %"


def render_table(
    graph_runs: Sequence[Mapping[str, Mapping[str, float]]],
    realtime: Mapping[str, str],
    when: str,
    command: str,
) -> str:
    """The markdown the section holds: lockstep ratios per variant and run (with the two runs'
    difference) against the goals, then the realtime line."""
    names = list(graph_runs[0])
    runs = len(graph_runs)
    head = " | ".join(f"run {i + 1}" for i in range(runs))
    lines = [
        f"Measured {when} by `{command}` (each bench_graph run: medians of its rounds, ratios to",
        "the bare step of the same round).",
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
    rate = float(realtime["realtime_rec_miss_rate"]) * 100
    over = realtime["miss_over_floor_rec"]
    over = "none (the floor missed no period)" if over == "inf" else over
    lines += [
        "",
        f"Realtime at 1 kHz, SCHED_FIFO, the default graph with the recorder: {rate:.2f} % of the "
        f"periods missed (the floor {float(realtime['floor_miss_rate']) * 100:.2f} %, the bare "
        f"step {float(realtime['bare_miss_rate']) * 100:.2f} %; over the floor "
        f"{over}; goal max(3x the floor's, 0.3 %): "
        f"{realtime['goal_rec']}); the highest rate under 1 % misses "
        f"{realtime['highest_rate_under_1pct_misses_hz']} Hz (goal 1000).",
    ]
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
    realtime = realtime_figures(_run(scripts / "bench_realtime", ["--rounds", str(options.rounds)]))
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
