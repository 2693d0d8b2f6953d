"""scripts/experiment: the scenario matrix through the real node graph, one bag per run.

Matrix (default): controller {PID, LADRC} x trajectory {circle, figure-8 helix, Adept cycle} x
disturbance {none, triangular wave} x model {nominal, payload +100 %, b0 -50 %} = 36 lockstep
runs. Each run is a full bring-up (plant, trajectory, three controllers, recorder: six
processes) recorded under OUT/CELL/; independent runs go two at a time, each pair on its own
ROS_DOMAIN_ID, to use both cores. Every bag is then analysed (delta_analysis), and one table
(terminal), metrics.json and report.md summarise the matrix, with the LADRC/PID ratio of the
Cartesian RMS error per cell.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import queue
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack
from dataclasses import replace
from pathlib import Path

from delta_analysis.report import analyse_run
from delta_analysis.runs import load_bag_run
from delta_bringup.graph import run_graph
from delta_bringup.processes import lease_domain_id
from delta_bringup.scenario import ModelError, load_scenario

TRAJECTORIES = {"circle": "circle", "figure8": "figure8", "adept": "adept"}
DISTURBANCES = ("none", "triangle")
MODELS = {
    "nominal": ModelError(),
    "payload+100%": ModelError(payload_scale=2.0),
    "b0-50%": ModelError(b0_scale=0.5),
}
CONTROLLERS = ("pid", "ladrc")
KEYS = (
    "cartesian_rms_mm",
    "cartesian_max_mm",
    "joint_rms_mrad",
    "torque_rms_nm",
    "torque_peak_nm",
    "saturation_time_s",
)


def triangle() -> dict:
    """The triangular-wave disturbance of config/scenarios/figure8_triangle.yaml."""
    return load_scenario("figure8_triangle").disturbance


def cells(trajectories, disturbances, models, controllers, duration_s):
    for trajectory, disturbance, model, controller in itertools.product(
        trajectories, disturbances, models, controllers
    ):
        base = load_scenario(TRAJECTORIES[trajectory])
        scenario = replace(
            base,
            name=f"{trajectory}-{disturbance}-{model}",
            controller=controller,
            disturbance=triangle() if disturbance == "triangle" else {"type": "none"},
            model_error=MODELS[model],
            duration_s=duration_s or base.duration_s,
            record=True,
        )
        yield (trajectory, disturbance, model, controller), scenario


def run_matrix(out: Path, selection, duration_s: float | None, workers: int) -> dict:
    """Run every cell, ``workers`` at a time, each concurrent run on a domain id of its own."""
    todo = list(cells(*selection, duration_s))
    results: dict = {}
    lock = threading.Lock()
    stop = threading.Event()
    started = time.monotonic()
    free_domains: queue.Queue = queue.Queue()

    def one(item) -> None:
        if stop.is_set():
            return
        key, scenario = item
        domain = free_domains.get()
        try:
            env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
            if workers > 1:  # two graphs at once: let the scheduler balance them
                env["DELTA_CPU_PINNING"] = "off"
            run = run_graph(
                scenario,
                key[3],
                out / "-".join(key).replace("%", "pct"),
                record=True,
                env=env,
                say=lambda _: None,
                stop=stop,
            )
        finally:
            free_domains.put(domain)
        metrics = None
        if run.returncode == 0:
            analysed = analyse_run(load_bag_run(run.bag_dir, label="-".join(key)))
            metrics = {k: analysed.metrics.get(k) for k in KEYS}
        with lock:
            results[key] = {
                "ok": run.returncode == 0,
                "failure": run.failure,
                "wall_s": run.wall_s,
                "bag": str(run.bag_dir),
                "metrics": metrics,
            }
            print(
                f"[experiment] {len(results)}/{len(todo)} {' '.join(key)}: "
                + (
                    f"Cartesian RMS {metrics['cartesian_rms_mm']:.3f} mm"
                    if metrics
                    else f"FAILED ({run.failure})"
                )
                + f"  [{run.wall_s:.0f} s; {time.monotonic() - started:.0f} s total]",
                flush=True,
            )

    with ExitStack() as leases:
        for _ in range(workers):
            free_domains.put(leases.enter_context(lease_domain_id()))
        pool = ThreadPoolExecutor(max_workers=workers)
        futures = [pool.submit(one, item) for item in todo]
        try:
            for future in futures:
                future.result()
        except KeyboardInterrupt:
            print("[experiment] interrupted: stopping the running bring-ups", flush=True)
            stop.set()
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
    return results


def summarise(results: dict, out: Path) -> str:
    rows = []
    header = (
        f"{'trajectory':9} {'disturbance':11} {'model':13} | {'PID mm':>8} {'LADRC mm':>9} "
        f"{'ratio':>6} | {'PID Nm':>7} {'LADRC Nm':>8} | sat s P/L"
    )
    lines = [
        "Cartesian RMS error after the entry (mm), RMS torque (N m), saturation time; "
        "ratio = LADRC / PID",
        header,
        "-" * len(header),
    ]
    for trajectory, disturbance, model in sorted({k[:3] for k in results}):
        pid = results.get((trajectory, disturbance, model, "pid"), {}).get("metrics")
        ladrc = results.get((trajectory, disturbance, model, "ladrc"), {}).get("metrics")

        def get(m, k):
            return m[k] if m else float("nan")

        ratio = (
            get(ladrc, "cartesian_rms_mm") / get(pid, "cartesian_rms_mm")
            if pid and ladrc
            else float("nan")
        )
        lines.append(
            f"{trajectory:9} {disturbance:11} {model:13} | {get(pid, 'cartesian_rms_mm'):8.3f} "
            f"{get(ladrc, 'cartesian_rms_mm'):9.3f} {ratio:6.3f} | "
            f"{get(pid, 'torque_rms_nm'):7.1f} "
            f"{get(ladrc, 'torque_rms_nm'):8.1f} | {get(pid, 'saturation_time_s'):.2f}/"
            f"{get(ladrc, 'saturation_time_s'):.2f}"
        )
        rows.append(
            {
                "trajectory": trajectory,
                "disturbance": disturbance,
                "model": model,
                "pid": pid,
                "ladrc": ladrc,
                "ratio_cartesian_rms": ratio,
            }
        )
    failed = [" ".join(k) + f": {v['failure']}" for k, v in results.items() if not v["ok"]]
    if failed:
        lines.append("failed runs: " + "; ".join(failed))
    table = "\n".join(lines)
    (out / "metrics.json").write_text(
        json.dumps(
            {"rows": rows, "runs": {" ".join(k): v for k, v in results.items()}},
            indent=2,
            default=str,
        )
        + "\n"
    )
    (out / "report.md").write_text(
        "# Scenario matrix through the node graph (lockstep)\n\n"
        "```\n" + table + "\n```\n\nBags: one directory per run "
        "under this folder. Regenerate: `scripts/experiment`.\n"
    )
    return table


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/experiment",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--out", type=Path, help="default: runs/experiment-TIME")
    parser.add_argument("--trajectories", default=",".join(TRAJECTORIES))
    parser.add_argument("--disturbances", default=",".join(DISTURBANCES))
    parser.add_argument("--models", default=",".join(MODELS))
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument(
        "--duration", type=float, help="simulated seconds per run (default: each scenario's)"
    )
    parser.add_argument("--workers", type=int, default=2, help="runs at a time (default 2)")
    args = parser.parse_args(argv)
    selection = []
    for value, known in (
        (args.trajectories, TRAJECTORIES),
        (args.disturbances, DISTURBANCES),
        (args.models, MODELS),
        (args.controllers, CONTROLLERS),
    ):
        chosen = [v for v in value.split(",") if v]
        unknown = [v for v in chosen if v not in known]
        if unknown:
            parser.error(f"unknown {unknown}; choose from {list(known)}")
        selection.append(chosen)
    out = args.out or Path("runs") / f"experiment-{time.strftime('%Y%m%dT%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    total = 1
    for chosen in selection:
        total *= len(chosen)
    print(
        f"[experiment] {total} runs through the node graph, {args.workers} at a time, into {out}",
        flush=True,
    )
    results = run_matrix(out, selection, args.duration, args.workers)
    print(summarise(results, out))
    print(f"[experiment] report: {out / 'report.md'}; numbers: {out / 'metrics.json'}")
    return 0 if all(v["ok"] for v in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
