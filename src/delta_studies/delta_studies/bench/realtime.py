"""Benchmark of realtime mode: command age and deadline misses at 1 kHz, and the highest
control rate whose deadline-miss rate stays under 1 %.

Realtime mode (docs/model.md "Time and the control loop") runs the plant on the wall clock and
applies, per period, the latest command that has arrived (zero-order hold, one sample of
computational delay). A deadline miss is a period integrated without the command that answers
the state published one period before; the command age is the wall time from publishing that
state to the start of the period the command is applied in (the plant's timing report,
``delta_protocol.timing``).

Part 1 runs figure8 with LADRC at 1 kHz for ``--duration`` seconds in ``--rounds`` paired rounds
(default 3): the reduced graph (five node processes, no recorder, TF off) with the project's
realtime scheduling (SCHED_FIFO, locked memory, the plant's period by absolute deadlines:
``delta_ros.realtime``, ``delta_ros.lean_spin``) and without it
(``ExecutionOptions(realtime_scheduling=False)``), then ``fifo+rec``: the default graph
(recorder, TF, live parameters) under SCHED_FIFO (``--no-default-graph`` skips it). It prints
each run's statistics and the medians. Part 2 finds the highest control rate with misses under
1 %: reduced-graph runs of ``--search-duration`` seconds at the rates of ``--rates`` (Hz,
ascending), default scheduling, up to the first rate that does not hold: a rate holds when most
of up to ``--search-tries`` runs (default 3; two when they agree) miss under 1 %.

Two yardsticks start every round of part 1, pinned as the plant and the controllers are:

- the floor (``delta_bringup.floor``): the bare round trip between two rclpy processes at the
  same 1 kHz on absolute deadlines, with each scheduling: its miss rate (periods that start
  before their answer is in) is the machine's own. ``miss_over_floor`` is the graph's FIFO miss
  rate over the floor's FIFO miss rate (goal <= 3);
- the bare step (``delta_studies.bench.bare_step``): the graph's step alone at 1 kHz under
  SCHED_FIFO at the graph's priorities with locked memory, its plant's loop the plant node's,
  the three LADRC cores (one process) answering; a period without the answer to the previous
  state is a miss, per joint, as the plant counts them. ``miss_over_bare`` is the graph's FIFO
  miss rate over the bare step's.

Summary ratios are medians of the rounds' paired ratios (``miss_over_floor``: of the medians);
each run prints its steal time (``/proc/stat``) and, under FIFO, where its CPU went per process
and thread in us per period (``delta_studies.bench.threads``). Lines are ``KEY=VALUE``
friendly; the last are ``realtime_miss_rate=`` (part 1's median, reduced graph, FIFO),
``floor_miss_rate=``, ``miss_over_floor=``, ``bare_miss_rate=``, ``miss_over_bare=``, then, of
``fifo+rec``, ``realtime_rec_miss_rate=``, ``miss_over_floor_rec=``, ``miss_over_bare_rec=`` and
``goal_rec=met`` or ``not met`` (the issue's goal: its median <= max(3x the floor's, 0.3 %)).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from delta_bringup.floor import Floor, cpu_times, measure_floor, steal_fraction
from delta_bringup.graph import run_graph
from delta_bringup.scenario import load_scenario
from delta_ros.execution import ExecutionOptions
from delta_studies.bench.bare_step import BareRun, controller_values, run_bare_step
from delta_studies.bench.graph import floor_cpus
from delta_studies.bench.threads import ThreadSampler, breakdown_lines

SCHEDULING = {
    "fifo": ExecutionOptions(),
    "normal": ExecutionOptions(realtime_scheduling=False),
}
# the default graph (recorder, TF, live parameters) under SCHED_FIFO, beside the reduced ones
DEFAULT_GRAPH = "fifo+rec"
GOAL_FLOOR_FACTOR = 3.0  # the goal: misses <= max(3x the floor's, 0.3 %)
GOAL_MIN_MISS_RATE = 0.003
SEARCH_MISS_RATE = 0.01  # part 2: a rate holds while most of its runs miss less than this


def rec_goal(miss_rate: float, floor_miss_rate: float) -> tuple[float, bool]:
    """The issue's goal for the default graph: its bound, max(3x the floor's miss rate, 0.3 %),
    and whether ``miss_rate`` is within it."""
    bound = max(GOAL_FLOOR_FACTOR * floor_miss_rate, GOAL_MIN_MISS_RATE)
    return bound, miss_rate <= bound


def realtime_run(
    rate_hz: float,
    duration_s: float,
    options: ExecutionOptions,
    workdir: Path,
    default_graph: bool = False,
) -> dict:
    """One realtime run of figure8 (LADRC) at ``rate_hz``; the plant's timing report.
    ``default_graph``: the default graph (the recorder, its bag in ``workdir``, and the plant's
    TF), else the reduced one (no recorder, TF off)."""
    scenario = load_scenario(
        "figure8", mode="realtime", duration_s=duration_s, control_period_s=1.0 / rate_hz
    )
    report = workdir / "timing.json"
    overrides: dict = {"timing_report": str(report)}
    if not default_graph:
        overrides["tf_rate_hz"] = 0.0  # TF off
    before = cpu_times()
    marks: list[dict] = []
    with ThreadSampler() as sampler:

        def say(line: str) -> None:
            if "graph connected" in line and not marks:
                marks.append(sampler.mark())

        result = run_graph(
            scenario,
            "ladrc",
            workdir,
            record=default_graph,
            options=options,
            say=say,
            plant_overrides=overrides,
        )
        threads = sampler.since(marks[0]) if marks else {}
    if result.returncode != 0 or not report.is_file():
        raise SystemExit(
            f"bench_realtime: the run at {rate_hz:g} Hz failed: {result.failure}\n{result.logs}"
        )
    stats = json.loads(report.read_text())
    stats["steal_fraction"] = steal_fraction(before, cpu_times())
    # where the CPU went, per process and thread, in us per period (the floor's probe, which the
    # bring-up runs before a realtime run, is over by the time the graph connects)
    stats["breakdown"] = breakdown_lines(threads, scenario.steps)
    return stats


def line(label: str, stats: dict) -> str:
    def us(key: str) -> str:
        value = stats.get(key)
        return "n/a" if value is None else f"{value:.0f}"

    return (
        f"{label}: deadline_miss_rate={stats['deadline_miss_rate']:.4f} "
        f"command_age_p50_us={us('command_age_p50_us')} "
        f"command_age_p99_us={us('command_age_p99_us')} "
        f"period_late_p50_us={us('period_late_p50_us')} "
        f"period_late_p99_us={us('period_late_p99_us')}"
        + (
            f" steal={100 * stats['steal_fraction']:.1f}%"
            if stats.get("steal_fraction") is not None
            else ""
        )
    )


def ratio(graph: float, base: float, name: str = "floor") -> str:
    """graph / base, written out where the base (the floor, the bare step) missed nothing."""
    if base > 0:
        return f"{graph / base:.2f}"
    return "1.00 (neither missed)" if graph == 0 else f"inf (the {name} missed nothing)"


def paired_ratio(graph: list[float], base: list[float], name: str = "floor") -> str:
    """The median of the rounds' graph / base ratios, written out where a base missed nothing
    (then the ratio of the medians, as ``ratio`` writes it)."""
    if all(b > 0 for b in base):
        return f"{statistics.median(g / b for g, b in zip(graph, base)):.2f}"
    return ratio(statistics.median(graph), statistics.median(base), name)


def bare_line(label: str, bare: BareRun, steal: float | None) -> str:
    """``line`` of a bare step's realtime run."""
    return line(label, {**bare.stats, "steal_fraction": steal}).replace(
        "deadline_miss_rate=", "bare_miss_rate=", 1
    )


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line, checked."""
    parser = argparse.ArgumentParser(
        prog="scripts/bench_realtime",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--duration", type=float, default=5.0, help="seconds per 1 kHz run")
    parser.add_argument(
        "--rounds",
        "--repeat",
        dest="rounds",
        type=int,
        default=3,
        help="paired rounds of part 1 (the yardsticks, then the graph)",
    )
    parser.add_argument(
        "--rates",
        default="250,500,750,1000,1250,1500,2000",
        help="control rates to try in part 2, ascending [Hz] (empty: skip part 2)",
    )
    parser.add_argument(
        "--no-default-graph",
        dest="default_graph",
        action="store_false",
        help="skip fifo+rec, the default graph (recorder, TF) under SCHED_FIFO, in part 1",
    )
    parser.add_argument("--search-duration", type=float, default=4.0, help="seconds per run")
    parser.add_argument(
        "--search-tries",
        type=int,
        default=3,
        help="part 2: runs per rate at most; a rate holds when most of them miss under 1 %%",
    )
    parser.add_argument(
        "--floor-periods", type=int, default=3000, help="1 kHz periods per floor measurement"
    )
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.duration <= 0:
        parser.error("--rounds must be >= 1 and --duration > 0")
    return args


@dataclass
class Rounds:
    """What the rounds of part 1 measured, by variant (a scheduling, or ``fifo+rec``) and in
    round order."""

    results: dict[str, list[dict]] = field(
        default_factory=lambda: {n: [] for n in (*SCHEDULING, DEFAULT_GRAPH)}
    )
    floors: dict[str, list[Floor]] = field(default_factory=lambda: {n: [] for n in SCHEDULING})
    bares: list[BareRun] = field(default_factory=list)

    @property
    def bare_misses(self) -> list[float]:
        """The bare step's miss rates, by round."""
        return [bare.stats["deadline_miss_rate"] for bare in self.bares]

    @property
    def graph_misses(self) -> list[float]:
        """The graph's miss rates under SCHED_FIFO, by round."""
        return [r["deadline_miss_rate"] for r in self.results["fifo"]]

    @property
    def rec_misses(self) -> list[float]:
        """The default graph's miss rates (``fifo+rec``), by round (none: not run)."""
        return [r["deadline_miss_rate"] for r in self.results[DEFAULT_GRAPH]]

    @property
    def floor_misses(self) -> list[float]:
        """The floor's miss rates under SCHED_FIFO, by round."""
        return [f.miss_rate for f in self.floors["fifo"]]


def measure_floors(round_: int, periods: int, cpus, rounds: Rounds) -> None:
    """The floor at 1 kHz with each scheduling, printed."""
    for name, options in SCHEDULING.items():
        before = cpu_times()
        floor = measure_floor(
            "realtime",
            periods,
            1e-3,
            fifo=options.realtime_scheduling,
            cpus=cpus,
        )
        rounds.floors[name].append(floor)
        steal = steal_fraction(before, cpu_times())
        print(
            f"floor, {name:>6} scheduling, round {round_ + 1}: "
            f"floor_miss_rate={floor.miss_rate:.4f} "
            f"rtt_median_us={floor.rtt_median_us:.0f} rtt_p99_us={floor.rtt_p99_us:.0f}"
            + (f" steal={100 * steal:.1f}%" if steal is not None else "")
            + f" ({floor.scheduling})",
            flush=True,
        )


def measure_bare_step(round_: int, periods: int, controllers: dict) -> BareRun:
    """The bare step at 1 kHz under SCHED_FIFO, printed with where its CPU went."""
    before = cpu_times()
    bare = run_bare_step(periods, "realtime", fifo=True, controllers=controllers)
    print(
        bare_line(
            f"bare step, 1 kHz,   fifo scheduling, round {round_ + 1}",
            bare,
            steal_fraction(before, cpu_times()),
        ),
        flush=True,
    )
    print("  where its CPU went (us per 1 ms period, main threads first):")
    print("\n".join(bare.breakdown), flush=True)
    return bare


def label(name: str, when: str) -> str:
    """The label of a graph run's line: the variant (a scheduling, or ``fifo+rec``) and when."""
    if name == DEFAULT_GRAPH:
        return f"1 kHz, {name} (default graph: recorder, TF), {when}"
    return f"1 kHz, {name:>6} scheduling, {when}"


def run_round(
    round_: int, args: argparse.Namespace, rounds: Rounds, workdir: Path, cpus, controllers: dict
) -> None:
    """One round of part 1: the floors, the bare step, then the graph with each scheduling and
    the default graph under SCHED_FIFO (unless ``--no-default-graph``)."""
    measure_floors(round_, args.floor_periods, cpus, rounds)
    periods = int(round(args.duration * 1000.0))
    rounds.bares.append(measure_bare_step(round_, periods, controllers))
    variants = [(name, options, False) for name, options in SCHEDULING.items()]
    if args.default_graph:
        variants.append((DEFAULT_GRAPH, SCHEDULING["fifo"], True))
    for name, options, default_graph in variants:
        run_dir = workdir / f"{name.replace('+', '_')}{round_}"
        stats = realtime_run(1000.0, args.duration, options, run_dir, default_graph)
        rounds.results[name].append(stats)
        text = line(label(name, f"round {round_ + 1}"), stats)
        miss = stats["deadline_miss_rate"]
        if name == DEFAULT_GRAPH:
            text += f" miss_over_floor={ratio(miss, rounds.floor_misses[-1])}"
        if name != "normal":
            text += f" miss_over_bare={ratio(miss, rounds.bare_misses[-1], 'bare step')}"
        print(text, flush=True)
        if name != "normal":
            print("  where its CPU went (us per 1 ms period, main threads first):")
            print("\n".join(stats["breakdown"]), flush=True)


def median_stats(runs: list[dict]) -> dict[str, float]:
    """The median of each numeric figure of ``runs`` over the runs that have it."""
    return {
        key: statistics.median(r[key] for r in runs if r.get(key) is not None)
        for key in runs[0]
        if isinstance(runs[0][key], (int, float)) and any(r.get(key) is not None for r in runs)
    }


def print_medians(rounds: Rounds, count: int) -> dict[str, dict[str, float]]:
    """The medians of part 1, the bare step's and the graph's by variant, printed; the
    graph's."""
    medians = {name: median_stats(runs) for name, runs in rounds.results.items() if runs}
    bares = rounds.bares
    bare_median = {
        key: statistics.median(v for b in bares if (v := b.stats[key]) is not None)
        for key in bares[0].stats
        if any(b.stats[key] is not None for b in bares)
    }
    print(
        line(f"bare step, 1 kHz,   fifo scheduling, median of {count}", bare_median).replace(
            "deadline_miss_rate=", "bare_miss_rate=", 1
        )
    )
    for name, stats in medians.items():
        text = line(label(name, f"median of {count}"), stats)
        if name == DEFAULT_GRAPH:
            text += f" miss_over_floor={paired_ratio(rounds.rec_misses, rounds.floor_misses)}"
        if name != "normal":
            misses = rounds.rec_misses if name == DEFAULT_GRAPH else rounds.graph_misses
            text += f" miss_over_bare={paired_ratio(misses, rounds.bare_misses, 'bare step')}"
        print(text)
    return medians


def rate_holds(miss_rates: list[float], tries: int) -> bool | None:
    """Whether a rate holds (most of ``tries`` runs miss under ``SEARCH_MISS_RATE``), from the
    runs so far; None while the rest could still decide it."""
    need = tries // 2 + 1
    held = sum(m < SEARCH_MISS_RATE for m in miss_rates)
    if held >= need:
        return True
    if len(miss_rates) - held >= need:
        return False
    return None


def search_rates(
    rates: list[float], duration_s: float, workdir: Path, tries: int = 3
) -> float | None:
    """Part 2: the rates in turn, until one does not hold (most of up to ``tries`` runs miss 1 %
    or more: one run on a noisy host is not the rate's verdict); the highest that held."""
    best = None
    for rate in rates:
        misses: list[float] = []
        while (held := rate_holds(misses, tries)) is None:
            run_dir = workdir / f"rate{rate:g}_{len(misses)}"
            stats = realtime_run(rate, duration_s, ExecutionOptions(), run_dir)
            print(line(f"{rate:g} Hz, try {len(misses) + 1}", stats), flush=True)
            misses.append(stats["deadline_miss_rate"])
        if not held:
            break
        best = rate
    return best


def print_summary(
    rates: list[float], best: float | None, medians: dict[str, dict[str, float]], rounds: Rounds
) -> None:
    """The last lines: the highest rate of part 2, then part 1 against the yardsticks (the
    default graph's last, ``rec_summary``)."""
    if rates:
        print(
            "highest_rate_under_1pct_misses_hz="
            + ("none" if best is None else f"{best:g}")
            + (f" (of {', '.join(f'{r:g}' for r in rates)})")
        )
    graph_miss = medians["fifo"]["deadline_miss_rate"]
    floor_miss = statistics.median(f.miss_rate for f in rounds.floors["fifo"])
    normal_floor = statistics.median(f.miss_rate for f in rounds.floors["normal"])
    normal_miss = medians["normal"]["deadline_miss_rate"]
    print(
        f"normal scheduling: graph {normal_miss:.4f}, floor "
        f"{normal_floor:.4f}, ratio {ratio(normal_miss, normal_floor)}"
    )
    print(f"realtime_miss_rate={graph_miss:.4f}")
    print(f"floor_miss_rate={floor_miss:.4f}")
    print(f"miss_over_floor={ratio(graph_miss, floor_miss)} (goal <= 3; SCHED_FIFO)")
    print(f"bare_miss_rate={statistics.median(rounds.bare_misses):.4f}")
    print(
        f"miss_over_bare={paired_ratio(rounds.graph_misses, rounds.bare_misses, 'bare step')} "
        "(SCHED_FIFO; median of the rounds' ratios)"
    )
    if DEFAULT_GRAPH in medians:
        print("\n".join(rec_summary(medians[DEFAULT_GRAPH]["deadline_miss_rate"], rounds)))


def rec_summary(rec_miss: float, rounds: Rounds) -> list[str]:
    """The default graph's last lines: its median miss rate, its paired ratios over the floor
    and the bare step, and whether it meets the issue's goal (``rec_goal``, of the medians)."""
    floor_miss = statistics.median(rounds.floor_misses)
    bound, met = rec_goal(rec_miss, floor_miss)
    graph = "SCHED_FIFO, default graph with recorder"
    over_floor = paired_ratio(rounds.rec_misses, rounds.floor_misses)
    over_bare = paired_ratio(rounds.rec_misses, rounds.bare_misses, "bare step")
    return [
        f"realtime_rec_miss_rate={rec_miss:.4f} (goal <= max(3x floor, 0.3 %) = {bound:.4f}; "
        f"{graph})",
        f"miss_over_floor_rec={over_floor} (goal <= max(3x floor, 0.3 %); {graph}; median of "
        "the rounds' ratios)",
        f"miss_over_bare_rec={over_bare} ({graph}; median of the rounds' ratios)",
        f"goal_rec={'met' if met else 'not met'}",
    ]


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    rates = sorted(float(r) for r in args.rates.split(",") if r.strip())
    rounds = Rounds()
    cpus = floor_cpus()
    controllers = controller_values()
    with tempfile.TemporaryDirectory(prefix="bench_realtime_") as tmp:
        for round_ in range(args.rounds):
            run_round(round_, args, rounds, Path(tmp), cpus, controllers)
        medians = print_medians(rounds, args.rounds)
        best = search_rates(rates, args.search_duration, Path(tmp), args.search_tries)
    print_summary(rates, best, medians, rounds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
