"""Tracking and stability against network delay: the realtime graph across an emulated link, set
against the offline model of an n-sample command delay and the tuning tool's delay margin.

    scripts/studies delay [--delays-ms 0 0.5 1 1.5 2] [--jitter-ms 0] [--duration 3]
                          [--controllers ladrc pid] [--out runs/delay]

For each controller and one-way delay d: one realtime run of ``figure8_remote_realtime`` (the
controllers on a second emulated host, delta_bringup.netns) with that delay, recorded; from its
bag the joint and Cartesian tracking error over t >= 1 s (q_ref(t_k) - q(t_k) at the recorded
states, the sensor being perfect), from the plant's timing report the command age and the
deadline-miss rate. The command answering state k acts from period k + n with

    n = ceil(command age / h)          (the realtime plant's hold: period starts, h = 1 ms)

so the run's effective delay is n50 = ceil(p50 age / h) samples. The offline model is the lockstep
loop with ``command_delay_steps`` = n (0 N m over the first n periods, as the realtime plant),
for n = 0 .. margin + 3; its verdict is delta_studies.cases.divergence_verdict. The tuning
tool's delay margin (delta_ladrc.tuning.nominal_delay_margin: the sampled loop on the nominal
plant k0/s^2, k0 = 1/M_ii at the start pose, joint 1) is marked. The model applies where the
delay is nearly constant (no jitter, a plant that keeps its schedule); a run's n varies from
period to period with the machine's load, which the model at n50 does not have.

Writes summary.json, summary.md and delay.png into --out. Needs root (network namespaces).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from delta_analysis.runs import own_run_end
from delta_analysis.study_figures import plot_delay
from delta_bag.reader import read_bag
from delta_bringup.compose import TRAJECTORY, controller_fqn, node_parameters, run_offline
from delta_bringup.controllers import ControllerSpec, parse_controller_list
from delta_bringup.errors import USER_ERRORS
from delta_bringup.graph import run_graph
from delta_bringup.netns import NetworkConfig
from delta_bringup.scenario import load_scenario, scenario_path
from delta_ladrc.factory import build_controller
from delta_ladrc.tuning import nominal_delay_margin
from delta_protocol.names import RUN_END_TOPIC, STATE_TOPIC
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import load_robot_params
from delta_studies.cases import divergence_verdict
from delta_trajectory.reference_setup import build_reference

SETTLE_S = 1.0  # s; errors over t >= 1 s, after the entry blend


def delay_margins(scenario, controller: str) -> int:
    """The tuning tool's delay margin (samples) of joint 1's controller on its nominal plant."""
    params = node_parameters(scenario, controller)[controller_fqn("joint1")]
    c = build_controller(params)
    return nominal_delay_margin(c.params, params["nominal_plant_gain"], scenario.control_period_s)


def errors_of(t: np.ndarray, q: np.ndarray, scenario, reference) -> dict[str, float]:
    """Joint (mrad) and Cartesian (mm) RMS error over t >= SETTLE_S."""
    kinematics = DeltaKinematics(load_robot_params(scenario.config_path("robot_config")))
    mask = t >= SETTLE_S - 1e-12
    q_ref = np.array([reference.sample(float(tk))[0] for tk in t[mask]])
    e = q_ref - q[mask]
    if not np.all(np.isfinite(e)):
        return {"joint_rms_mrad": math.inf, "cartesian_rms_mm": math.inf}
    p_ref = np.array([kinematics.forward(x) for x in q_ref])
    p = np.array([kinematics.forward(x) for x in q[mask]])
    return {
        "joint_rms_mrad": float(np.sqrt(np.mean(e**2)) * 1e3),
        "cartesian_rms_mm": float(np.sqrt(np.mean(np.sum((p_ref - p) ** 2, axis=1))) * 1e3),
    }


def graph_run(scenario, controller: str, delay_ms: float, jitter_ms: float, out: Path) -> dict:
    """One realtime run across the link; its errors, timing and verdict."""
    run = dataclasses.replace(
        scenario,
        network=dataclasses.replace(scenario.network, delay_ms=delay_ms, jitter_ms=jitter_ms),
    )
    report = out / "timing.json"
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    spec = ControllerSpec.parse(controller)  # ours, or a user's NAME=CMD (graph runs only)
    result = run_graph(
        run, spec, out, record=True, plant_overrides={"timing_report": str(report)},
        say=lambda _: None,
    )  # fmt: skip
    controller = spec.label if spec.kind == "ours" else "ladrc"  # the reference's composition
    row: dict[str, Any] = {"controller": spec.label, "delay_ms": delay_ms, "jitter_ms": jitter_ms}
    row["wall_s"] = time.monotonic() - started
    row["diverged"] = "non-finite" in verdict_in(result.bag_dir)
    if result.returncode != 0 and not row["diverged"]:
        row["failure"] = result.failure
        return row
    timing = json.loads(report.read_text()) if report.is_file() else {}
    row.update({k: timing.get(k) for k in (
        "command_age_min_us", "command_age_p50_us", "command_age_p99_us", "deadline_miss_rate",
        "periods")})  # fmt: skip
    age = row.get("command_age_p50_us")
    h = scenario.control_period_s
    row["effective_delay_samples"] = math.ceil(age * 1e-6 / h) if age else None
    reference = build_reference(node_parameters(run, controller)[TRAJECTORY], check=False)
    if result.bag_dir is not None and result.bag_dir.exists() and not row["diverged"]:
        states = read_bag(result.bag_dir, topics=[STATE_TOPIC], salvage=True)[STATE_TOPIC]
        t = np.asarray(states.fields["stamp_ns"]) * 1e-9
        q = np.asarray(states.fields["position"])
        row.update(errors_of(t, q, run, reference.reference))
    if result.network and result.network.get("delay_line"):
        row["delay_line"] = result.network["delay_line"]["directions"]
    return row


def model_run(scenario, controller: str, n: int) -> dict:
    """The offline loop with an n-sample command delay: errors and verdict."""
    lockstep = dataclasses.replace(scenario, mode="lockstep", network=None)
    result = run_offline(lockstep, controller, command_delay_steps=n)
    limit = node_parameters(lockstep, controller)[controller_fqn("joint1")]["torque_limit_nm"]
    diverged, reason, _ = divergence_verdict(result, limit, SETTLE_S)
    row = {"controller": controller, "delay_samples": n, "diverged": diverged, "verdict": reason}
    finite = np.all(np.isfinite(result.q), axis=1)
    if diverged:
        row.update(joint_rms_mrad=math.inf, cartesian_rms_mm=math.inf)
    else:
        reference = build_reference(node_parameters(lockstep, controller)[TRAJECTORY], check=False)
        row.update(errors_of(result.t[finite], result.q[finite], lockstep, reference.reference))
    return row


def table(summary: dict) -> str:
    lines = [
        "| controller | one-way delay [ms] | command age p50 / p99 [ms] | deadline misses | "
        "n50 [samples] | graph: Cartesian RMS [mm] | model at n50 [mm] | delay margin [samples] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    models = {(m["controller"], m["delay_samples"]): m for m in summary["model"]}
    for g in summary["graph"]:
        c = g["controller"]
        n = g.get("effective_delay_samples")
        model = models.get((c, n))

        def mm(row: dict | None) -> str:
            if row is None:
                return "-"
            if row.get("diverged"):
                return "diverged"
            value = row.get("cartesian_rms_mm")
            return f"{value:.3f}" if value is not None else "-"

        age = (
            f"{g['command_age_p50_us'] / 1e3:.2f} / {g['command_age_p99_us'] / 1e3:.2f}"
            if g.get("command_age_p50_us") is not None
            else "-"
        )
        miss = f"{g['deadline_miss_rate']:.2f}" if g.get("deadline_miss_rate") is not None else "-"
        lines.append(
            f"| {c} | {g['delay_ms']:g} | {age} | {miss} | {n if n is not None else '-'} | "
            f"{mm(g) if not g.get('failure') else 'failed: ' + g['failure'][:60]} | {mm(model)} | "
            f"{summary['margins'].get(c, '-')} |"
        )
    lines += ["", "| controller | model delay n [samples] | Cartesian RMS [mm] | verdict |"]
    lines += ["|---|---|---|---|"]
    for m in summary["model"]:
        lines.append(
            f"| {m['controller']} | {m['delay_samples']} | "
            f"{'-' if m['diverged'] else format(m['cartesian_rms_mm'], '.3f')} | {m['verdict']} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/studies delay", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--delays-ms", type=float, nargs="+", default=[0.0, 0.5, 1.0, 1.5, 2.0])
    parser.add_argument("--jitter-ms", type=float, default=0.0)
    parser.add_argument("--duration", type=float, default=3.0, help="simulated s per run")
    parser.add_argument(
        "--controllers",
        nargs="+",
        default=["ladrc,pid"],
        metavar="ladrc|pid|NAME=CMD",
        help="comma-separated as scripts/experiment takes them (space-separated works too): "
        "ours (model and graph) or yours, NAME='CMD ... {joint} ...' (graph runs only)",
    )
    parser.add_argument("--scenario", default="figure8_remote_realtime")
    parser.add_argument("--no-graph", action="store_true", help="the offline model only")
    parser.add_argument("--out", type=Path, default=Path("runs/delay"))
    args = parser.parse_args(argv)
    started = time.monotonic()
    try:
        scenario = load_scenario(scenario_path(args.scenario), duration_s=args.duration)
        if scenario.network is None:
            scenario = dataclasses.replace(scenario, network=NetworkConfig())
        specs = {s.label: s for s in parse_controller_list(",".join(args.controllers))}
        if any(s.kind == "external" for s in specs.values()):
            raise ValueError("--controllers: 'external' belongs to scripts/bringup")
        ours = [c for c, s in specs.items() if s.kind == "ours"]
        summary: dict[str, Any] = {"controllers": list(specs), "graph": [], "model": []}
        summary["margins"] = {c: delay_margins(scenario, c) for c in ours}
        for c in ours:
            for n in range(0, summary["margins"][c] + 4):
                summary["model"].append(model_run(scenario, c, n))
                print(f"[delay] model {c} n={n}: {summary['model'][-1]}", flush=True)
        if not args.no_graph:
            for c, spec in specs.items():
                for d in args.delays_ms:
                    out = args.out / f"{c}-{d:g}ms"
                    summary["graph"].append(
                        graph_run(scenario, spec.text(), d, args.jitter_ms, out)
                    )
                    print(f"[delay] graph {c} d={d:g} ms: {summary['graph'][-1]}", flush=True)
    except USER_ERRORS as error:
        print(f"[studies] refused: {error}", file=sys.stderr)
        return 2
    summary["wall_s"] = time.monotonic() - started
    summary["command"] = "scripts/studies delay " + " ".join(
        argv if argv is not None else sys.argv[2:]
    )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    text = table(summary)
    (args.out / "summary.md").write_text(text + "\n")
    print(text)
    print(f"[studies] wrote {plot_delay(summary, args.out / 'delay.png')}")
    print(f"[studies] delay: {summary['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())


def verdict_in(bag_dir: Path | None) -> str:
    """The verdict line of the run's own plant recorded in the bag (/plant/run_end, another
    plant's announcements set aside: ``delta_analysis.runs.own_run_end``), or ''."""
    if bag_dir is None or not bag_dir.exists():
        return ""
    try:
        data = read_bag(bag_dir, topics=[RUN_END_TOPIC, STATE_TOPIC], salvage=True)
    except KeyError:  # no state to judge the announcements by, or no announcement at all
        try:
            data = read_bag(bag_dir, topics=[RUN_END_TOPIC], salvage=True)
        except KeyError:
            return ""
    own, _, _ = own_run_end(data)
    return "" if own is None else str(own.message)
