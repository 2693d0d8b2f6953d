"""Benchmark of the lockstep node graph: real-time factor and where each step's time goes.

Runs figure8 with LADRC through the real graph (five processes, no recorder) once per variant
(lean: the project's spin loop with the plant and the controllers pinned to CPUs, the default,
parameter services served; lean-noservices: the same without parameter services, what serving
them costs; lean-unpinned; single: rclpy's SingleThreadedExecutor), in one invocation so the
variants see the same machine load (``--repeat N`` alternates them N times: paired runs), and
prints for each: the
real-time factor, the wall time per 1 ms step and its split as the plant sees it (waiting for the
three efforts after publishing the state - the DDS round trip through the controllers -, its own
integration, publishing the state, publishing the auxiliary topics), then the median per
variant. The last line is ``lockstep_rtf=VALUE`` for the default (lean) variant.
"""

import argparse
import os
import re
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


def run_variant(scenario, executor: str, workdir: Path) -> tuple[float, str]:
    env = dict(os.environ, **VARIANTS[executor])
    result = run_graph(scenario, "ladrc", workdir, record=False, env=env, say=lambda _: None)
    if result.returncode != 0:
        raise SystemExit(f"bench_graph: the {executor} run failed: {result.failure}")
    log = (workdir / "logs" / "plant.log").read_text()
    match = FINISHED.search(log)
    if not match:
        raise SystemExit(f"bench_graph: no timing line in the plant log of the {executor} run")
    return float(match.group(1)), f"{match.group(2)} us per step = {match.group(3)}"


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
    with tempfile.TemporaryDirectory(prefix="bench_graph_") as tmp:
        for round_ in range(args.repeat):
            for executor in variants:
                rtf, split = run_variant(scenario, executor, Path(tmp) / f"{executor}-{round_}")
                runs[executor].append(rtf)
                print(f"{executor:>15}: real-time factor {rtf:.2f}; {split}", flush=True)
    results = {v: statistics.median(r) for v, r in runs.items()}
    if args.repeat > 1:
        for v, r in runs.items():
            print(f"{v:>15}: median real-time factor {results[v]:.2f} of {len(r)} runs")
    if "lean" in results and "single" in results:
        print(f"lean / single real-time factor ratio: {results['lean'] / results['single']:.2f}")
    if "lean" in results and "lean-noservices" in results:
        pairs = [a / b for a, b in zip(runs["lean"], runs["lean-noservices"])]
        print(
            "parameter services on / off real-time factor: ratio of the medians "
            f"{results['lean'] / results['lean-noservices']:.2f}, median of the paired ratios "
            f"{statistics.median(pairs):.2f} (pairs: " + ", ".join(f"{p:.2f}" for p in pairs) + ")"
        )
    first = "lean" if "lean" in results else next(iter(results))
    print(f"lockstep_rtf={results[first]:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
