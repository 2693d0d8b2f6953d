"""Benchmark of the lockstep node graph: real-time factor and where each step's time goes.

Runs figure8 with LADRC through the real graph (five node processes; ``+rec``: the recorder
too) once per variant in each of ``--rounds`` rounds (default 3; paired runs, medians). Each
round starts with the floor (``delta_bringup.floor``) and a plain ping-pong beside it
(``bare_step.measure_pingpong``); each variant runs right after the bare step it is set against
(``delta_studies.bench.bare_step``, with a recorder-like process for ``+rec``).

Variants (``--variants``, default ``default,default+rec``; the first is the reference;
``VARIANTS`` holds what each changes): ``default``; the protocol ``per-step``,
``window-only``; the layout ``composed``, ``separate``, ``composed-events``,
``separate-events``; ``nofreeze``, ``noservices``, ``unpinned``; the executor ``single``,
``events``; ``async`` publication; each also with ``+rec``.

Per run: the real-time factor, the plant's split of a step, the CPU per step of all node
processes, ``step_over_bare=`` and ``cpu_over_bare=``, and where the CPU went per process and
thread (``delta_studies.bench.threads``); then per variant the medians and the
ratios to the first variant, paired by round. The last lines, medians of the rounds (ratios
paired by round): ``startup_s=``, ``cpu_per_step_us=``, ``lockstep_rtf=`` (first variant),
``floor_rtt_median_us=``, ``floor_rtt_p99_us=``, ``floor_cpu_per_roundtrip_us=``,
``cpu_over_floor=``, ``recorder_ratio=`` and ``bare_recorder_ratio=`` (where measured),
``step_over_floor=``, ``pingpong_rtt_median_us=``, ``floor_over_pingpong=``,
``bare_step_us=``, ``bare_cpu_per_step_us=``, ``step_over_bare=``, ``cpu_over_bare=``; then
per variant ``rtf[NAME]=``, ``step_over_bare[NAME]=``, ``cpu_over_bare[NAME]=``.

What each figure means, the goals and the measurements: docs/performance.md, "The bare step".
"""

import argparse
import math
import os
import re
import statistics
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from delta_bringup.floor import Floor, measure_floor
from delta_bringup.graph import cpu_plan, run_graph
from delta_bringup.scenario import load_scenario
from delta_protocol.names import JOINTS, PLANT, TRAJECTORY, controller_fqn
from delta_ros.execution import ExecutionOptions
from delta_studies.bench.bare_step import (
    BareRun,
    PingPong,
    children_cpu_s,
    controller_values,
    measure_pingpong,
    run_bare_step,
    running_descendants_cpu_s,
)
from delta_studies.bench.threads import ThreadSampler, breakdown_lines

FINISHED = re.compile(r"real-time factor ([0-9.]+)\); per step: ([0-9]+) us = (.*)$", re.MULTILINE)


PER_STEP = {"reference_window_steps": 1, "aux_decimation": 1}
VARIANTS: dict[str, tuple[dict[str, Any], dict[str, str], dict[str, int]]] = {
    # name: (ExecutionOptions fields, environment, parameters for every node that has them)
    "default": ({}, {}, {}),
    "per-step": ({}, {}, PER_STEP),
    "window-only": ({}, {}, {"aux_decimation": 1}),
    "noservices": ({"parameter_services": False}, {}, {}),
    "unpinned": ({"cpu_pinning": False}, {}, {}),
    "single": ({"executor": "single"}, {}, {}),
    "events": ({"executor": "events"}, {}, {}),
    "composed": ({"composed_controllers": True}, {}, {}),
    "separate": ({"composed_controllers": False}, {}, {}),
    "composed-events": ({"composed_controllers": True, "executor": "events"}, {}, {}),
    "separate-events": ({"composed_controllers": False, "executor": "events"}, {}, {}),
    "nofreeze": ({"gc_freeze": False}, {}, {}),
    "nobatch": ({"batch_scheduling": False}, {}, {}),
    "async": ({}, {"RMW_FASTRTPS_PUBLICATION_MODE": "ASYNCHRONOUS"}, {}),
}
NODE_KEYS = {  # which node declares which of the variant parameters
    PLANT: ("aux_decimation",),
    TRAJECTORY: ("reference_window_steps", "aux_decimation"),
    **{controller_fqn(j): ("aux_decimation",) for j in JOINTS},
}


def variant(
    name: str,
) -> tuple[ExecutionOptions, dict[str, str], dict[str, dict[str, int]], bool]:
    """(execution options, environment, node overrides, record) of a variant name such as
    ``per-step+rec``."""
    base, _, suffix = name.partition("+")
    if base not in VARIANTS or suffix not in ("", "rec"):
        raise KeyError(name)
    options, env, values = VARIANTS[base]
    overrides = {
        node: {k: values[k] for k in keys if k in values} for node, keys in NODE_KEYS.items()
    }
    return (
        ExecutionOptions(**options),
        env,
        {n: o for n, o in overrides.items() if o},
        suffix == "rec",
    )


@dataclass
class VariantRun:
    rtf: float  # real-time factor
    step_us: float  # wall time per step, as the plant measured it
    split: str  # the plant's split of it
    cpu_us: float  # CPU of all node processes per step, from connection to the end
    startup_s: float  # first process started to step 0
    breakdown: list[str]  # per process and thread, us per step


def floor_cpus(pinning: bool = True) -> tuple[int | None, int | None]:
    """The CPUs of (the plant, the first controller) as the graph pins them, for the floor."""
    plan = cpu_plan(pinning=pinning)
    plant, controller = plan.get("plant"), plan.get("joint1_controller")
    return (min(plant) if plant else None, min(controller) if controller else None)


def run_variant(scenario, name: str, workdir: Path) -> VariantRun:
    """One run of the graph in variant ``name``: its timing, CPU and where the CPU went."""
    options, extra_env, overrides, record = variant(name)
    env = dict(os.environ, **extra_env)
    cpu_before = children_cpu_s()
    at_start: list[float] = []
    marks: list[dict] = []

    with ThreadSampler() as sampler:

        def say(line: str) -> None:
            if "graph connected" in line and not at_start:
                at_start.append(running_descendants_cpu_s())
                marks.append(sampler.mark())

        result = run_graph(
            scenario,
            "ladrc",
            workdir,
            record=record,
            env=env,
            say=say,
            node_overrides=overrides,
            options=options,
            plant_overrides={"tf_rate_hz": 0.0},  # TF off: scripts/bench_live measures it
        )
        threads = sampler.since(marks[0]) if marks else {}
    used = children_cpu_s() - cpu_before - (at_start[0] if at_start else 0.0)
    cpu_us = used / scenario.steps * 1e6
    if result.returncode != 0:
        raise SystemExit(f"bench_graph: the {name} run failed: {result.failure}")
    log = (workdir / "logs" / "plant.log").read_text()
    match = FINISHED.search(log)
    if not match:
        raise SystemExit(f"bench_graph: no timing line in the plant log of the {name} run")
    split = f"{match.group(2)} us per step = {match.group(3)}"
    return VariantRun(
        rtf=float(match.group(1)),
        step_us=float(match.group(2)),
        split=split,
        cpu_us=cpu_us,
        startup_s=result.startup_s or math.nan,
        breakdown=breakdown_lines(threads, scenario.steps),
    )


def over_bare(step_us: float, cpu_us: float, bare: BareRun) -> str:
    """``step_over_bare=`` and ``cpu_over_bare=`` of a run's wall time and CPU per step [us]
    against the bare step's."""
    return f"step_over_bare={step_us / bare.step_us:.2f} cpu_over_bare={cpu_us / bare.cpu_us:.2f}"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line, with ``variants`` split into a list of known variant names."""
    parser = argparse.ArgumentParser(
        prog="scripts/bench_graph",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    parser.add_argument(
        "--variants",
        default="default,default+rec",
        help=f"comma-separated, the first is the reference: {', '.join(VARIANTS)} "
        "(each also with +rec)",
    )
    parser.add_argument(
        "--rounds",
        "--repeat",
        dest="rounds",
        type=int,
        default=3,
        help="rounds: the yardsticks and the variants in turn, this many times (paired)",
    )
    parser.add_argument(
        "--floor-count",
        type=int,
        default=3000,
        help="round trips per floor and ping-pong measurement",
    )
    args = parser.parse_args(argv)
    args.variants = args.variants.split(",")
    unknown = []
    for name in args.variants:
        try:
            variant(name)
        except KeyError:
            unknown.append(name)
    if unknown or args.rounds < 1:
        parser.error(f"unknown variant(s) {unknown} (known: {', '.join(VARIANTS)}) or --rounds < 1")
    return args


@dataclass
class Rounds:
    """What the rounds measured: per variant its runs and their (wall, CPU) ratios to the bare
    step of the same round, in round order; the yardsticks by round."""

    variants: list[str]
    runs: dict[str, list[VariantRun]] = field(init=False)
    against: dict[str, list[tuple[float, float]]] = field(init=False)
    floors: list[Floor] = field(default_factory=list)
    pingpongs: list[PingPong] = field(default_factory=list)
    bares: dict[bool, list[BareRun]] = field(default_factory=lambda: {False: [], True: []})

    def __post_init__(self) -> None:
        self.runs = {v: [] for v in self.variants}
        self.against = {v: [] for v in self.variants}

    def of(self, name: str, key: str) -> list[float]:
        """One figure (a field of ``VariantRun``) of a variant's runs, in round order."""
        return [getattr(run, key) for run in self.runs[name]]


def measure_yardsticks(floor_count: int, pinned: bool, rounds: Rounds) -> Floor:
    """The floor and the ping-pong of one round, printed; the floor."""
    floor = measure_floor("lockstep", floor_count, cpus=floor_cpus(pinned))
    rounds.floors.append(floor)
    print(f"{'floor':>16}: {floor.summary()}", flush=True)
    pingpong = measure_pingpong(floor_count, cpus=floor_cpus(pinned))
    rounds.pingpongs.append(pingpong)
    print(
        f"{'ping-pong':>16}: {pingpong.summary()}; floor_over_pingpong="
        f"{floor.rtt_median_us / pingpong.rtt_median_us:.2f}",
        flush=True,
    )
    return floor


def measure_bare_step(steps: int, record: bool, pinned: bool, controllers: dict) -> BareRun:
    """One bare step (with the recorder-like process if ``record``), checked and printed."""
    bare = run_bare_step(steps, record=record, pinning=pinned, controllers=controllers)
    if not (bare.answered_every_step and bare.consecutive):
        raise SystemExit(f"bench_graph: the bare step missed answers: {bare.summary()}")
    label = "bare+rec" if record else "bare"
    print(f"{label:>16}: {bare.summary()}", flush=True)
    print("\n".join(bare.breakdown), flush=True)
    return bare


def print_run(name: str, run: VariantRun, bare: BareRun, floor: Floor) -> None:
    """A variant's run against its bare step and the floor, and where its CPU went."""
    print(
        f"{name:>16}: real-time factor {run.rtf:.2f}; {run.split}; "
        f"{over_bare(run.step_us, run.cpu_us, bare)}; CPU of all "
        f"processes {run.cpu_us:.0f} us per step (after start-up); bring-up "
        f"{run.startup_s:.2f} s; {run.step_us / floor.rtt_median_us:.2f}x the "
        "floor's round trip",
        flush=True,
    )
    print(f"{'':>16}  where its CPU went (us per step, main threads first):")
    print("\n".join(run.breakdown), flush=True)


def run_round(
    round_: int,
    scenario,
    args: argparse.Namespace,
    rounds: Rounds,
    workdir: Path,
    controllers: dict,
) -> None:
    """One round: the yardsticks, then each variant right after its bare step (one bare step
    per round with the recorder-like process and one without, as the variants need them)."""
    pinned = variant(rounds.variants[0])[0].cpu_pinning  # the yardsticks pinned as the first
    floor = measure_yardsticks(args.floor_count, pinned, rounds)
    for name in rounds.variants:
        record = variant(name)[3]
        if len(rounds.bares[record]) <= round_:  # its bare step, right before it
            bare = measure_bare_step(scenario.steps, record, pinned, controllers)
            rounds.bares[record].append(bare)
        run = run_variant(scenario, name, workdir / f"{name}-{round_}")
        rounds.runs[name].append(run)
        bare = rounds.bares[record][-1]
        rounds.against[name].append((run.step_us / bare.step_us, run.cpu_us / bare.cpu_us))
        print_run(name, run, bare, floor)


def print_medians(rounds: Rounds, count: int) -> None:
    """The medians of the bare steps and of each variant, with the paired ratios."""
    first = rounds.variants[0]
    median = statistics.median
    print(f"medians of {count} round(s); ratios are paired (same round) to {first}:")
    for record in sorted({variant(v)[3] for v in rounds.variants}):  # the bare steps measured
        runs_ = rounds.bares[record]
        label = "bare+rec" if record else "bare"
        print(
            f"{label:>16}: {median(b.step_us for b in runs_):.0f} us per step, CPU "
            f"{median(b.cpu_us for b in runs_):.0f} us per step "
            f"({median(b.loop_cpu_us for b in runs_):.0f} in the loop)"
        )
    for name in rounds.variants:
        rtf, cpu = rounds.of(name, "rtf"), rounds.of(name, "cpu_us")
        rtf_ratio = median(a / b for a, b in zip(rtf, rounds.of(first, "rtf")))
        cpu_ratio = median(a / b for a, b in zip(cpu, rounds.of(first, "cpu_us")))
        print(
            f"{name:>16}: real-time factor {median(rtf):.2f} "
            f"(x{rtf_ratio:.2f}), CPU {median(cpu):.0f} us per step "
            f"(x{cpu_ratio:.2f}), bring-up {median(rounds.of(name, 'startup_s')):.2f} s; "
            f"step_over_bare={median(a for a, _ in rounds.against[name]):.2f} "
            f"cpu_over_bare={median(c for _, c in rounds.against[name]):.2f}"
            + (" (against the bare step with its recorder)" if variant(name)[3] else "")
        )


def print_summary(rounds: Rounds) -> None:
    """The last lines, ``KEY=VALUE``: the first variant against the yardsticks, medians of the
    rounds (the ratios paired by round)."""
    first = rounds.variants[0]
    median = statistics.median
    floors, pingpongs, bares = rounds.floors, rounds.pingpongs, rounds.bares
    step, cpu = rounds.of(first, "step_us"), rounds.of(first, "cpu_us")
    step_over_floor = median(s / f.rtt_median_us for s, f in zip(step, floors))
    cpu_over_floor = median(c / f.cpu_per_roundtrip_us for c, f in zip(cpu, floors))
    print(f"startup_s={median(rounds.of(first, 'startup_s')):.2f}")
    print(f"cpu_per_step_us={median(cpu):.0f}")
    print(f"lockstep_rtf={median(rounds.of(first, 'rtf')):.3f}")
    print(f"floor_rtt_median_us={median(f.rtt_median_us for f in floors):.0f}")
    print(f"floor_rtt_p99_us={median(f.rtt_p99_us for f in floors):.0f}")
    floor_cpu = median(f.cpu_per_roundtrip_us for f in floors)
    print(f"floor_cpu_per_roundtrip_us={floor_cpu:.0f}")
    print(f"cpu_over_floor={cpu_over_floor:.2f} (goal <= 2.5)")
    if "default" in rounds.runs and "default+rec" in rounds.runs:
        with_rec, without = rounds.of("default+rec", "step_us"), rounds.of("default", "step_us")
        ratio = median(a / b for a, b in zip(with_rec, without))
        print(f"recorder_ratio={ratio:.2f} (goal <= 1.2)")
    if bares[True] and bares[False]:
        ratio = median(a.step_us / b.step_us for a, b in zip(bares[True], bares[False]))
        print(f"bare_recorder_ratio={ratio:.2f}")
    print(f"step_over_floor={step_over_floor:.2f} (goal <= 1.5; {first})")
    print(f"pingpong_rtt_median_us={median(p.rtt_median_us for p in pingpongs):.0f}")
    over_pingpong = median(f.rtt_median_us / p.rtt_median_us for f, p in zip(floors, pingpongs))
    print(f"floor_over_pingpong={over_pingpong:.2f}")
    reference = bares[variant(first)[3]]
    print(f"bare_step_us={median(b.step_us for b in reference):.0f}")
    print(f"bare_cpu_per_step_us={median(b.cpu_us for b in reference):.0f}")
    print(f"step_over_bare={median(a for a, _ in rounds.against[first]):.2f} ({first})")
    print(f"cpu_over_bare={median(c for _, c in rounds.against[first]):.2f} ({first})")
    print("\n".join(variant_lines(rounds)))


def variant_lines(rounds: Rounds) -> list[str]:
    """Every variant's medians as ``KEY[NAME]=VALUE`` lines (``rtf``, ``step_over_bare``,
    ``cpu_over_bare``), as ``print_medians`` gives them."""
    median = statistics.median
    lines = []
    for name in rounds.variants:
        lines.append(f"rtf[{name}]={median(rounds.of(name, 'rtf')):.2f}")
        lines.append(f"step_over_bare[{name}]={median(a for a, _ in rounds.against[name]):.2f}")
        lines.append(f"cpu_over_bare[{name}]={median(c for _, c in rounds.against[name]):.2f}")
    return lines


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    scenario = load_scenario("figure8", duration_s=args.duration)
    rounds = Rounds(args.variants)
    controllers = controller_values()
    with tempfile.TemporaryDirectory(prefix="bench_graph_") as tmp:
        for round_ in range(args.rounds):
            run_round(round_, scenario, args, rounds, Path(tmp), controllers)
    print_medians(rounds, args.rounds)
    print_summary(rounds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
