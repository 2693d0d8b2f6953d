"""scripts/demo: PID versus LADRC on the paper's disturbed figure-8 helix, through the node graph.

For each controller: a lockstep bring-up of config/scenarios/figure8_triangle.yaml (plant,
trajectory, three controllers and the recorder, each its own process), recorded to a rosbag2
MCAP bag; then both bags are analysed together: a comparison table on the terminal, metrics.json,
report.md and the paper's figures in the output directory.
"""

import argparse
import sys
import time
from pathlib import Path

from delta_analysis.cli import verdict_lines
from delta_analysis.report import analyze_runs, format_table
from delta_analysis.runs import load_bag_run
from delta_bringup.errors import USER_ERRORS
from delta_bringup.graph import run_graph
from delta_bringup.scenario import load_scenario


def analyse_bags(bags: dict, out: Path, *, figures: bool = True) -> dict:
    """Both bags (``{"ladrc": BAG, "pid": BAG}``) analysed together into ``out``: each run's
    verdict lines first (the plant's verdict, an early end, ...), then the analysis
    (:func:`delta_analysis.report.analyze_runs`, PID the baseline); a run shorter than the
    metrics window is analysed over the whole run, and the line says so."""
    runs = [load_bag_run(bags["ladrc"], label="LADRC"), load_bag_run(bags["pid"], label="PID")]
    for run in runs:
        for line in verdict_lines(run):
            print(f"[demo] {run.label}: {line}")
    analysis = analyze_runs(
        runs,
        out,
        baseline="PID",
        figures=figures,
        title="Demo: figure-8 helix with a triangular-wave disturbance",
    )
    for label in analysis["order"]:
        shortened = analysis["runs"][label]["run"]["window_shortened"]
        if shortened:
            print(f"[demo] {label}: metrics window shortened: {shortened}")
    return analysis


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/demo",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--duration", type=float, help="simulated seconds (default: scenario's)")
    parser.add_argument("--out", type=Path, help="default: runs/demo-TIME")
    args = parser.parse_args(argv)
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        print(f"[demo] refused: --out {args.out} is a file, not a directory", file=sys.stderr)
        return 2
    try:
        scenario = load_scenario("figure8_triangle", duration_s=args.duration)
    except USER_ERRORS as error:
        print(f"[demo] refused: {error}", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / f"demo-{time.strftime('%Y%m%dT%H%M%S')}"
    started = time.monotonic()
    bags = {}
    for controller in ("ladrc", "pid"):
        result = run_graph(scenario, controller, out / controller, record=True)
        if result.returncode != 0:
            print(f"[demo] the {controller} run failed: {result.failure}", file=sys.stderr)
            return 1
        bags[controller] = result.bag_dir
        print(
            f"[demo] {controller}: {scenario.duration_s:g} s simulated in {result.wall_s:.1f} s "
            f"wall; bag {result.bag_dir}",
            flush=True,
        )
    print("[demo] analysing the bags", flush=True)
    try:
        analysis = analyse_bags(bags, out / "analysis")
    except (*USER_ERRORS, OSError) as error:
        print(f"[demo] analysis refused: {error}", file=sys.stderr)
        return 1
    print(format_table(analysis))
    print(f"[demo] report: {analysis['report']}")
    print(f"[demo] numbers: {analysis['json']}")
    for name, filename in analysis["figures"].items():
        print(f"[demo] figure {name}: {out / 'analysis' / filename}")
    print(f"[demo] done in {time.monotonic() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
