"""``ros2 run delta_analysis analyze BAG [BAG ...]``: the paper's numbers and figures from bags.

    analyze BAG [BAG ...] [--json FILE] [--out DIR] [--settle S] [--labels L [L ...]]
            [--baseline LABEL] [--torque-limit NM] [--b0 B [B B]] [--params DIR]
            [--robot-config FILE] [--payload-kg KG] [--no-figures] [--salvage]

Each bag is read onto its state grid (:mod:`delta_analysis.runs`), with the robot, torque
limit, b0 and entry time from the parameter files the bring-up wrote beside it (or the
options, or defaults the output names); the runs are analysed and compared
(:mod:`delta_analysis.report`). Prints the table, writes DIR/metrics.json, DIR/report.md
and DIR/*.png, and FILE when --json is given. Exit code 0, or 2 with a one-line message when a
bag or an option is refused.

Every bag is verified before it is analysed (chunk CRCs, record lengths, message counts against
metadata.yaml: :func:`delta_bag.open_bag`). A damaged or short bag is refused (exit 2) with one
line naming what is wrong: the chunk (number, byte offset), its log-time range and its message
count, or the counts metadata.yaml promised and the files hold. ``--salvage`` reads every intact
chunk instead, prints exactly what was skipped, and the run is marked INCOMPLETE in the table,
metrics.json (``run.incomplete``, ``run.skipped``, ``run.integrity``) and report.md.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from delta_analysis.errors import AnalysisError
from delta_analysis.report import analyze_runs, format_table
from delta_analysis.runs import Run, load_bag_run
from delta_bag.errors import BagError
from delta_sim.errors import DeltaSimError


def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ros2 run delta_analysis analyze",
        description="Tracking, effort, disturbance-estimate and loop-timing "
        "analysis of recorded runs (rosbag2 MCAP bags), with figures and a comparison.",
    )
    parser.add_argument(
        "bags",
        nargs="+",
        type=Path,
        metavar="BAG",
        help="bag directory (or .mcap file); several are compared",
    )
    parser.add_argument("--json", type=Path, metavar="FILE", help="also write the numbers here")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("analysis"),
        metavar="DIR",
        help="output directory for report.md, metrics.json, figures (default: ./analysis)",
    )
    parser.add_argument(
        "--settle",
        type=_non_negative,
        metavar="S",
        help="start of the metrics window [s] (default: the trajectory's "
        "entry time from the run's parameters, else 1.0 s)",
    )
    parser.add_argument("--labels", nargs="+", metavar="L", help="one name per bag")
    parser.add_argument(
        "--baseline", metavar="LABEL", help="run the others are divided by (default: the first)"
    )
    parser.add_argument(
        "--torque-limit",
        type=_positive,
        metavar="NM",
        help="torque limit for the saturation time [N m] (default: from the parameters, else 300)",
    )
    parser.add_argument(
        "--b0",
        type=_positive,
        nargs="+",
        metavar="B",
        help="observer b0 [rad/s^2 per N m], one value or three (default: "
        "from the controller parameters)",
    )
    parser.add_argument(
        "--params",
        type=Path,
        metavar="DIR",
        help="node parameter files (default: BAG/../params or BAG/params)",
    )
    parser.add_argument(
        "--robot-config",
        type=Path,
        metavar="FILE",
        help="robot parameter file, when the bag has no parameters beside it",
    )
    parser.add_argument(
        "--payload-kg",
        type=_non_negative,
        metavar="KG",
        help="payload of the true robot [kg] (overrides the parameters)",
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument(
        "--salvage",
        action="store_true",
        help="analyse a damaged or short bag from its intact chunks (the run is marked "
        "incomplete, with what was skipped) instead of refusing it",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``analyze``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.labels is not None and len(args.labels) != len(args.bags):
        parser.error(f"--labels: {len(args.labels)} label(s) for {len(args.bags)} bag(s)")
    if args.b0 is not None and len(args.b0) not in (1, 3):
        parser.error(f"--b0: give one value or three, got {len(args.b0)}")
    overrides = {}
    if args.torque_limit is not None:
        overrides["torque_limit_nm"] = args.torque_limit
    if args.b0 is not None:
        overrides["b0"] = args.b0
    if args.robot_config is not None:
        overrides["robot_config"] = args.robot_config
    if args.payload_kg is not None:
        overrides["payload_kg"] = args.payload_kg
    if args.out.exists() and not args.out.is_dir():
        print(f"[analyze] refused: --out {args.out} is a file, not a directory", file=sys.stderr)
        return 2
    labels = args.labels or [None] * len(args.bags)
    try:
        runs = [
            load_bag_run(bag, label, args.params, salvage=args.salvage, **overrides)
            for bag, label in zip(args.bags, labels)
        ]
        for bag, run in zip(args.bags, runs):
            for line in verdict_lines(run):
                print(f"[analyze] {bag}: {line}")
        result = analyze_runs(
            runs,
            args.out,
            args.settle,
            baseline=args.baseline,
            figures=not args.no_figures,
            title="Analysis of " + ", ".join(str(b) for b in args.bags),
        )
        for bag, label in zip(args.bags, result["order"]):
            shortened = result["runs"][label]["run"]["window_shortened"]
            if shortened:
                print(f"[analyze] {bag}: metrics window shortened: {shortened}")
    except (AnalysisError, BagError, DeltaSimError, ValueError, KeyError, OSError) as error:
        print(f"[analyze] refused: {error}", file=sys.stderr)
        return 2
    print(format_table(result))
    print(
        f"[analyze] wrote {result['report']}, {result['json']}"
        + (f" and {len(result['figures'])} figure(s) in {args.out}" if result["figures"] else "")
    )
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
        print(f"[analyze] wrote {args.json}")
    return 0


def verdict_lines(run: Run) -> list[str]:
    """What a run's bag says besides its numbers, the plant's verdict first: the verdict, a
    salvaged bag, an early end, missing, non-finite and foreign messages, integrity warnings,
    parameter changes with who asked for them."""
    lines = []
    if run.verdict:
        lines.append(f"the plant's verdict: {run.verdict}")
    elif run.foreign_run_end:
        lines.append(
            "the plant's verdict: no verdict recorded (the bag's /plant/run_end is another "
            "plant's: see FOREIGN messages)"
        )
    if run.integrity is not None and run.integrity.get("incomplete"):
        lines.append(f"INCOMPLETE, salvaged: {run.integrity['summary']}")
        lines += [f"skipped {region['description']}" for region in run.integrity["skipped"]]
    if run.ended_early:
        lines.append(f"INCOMPLETE run: {run.ended_early}")
    if run.missing:
        lines.append(f"INCOMPLETE recording: {run.missing}")
    if run.invalid:
        lines.append(f"INVALID run: {run.invalid}")
    if run.non_finite:
        lines.append(f"NON-FINITE commands: {run.non_finite}")
    if run.foreign:
        lines.append(f"FOREIGN messages: {run.foreign}")
    for warning in (run.integrity or {}).get("warnings", []):
        lines.append(f"integrity warning (no message lost): {warning}")
    for change in run.parameter_changes:
        source = change.source_text()
        lines.append(
            f"parameter change at t = {change.t_s:.3f} s (in effect from step {change.step}): "
            f"{change.describe()}" + (f", {source}" if source else "")
        )
    return lines


if __name__ == "__main__":
    sys.exit(main())
