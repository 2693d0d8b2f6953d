"""Offline comparison of the joint controllers on one scenario (the library of scripts/simulate).

For each controller c (PID and LADRC by default) the scenario's offline closed loop is run from
exactly the node graph's parameters (``delta_bringup.compose.run_offline``: same plant,
reference and b0), then the tracking metrics of ``delta_analysis.metrics`` are taken over the
samples with t_k >= settle_s:

    joint error e_q = q_ref - q (mrad), Cartesian error |FK(q_ref) - FK(q)| (mm): RMS and max;
    torque: RMS and peak of the commanded torque u_k (N m), saturation time (s) = time with
    some |u_k,i| at the limit, the smaller of the controller's and the actuator's;
    ratio = cartesian_rms_mm(LADRC) / cartesian_rms_mm(PID).

The settling window defaults to the trajectory's entry time T_e (the blend from rest onto the
trajectory), so the numbers describe tracking of the trajectory itself.

    python scripts/delta_simulate.py --scenario config/scenarios/NAME.yaml [--json FILE]
        [--controllers ladrc,pid] [--settle S]          (scripts/simulate wraps this)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from delta_analysis.metrics import RunSeries, tracking_metrics
from delta_analysis.report import TABLE_ROWS
from delta_bringup.compose import PLANT, TRAJECTORY, controller_fqn, node_parameters, run_offline
from delta_bringup.errors import USER_ERRORS, ConfigError
from delta_bringup.scenario import CONTROLLERS, Scenario, load_scenario
from delta_sim.closed_loop import ClosedLoopResult
from delta_sim.kinematics import DeltaKinematics
from delta_sim.plant_setup import JOINTS, build_plant
from delta_trajectory.reference_setup import build_reference

_LABELS = {"ladrc": "LADRC", "pid": "PID"}


@dataclass(frozen=True)
class ControllerRun:
    """One controller's offline run of a scenario and its metrics."""

    controller: str  # ladrc | pid
    parameters: dict[str, dict[str, Any]]  # node parameters it was built from
    result: ClosedLoopResult
    metrics: dict[str, Any]  # tracking_metrics(...) after settle_s
    torque_limit_nm: float  # limit used for the saturation time [N m]


@dataclass(frozen=True)
class OfflineComparison:
    """Several controllers on one scenario, metrics over t >= settle_s."""

    scenario: Scenario
    settle_s: float  # s; start of the metrics window
    settle_source: str  # how settle_s was chosen (for the table header)
    runs: dict[str, ControllerRun]

    def ratio(self, key: str = "cartesian_rms_mm", num: str = "ladrc", den: str = "pid") -> float:
        """metrics[key] of ``num`` over that of ``den`` (NaN if either run is missing)."""
        if num not in self.runs or den not in self.runs:
            return math.nan
        a, b = self.runs[num].metrics[key], self.runs[den].metrics[key]
        return a / b if b else math.inf

    def to_json(self) -> dict[str, Any]:
        """``{"ladrc": {...}, "pid": {...}, "scenario": name, "settle_s": S, ...}``."""
        out: dict[str, Any] = {
            c: _jsonable(run.metrics) | {"faults": len(run.result.faults)}
            for c, run in self.runs.items()
        }
        out.update(
            scenario=self.scenario.name,
            trajectory=self.scenario.trajectory,
            duration_s=self.scenario.duration_s,
            control_period_s=self.scenario.control_period_s,
            disturbance=self.scenario.disturbance,
            model_error={
                "payload_scale": self.scenario.model_error.payload_scale,
                "b0_scale": self.scenario.model_error.b0_scale,
            },
            settle_s=self.settle_s,
            settle_source=self.settle_source,
            parameter_changes=[
                {"time_s": c.time_s, "node": c.node, "parameter": c.parameter, "value": c.value}
                for c in self.scenario.parameter_changes
            ],
        )
        if "ladrc" in self.runs and "pid" in self.runs:
            out["ratio_ladrc_over_pid"] = {
                key: _json_number(self.ratio(key))
                for key in (
                    "cartesian_rms_mm",
                    "cartesian_max_mm",
                    "joint_rms_mrad",
                    "torque_rms_nm",
                )
            }
        return out

    def format_table(self) -> str:
        """The side-by-side table scripts/simulate prints."""
        sc = self.scenario
        names = list(self.runs)
        dist = sc.disturbance
        dist_text = dist.get("type", "none")
        if dist_text != "none":
            dist_text += " " + ", ".join(f"{k}={v}" for k, v in dist.items() if k != "type")
        lines = [
            f"scenario {sc.name}: trajectory {sc.trajectory}, {sc.duration_s:g} s at "
            f"h = {1e3 * sc.control_period_s:g} ms, disturbance {dist_text}, "
            f"payload {sc.payload_kg:g} kg x{sc.model_error.payload_scale:g}, "
            f"b0 x{sc.model_error.b0_scale:g}",
            f"metrics over t >= {self.settle_s:g} s ({self.settle_source})",
            *(
                f"  {_LABELS.get(n, n)}: {describe_controller(self.runs[n].parameters, n)}"
                for n in names
            ),
            *(
                f"  at t = {c.time_s:g} s: {c.node} {c.parameter} = {c.value}"
                for c in sc.parameter_changes
            ),
            "",
            f"{'':28s}" + "".join(f"{_LABELS.get(n, n):>12s}" for n in names),
        ]
        for key, label in TABLE_ROWS:
            lines.append(
                f"{label:28s}" + "".join(f"{_fmt(self.runs[n].metrics[key]):>12s}" for n in names)
            )
        if "ladrc" in self.runs and "pid" in self.runs:
            lines.append(f"{'LADRC / PID Cartesian RMS':28s}{_fmt(self.ratio()):>12s}")
        for n in names:
            faults = self.runs[n].result.faults
            if faults:
                lines.append(f"{_LABELS.get(n, n)}: {len(faults)} fault(s), first: {faults[0]}")
        return "\n".join(lines)


def describe_controller(parameters: dict[str, dict[str, Any]], controller: str) -> str:
    """One line: the design of the controllers in ``parameters`` (joint 1's block)."""
    blocks = [parameters[controller_fqn(j)] for j in JOINTS]
    b = blocks[0]
    b0 = [blk["b0"] for blk in blocks]
    b0_text = f"b0 {min(b0):.4g}" + (
        f"-{max(b0):.4g}" if max(b0) - min(b0) > 1e-9 * max(b0) else ""
    )

    def on(key: str) -> str:
        return "on" if b.get(key, False) else "off"

    if controller == "ladrc":
        return (
            f"w_c {b['controller_bandwidth_rad_s']:g} rad/s, w_o "
            f"{b['observer_bandwidth_rad_s']:g} rad/s, {b0_text} rad/s^2 per N m, "
            f"{b['gains']} gains, acceleration feedforward {on('acceleration_feedforward')}"
        )
    tuning = (
        f"matched at w_c {b['controller_bandwidth_rad_s']:g} rad/s on J_n = 1/b0 ({b0_text})"
        if b["pid_tuning"] == "matched"
        else "manual gains"
    )
    return (
        f"{tuning}, velocity feedforward {on('pid_velocity_feedforward')}, "
        f"acceleration feedforward {on('pid_acceleration_feedforward')}"
    )


def _fmt(value: float) -> str:
    if not math.isfinite(value):
        return str(value)
    return f"{value:.4g}" if abs(value) < 1e5 else f"{value:.3e}"


def _json_number(value: float) -> float | str:
    return value if math.isfinite(value) else str(value)  # JSON has no inf/nan


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, float):
        return _json_number(value)
    return value


def entry_time_s(parameters: dict[str, dict[str, Any]]) -> float:
    """The reference's entry time T_e [s] (blend from rest) for these node parameters."""
    return float(build_reference(parameters[TRAJECTORY], check=False).reference.entry_time_s)


def run_controller(
    scenario: Scenario,
    controller: str,
    parameters: dict[str, dict[str, Any]] | None = None,
    settle_s: float | None = None,
) -> ControllerRun:
    """Run ``controller`` on ``scenario`` offline and take its metrics after ``settle_s``.

    Parameters
    ----------
    scenario : Scenario
    controller : str
        'ladrc' or 'pid'.
    parameters : dict, optional
        Node parameters (``delta_bringup.compose.node_parameters``), e.g. edited for a model-error
        study; default: the scenario's, with the feasibility check.
    settle_s : float, optional
        Start of the metrics window [s]; default the trajectory's entry time.
    """
    if controller not in CONTROLLERS:
        raise ConfigError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    parameters = parameters or node_parameters(scenario, controller)
    result = run_offline(scenario, controller, parameters)
    robot = build_plant(parameters[PLANT]).robot
    limit = min(
        [robot.torque_limit_nm]
        + [float(parameters[controller_fqn(j)]["torque_limit_nm"]) for j in JOINTS]
    )
    settle = entry_time_s(parameters) if settle_s is None else float(settle_s)
    metrics = tracking_metrics(
        RunSeries(result.t, result.q, result.q_ref, result.command),
        DeltaKinematics(robot),
        limit,
        settle,
    )
    return ControllerRun(controller, parameters, result, metrics, limit)


def compare(
    scenario: Scenario, controllers: Sequence[str] = ("ladrc", "pid"), settle_s: float | None = None
) -> OfflineComparison:
    """Run each controller on ``scenario`` (same plant, reference, sensor, b0) and compare.

    The feasibility check of the reference runs once (it does not depend on the controller).
    """
    if not controllers:
        raise ConfigError("controllers: give at least one of ladrc, pid")
    runs: dict[str, ControllerRun] = {}
    settle = settle_s
    for i, controller in enumerate(controllers):
        parameters = node_parameters(scenario, controller, check_feasibility=(i == 0))
        if settle is None:
            settle = entry_time_s(parameters)
        runs[controller] = run_controller(scenario, controller, parameters, settle)
    source = "given" if settle_s is not None else "the trajectory's entry time, the blend from rest"
    return OfflineComparison(scenario, float(settle), source, runs)


def _controllers(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in CONTROLLERS]
    if bad:  # offline, ours only: a user's command runs through the graph (scripts/bringup)
        raise argparse.ArgumentTypeError(
            f"unknown controller {bad[0]!r}; choose one of: {', '.join(CONTROLLERS)}"
        )
    if not names or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(
            f"expected a comma-separated list of distinct {list(CONTROLLERS)}, got {text!r}"
        )
    return names


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/simulate",
        description="Run a scenario offline (no ROS) for PID and LADRC and compare them.",
    )
    parser.add_argument("--scenario", required=True, type=Path, help="config/scenarios/NAME.yaml")
    parser.add_argument(
        "--json",
        type=Path,
        metavar="FILE",
        help="also write the numbers here (its directory must exist)",
    )
    parser.add_argument(
        "--controllers",
        type=_controllers,
        default=("ladrc", "pid"),
        help="comma-separated, default ladrc,pid",
    )
    parser.add_argument(
        "--settle",
        type=float,
        metavar="S",
        help="start of the metrics window [s] (default: the entry time)",
    )
    args = parser.parse_args(argv)
    if args.settle is not None and not (math.isfinite(args.settle) and args.settle >= 0.0):
        parser.error(f"--settle must be a time >= 0 s, got {args.settle}")
    if args.json is not None and not args.json.parent.is_dir():
        # refused before the runs, not created: a mistyped directory would hide the numbers
        print(
            f"[simulate] refused: --json {args.json}: no directory {args.json.parent}",
            file=sys.stderr,
        )
        return 2
    try:
        scenario = load_scenario(args.scenario)
        if args.settle is not None and args.settle >= scenario.duration_s:
            raise ConfigError(
                f"--settle {args.settle:g} s leaves no samples: the scenario "
                f"runs {scenario.duration_s:g} s"
            )
        comparison = compare(scenario, args.controllers, args.settle)
    except USER_ERRORS as error:
        print(f"[simulate] refused: {error}", file=sys.stderr)
        return 2
    print(comparison.format_table())
    if args.json is not None:
        args.json.write_text(json.dumps(comparison.to_json(), indent=2) + "\n")
        print(f"[simulate] wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
