"""Command line of scripts/bringup (see delta_bringup.graph.run_graph for what it does).

The controller: ours (``--controller ladrc|pid``), a user's command started once per joint
(``--controller-command 'python3 my.py --joint {joint}'``, or once for all with ``{joints}``),
or nodes the user starts by hand (``--controller external``); docs/controller_interface.md is
what such a controller must do. A recorded run that ends well is analysed from its bag and its
results table printed, labelled with the controller.
"""

import argparse
import sys
from pathlib import Path

from delta_bringup.controllers import ControllerSpec
from delta_bringup.errors import USER_ERRORS
from delta_bringup.graph import default_run_dir, run_graph
from delta_bringup.scenario import load_scenario
from delta_ros import execution


def results_table(bag_dir: Path, out: Path) -> str:
    """The analysis of one bag (delta_analysis: metrics, report.md, metrics.json in ``out``)."""
    from delta_analysis.report import analyze_runs, format_table
    from delta_analysis.runs import load_bag_run

    result = analyze_runs([load_bag_run(bag_dir)], out, figures=False, title=f"Run {bag_dir}")
    return (
        format_table(result) + f"\n[bringup] analysis: {result['report']}, {result['json']}; "
        f"figures: ros2 run delta_analysis analyze {bag_dir}"
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/bringup", description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("--scenario", required=True, type=Path, help="config/scenarios/NAME.yaml")
    parser.add_argument(
        "--controller",
        metavar="ladrc|pid|external|NAME=CMD",
        help="override the scenario's: ours, 'external' (you start /jointN/controller), or a "
        "labelled command",
    )
    parser.add_argument(
        "--controller-command",
        metavar="CMD",
        help="your controller's command, with {joint} (once per joint) or {joints} (once)",
    )
    parser.add_argument(
        "--controller-label",
        metavar="NAME",
        help="label of the runs of --controller-command, or of --controller external",
    )
    parser.add_argument("--mode", choices=("lockstep", "realtime"), help="override the scenario's")
    parser.add_argument("--duration", type=float, help="simulated seconds (override)")
    parser.add_argument("--no-record", action="store_true", help="do not record a bag")
    parser.add_argument(
        "--live",
        action="store_true",
        help="serve the running graph to Foxglove at ws://127.0.0.1:8765 (docs/visualization.md)",
    )
    parser.add_argument("--run-dir", type=Path, help="default: OUTPUT_DIR/NAME-CONTROLLER-TIME")
    execution.add_arguments(parser)
    args = parser.parse_args(argv)
    if args.controller and args.controller_command:
        parser.error("--controller and --controller-command: give one of them")
    if args.controller_label and not (args.controller_command or args.controller == "external"):
        parser.error("--controller-label belongs to --controller-command or --controller external")
    try:
        spec = (
            ControllerSpec.parse(args.controller_command, label=args.controller_label)
            if args.controller_command
            else ControllerSpec.parse(args.controller, label=args.controller_label)
            if args.controller
            else None
        )
        scenario = load_scenario(
            args.scenario,
            controller=spec.label if spec is not None and spec.kind == "ours" else None,
            mode=args.mode,
            duration_s=args.duration,
        )
    except USER_ERRORS as error:
        print(f"[bringup] refused: {error}", file=sys.stderr)
        return 2
    record = False if args.no_record else None
    run_dir = args.run_dir or default_run_dir(scenario, spec)
    try:
        options = execution.from_arguments(args, scenario.execution)
        result = run_graph(scenario, spec, run_dir, record=record, options=options, live=args.live)
    except USER_ERRORS as error:
        print(f"[bringup] refused: {error}", file=sys.stderr)
        return 2
    if result.returncode == 0 or result.completed:
        # a run that completed is shown even when a node then had to be stopped by force
        print(
            f"[bringup] {'done' if result.returncode == 0 else 'run completed'} in "
            f"{result.wall_s:.1f} s wall; run directory {result.run_dir}"
            + (f"; bag {result.bag_dir}" if result.bag_dir else "")
        )
        if result.bag_dir is not None:
            try:
                print(results_table(result.bag_dir, result.run_dir / "analysis"))
            except USER_ERRORS as error:
                print(f"[bringup] analysis refused: {error}", file=sys.stderr)
                return 1
    return result.returncode


if __name__ == "__main__":
    sys.exit(main())
