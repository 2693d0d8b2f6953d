"""Command line of scripts/bringup (see delta_graph.run_graph for what it does)."""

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
    parser.add_argument(
        "--live",
        action="store_true",
        help="serve the running graph to Foxglove at ws://127.0.0.1:8765 (docs/visualization.md)",
    )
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
        result = run_graph(scenario, args.controller, run_dir, record=record, live=args.live)
    except USER_ERRORS as error:
        print(f"[bringup] refused: {error}", file=sys.stderr)
        return 2
    if result.returncode == 0:
        print(
            f"[bringup] done in {result.wall_s:.1f} s wall; run directory {result.run_dir}"
            + (f"; bag {result.bag_dir}" if result.bag_dir else "")
        )
    return result.returncode


if __name__ == "__main__":
    sys.exit(main())
