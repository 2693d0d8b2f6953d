"""Command line of scripts/bringup (see delta_bringup.graph.run_graph for what it does); a run
that recorded ends with its results table (delta_analysis.report, from the bag)."""

import argparse
import sys
from pathlib import Path

from delta_bringup.errors import USER_ERRORS
from delta_bringup.graph import default_run_dir, run_graph
from delta_bringup.scenario import load_scenario


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="scripts/bringup", description=__doc__)
    parser.add_argument("--scenario", required=True, type=Path, help="config/scenarios/NAME.yaml")
    parser.add_argument("--controller", choices=("ladrc", "pid"), help="override the scenario's")
    parser.add_argument("--mode", choices=("lockstep", "realtime"), help="override the scenario's")
    parser.add_argument("--duration", type=float, help="simulated seconds (override)")
    parser.add_argument("--no-record", action="store_true", help="do not record a bag")
    parser.add_argument("--run-dir", type=Path, help="default: OUTPUT_DIR/NAME-CONTROLLER-TIME")
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(
            args.scenario, controller=args.controller, mode=args.mode, duration_s=args.duration
        )
    except USER_ERRORS as error:
        print(f"[bringup] refused: {error}", file=sys.stderr)
        return 2
    record = False if args.no_record else None
    run_dir = args.run_dir or default_run_dir(scenario, args.controller)
    try:
        result = run_graph(scenario, args.controller, run_dir, record=record)
    except USER_ERRORS as error:
        print(f"[bringup] refused: {error}", file=sys.stderr)
        return 2
    if result.returncode == 0:
        print(
            f"[bringup] done in {result.wall_s:.1f} s wall; run directory {result.run_dir}"
            + (f"; bag {result.bag_dir}" if result.bag_dir else "")
        )
        if result.bag_dir:
            _print_results(result.bag_dir, Path(result.run_dir) / "analysis")
    return result.returncode


def _print_results(bag_dir: Path, out: Path) -> None:
    """The recorded run's results table, from its bag (figures: ``analyze BAG``)."""
    from delta_analysis.report import analyze_runs, format_table
    from delta_analysis.runs import load_bag_run

    try:
        analysis = analyze_runs([load_bag_run(bag_dir)], out, figures=False)
    except USER_ERRORS as error:
        print(f"[bringup] the bag could not be analysed: {error}", file=sys.stderr)
        return
    print(format_table(analysis))
    print(
        f"[bringup] numbers: {analysis['json']}; figures: ros2 run delta_analysis analyze {bag_dir}"
    )


if __name__ == "__main__":
    sys.exit(main())
