"""Benchmark of the lockstep node graph: real-time factor and where each step's time goes.

Runs figure8 with LADRC through the real graph (five processes, no recorder) once per variant
(lean: the project's spin loop with the plant and the controllers pinned to CPUs, the default,
parameter services served; lean-noservices: the same without parameter services, what serving
them costs; lean-unpinned; single: rclpy's SingleThreadedExecutor), in one invocation so the
variants see the same machine load (``--repeat N`` alternates them N times: paired runs), and
prints for each: the
real-time factor, the wall time per 1 ms step and its split as the plant sees it (waiting for the
three efforts after publishing the state - the DDS round trip through the controllers -, its own
integration, publishing the state, publishing the auxiliary topics) and the CPU time all five
processes used per step once connected (less sensitive to other load on the machine than the
wall clock), then the median per variant. The last line is ``lockstep_rtf=VALUE`` for the
default (lean) variant.
"""

import argparse
import os
import re
import resource
import statistics
import sys
import tempfile
from pathlib import Path

from delta_bringup.graph import run_graph
from delta_bringup.scenario import load_scenario

FINISHED = re.compile(r"real-time factor ([0-9.]+)\); per step: ([0-9]+) us = (.*)$")


VARIANTS = {
    "lean": {"DELTA_EXECUTOR": "lean"},
    "lean-noservices": {"DELTA_EXECUTOR": "lean", "DELTA_PARAMETER_SERVICES": "off"},
    "lean-unpinned": {"DELTA_EXECUTOR": "lean", "DELTA_CPU_PINNING": "off"},
    "single": {"DELTA_EXECUTOR": "single"},
    "events": {"DELTA_EXECUTOR": "events"},
}


def children_cpu_s() -> float:
    """User + system CPU time of every finished child process (and theirs) [s]."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def running_descendants_cpu_s(pid: int | None = None) -> float:
    """User + system CPU time so far of the running descendants of ``pid`` (this process) [s],
    from /proc (0 where it cannot be read)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    todo = [pid or os.getpid()]
    seen = set()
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
                if kid in seen:
                    continue
                seen.add(kid)
                todo.append(kid)
                try:
                    with open(f"/proc/{kid}/stat") as stream:
                        fields = stream.read().rsplit(")", 1)[1].split()
                    total += (int(fields[11]) + int(fields[12])) / tick
                except (OSError, IndexError, ValueError):
                    pass
    return total


def run_variant(scenario, executor: str, workdir: Path) -> tuple[float, str, float]:
    """(real-time factor, the plant's split, CPU time of all five processes per step [us],
    from the moment the graph connected to the end of the run, its stop included)."""
    env = dict(os.environ, **VARIANTS[executor])
    cpu_before = children_cpu_s()
    at_start: list[float] = []

    def say(line: str) -> None:
        if "graph connected" in line and not at_start:
            at_start.append(running_descendants_cpu_s())

    result = run_graph(scenario, "ladrc", workdir, record=False, env=env, say=say)
    used = children_cpu_s() - cpu_before - (at_start[0] if at_start else 0.0)
    cpu_us = used / scenario.steps * 1e6
    if result.returncode != 0:
        raise SystemExit(f"bench_graph: the {executor} run failed: {result.failure}")
    log = (workdir / "logs" / "plant.log").read_text()
    match = FINISHED.search(log)
    if not match:
        raise SystemExit(f"bench_graph: no timing line in the plant log of the {executor} run")
    return float(match.group(1)), f"{match.group(2)} us per step = {match.group(3)}", cpu_us


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    parser.add_argument(
        "--executors",
        default="lean,lean-noservices,lean-unpinned,single",
        help=f"comma-separated variants of {sorted(VARIANTS)}",
    )
    parser.add_argument(
        "--repeat", type=int, default=1, help="run the variants in turn this many times (paired)"
    )
    args = parser.parse_args()
    variants = args.executors.split(",")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown or args.repeat < 1:
        parser.error(f"unknown variant(s) {unknown} (known: {sorted(VARIANTS)}) or --repeat < 1")
    scenario = load_scenario("figure8", duration_s=args.duration)
    runs: dict[str, list[float]] = {v: [] for v in variants}
    cpu: dict[str, list[float]] = {v: [] for v in variants}
    with tempfile.TemporaryDirectory(prefix="bench_graph_") as tmp:
        for round_ in range(args.repeat):
            for executor in variants:
                rtf, split, cpu_us = run_variant(
                    scenario, executor, Path(tmp) / f"{executor}-{round_}"
                )
                runs[executor].append(rtf)
                cpu[executor].append(cpu_us)
                print(
                    f"{executor:>15}: real-time factor {rtf:.2f}; {split}; CPU of all "
                    f"processes {cpu_us:.0f} us per step (after start-up)",
                    flush=True,
                )
    results = {v: statistics.median(r) for v, r in runs.items()}
    if args.repeat > 1:
        for v, r in runs.items():
            print(
                f"{v:>15}: median real-time factor {results[v]:.2f} of {len(r)} runs, median "
                f"CPU {statistics.median(cpu[v]):.0f} us per step"
            )
    if "lean" in results and "single" in results:
        print(f"lean / single real-time factor ratio: {results['lean'] / results['single']:.2f}")
    if "lean" in results and "lean-noservices" in results:
        pairs = [a / b for a, b in zip(runs["lean"], runs["lean-noservices"])]
        print(
            "parameter services on / off real-time factor: ratio of the medians "
            f"{results['lean'] / results['lean-noservices']:.2f}, median of the paired ratios "
            f"{statistics.median(pairs):.2f} (pairs: " + ", ".join(f"{p:.2f}" for p in pairs) + ")"
        )
        cpu_pairs = [a / b for a, b in zip(cpu["lean"], cpu["lean-noservices"])]
        print(
            "parameter services on / off CPU per step: median of the paired ratios "
            f"{statistics.median(cpu_pairs):.3f} (pairs: "
            + ", ".join(f"{p:.3f}" for p in cpu_pairs)
            + ")"
        )
    first = "lean" if "lean" in results else next(iter(results))
    print(f"lockstep_rtf={results[first]:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
