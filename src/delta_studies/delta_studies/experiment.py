"""scripts/experiment: the scenario matrix through the real node graph, one bag per run.

Matrix (default): controller {PID, LADRC} x trajectory {circle, figure-8 helix, Adept cycle} x
disturbance {none, triangular wave} x model {nominal, payload +100 %, b0 -50 %} = 36 lockstep
runs. Each run is a full bring-up (plant, trajectory, three controllers, recorder: six
processes) recorded under OUT/CELL/attempt-N/, and a task of the Dask engine
(``delta_studies.engine``): on a local cluster sized to this machine by default, or on an
existing cluster with ``--scheduler ADDRESS`` (or DASK_SCHEDULER_ADDRESS), each run on its own
ROS_DOMAIN_ID of the host that runs it, DDS on localhost there. The bag is analysed where it was
written; results stream back as runs finish (OUT/CELL/result.json each), a failed or lost run is
retried once, and one table (terminal), metrics.json and report.md summarise the matrix, with
the LADRC/PID ratio of the Cartesian RMS error per cell. ``--serial`` runs the same tasks one
after another in this process, without Dask. The last line is always ``runs_ok=K/N``.

``--montecarlo N --seed S`` runs a Monte Carlo instead of the matrix (``delta_studies.montecarlo``):
N draws of payload, friction, b0, disturbance phase and sensor noise on one scenario, each draw
once per controller, and a table of mean, std and percentiles of the tracking metrics per
controller; every run's draw is in its result.json and in metrics.json. ``--fetch-bags``: each
run goes into the worker host's scratch space and its bag, logs and parameter files come back to
this client, under ``--out`` (no shared storage needed).
"""

from __future__ import annotations

import argparse
import itertools
import json
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from delta_bringup.controllers import ControllerSpec, parse_controller_list
from delta_bringup.errors import USER_ERRORS
from delta_bringup.scenario import ModelError, load_scenario
from delta_ros import execution
from delta_studies.engine import (
    METRIC_KEYS,
    RunResult,
    RunTask,
    add_cluster_arguments,
    make_client,
    run_serial,
    run_tasks,
)
from delta_studies.montecarlo import GraphMonteCarlo, draw_tasks, run_label
from delta_studies.montecarlo import draw as montecarlo_draw
from delta_studies.montecarlo import summarise as summarise_montecarlo

TRAJECTORIES = {"circle": "circle", "figure8": "figure8", "adept": "adept"}
DISTURBANCES = ("none", "triangle")
MODELS = {
    "nominal": ModelError(),
    "payload+100%": ModelError(payload_scale=2.0),
    "b0-50%": ModelError(b0_scale=0.5),
}
CONTROLLERS = ("pid", "ladrc")
KEYS = METRIC_KEYS


def triangle() -> dict:
    """The triangular-wave disturbance of config/scenarios/figure8_triangle.yaml."""
    return load_scenario("figure8_triangle").disturbance


def slug(*parts: str) -> str:
    """A scenario and directory name for a cell (scenario names take no '+' or '%')."""
    return "-".join(parts).replace("+", "plus").replace("%", "pct")


def cells(trajectories, disturbances, models, controllers, duration_s):
    """(key, scenario) per cell; a controller is a name, a spec text or a ControllerSpec (the
    key holds its label; delta_bringup.controllers)."""
    specs = [c if isinstance(c, ControllerSpec) else ControllerSpec.parse(c) for c in controllers]
    for trajectory, disturbance, model, spec in itertools.product(
        trajectories, disturbances, models, specs
    ):
        base = load_scenario(TRAJECTORIES[trajectory])
        scenario = replace(
            base,
            name=slug(trajectory, disturbance, model),
            controller=spec.label if spec.kind == "ours" else base.controller,
            disturbance=triangle() if disturbance == "triangle" else {"type": "none"},
            model_error=MODELS[model],
            duration_s=duration_s or base.duration_s,
            record=True,
        )
        yield (trajectory, disturbance, model, spec.label), scenario


def matrix_tasks(
    out: Path, selection, duration_s: float | None, limit: int | None = None, fetch: bool = False
) -> list[RunTask]:
    """The matrix's runs in product order (the first ``limit`` of them), writing under ``out``."""
    out = Path(out).resolve()
    texts = {
        spec.label: spec.text()
        for spec in (
            c if isinstance(c, ControllerSpec) else ControllerSpec.parse(c) for c in selection[3]
        )
    }
    tasks = [
        RunTask(
            key=key,
            scenario=scenario,
            controller=texts[key[3]],
            run_dir=str(out / slug(*key)),
            fetch=fetch,
        )
        for key, scenario in cells(*selection, duration_s)
    ]
    return tasks[:limit] if limit else tasks


def _record(
    result: RunResult,
    results: dict,
    total: int,
    started: float,
    extra: dict | None = None,
    cell_dir: str = "",
) -> None:
    """Keep a finished run (with ``extra``, e.g. its draw), write its result.json into
    ``cell_dir`` (beside its attempts), print one line."""
    results[result.key] = {
        **(extra or {}),
        "ok": result.ok,
        "failure": result.failure,
        "wall_s": result.wall_s,
        "bag": result.bag,
        "host": result.host,
        "worker": result.worker,
        "settle_s": result.settle_s,
        "domain_id": result.domain_id,
        "attempt": result.attempt,
        "metrics": result.metrics,
    }
    if result.fetched_from:
        results[result.key]["fetched_from"] = result.fetched_from
    if cell_dir:
        Path(cell_dir).mkdir(parents=True, exist_ok=True)
        (Path(cell_dir) / "result.json").write_text(
            json.dumps({**(extra or {}), **result.as_json()}, indent=2, default=str) + "\n"
        )
    retried = f", attempt {result.attempt}" if result.attempt > 1 else ""
    print(
        f"[experiment] {len(results)}/{total} {' '.join(result.key)}: "
        + (
            f"Cartesian RMS {result.metrics['cartesian_rms_mm']:.3f} mm"
            if result.ok and result.metrics
            else f"FAILED ({result.failure})"
        )
        + f"  [{result.wall_s:.0f} s on {result.host or '?'}{retried}; "
        f"{time.monotonic() - started:.0f} s total]",
        flush=True,
    )
    if not result.ok and result.logs:
        print("[experiment] log tail:\n" + result.logs, flush=True)


def _say(line: str) -> None:
    print(line, flush=True)


def run_matrix(
    tasks: list[RunTask],
    scheduler: str | None = None,
    workers: int | None = None,
    serial: bool = False,
    extras: dict | None = None,
) -> dict:
    """Run ``tasks`` on the engine (or one by one in this process with ``serial``); results by
    cell key, as they were written, each with ``extras[key]`` added. KeyboardInterrupt leaves
    the finished ones in ``results`` and re-raises (``Interrupted`` carries them)."""
    results: dict = {}
    started = time.monotonic()
    cell_dirs = {task.key: task.run_dir for task in tasks}

    def on_result(result: RunResult) -> None:
        extra = (extras or {}).get(result.key)
        _record(result, results, len(tasks), started, extra, cell_dirs[result.key])

    try:
        if serial:
            run_serial(tasks, on_result)
        else:
            with make_client(scheduler, workers, say=_say) as client:
                run_tasks(client, tasks, on_result, say=_say)
    except KeyboardInterrupt as interrupt:
        raise Interrupted(results) from interrupt
    return results


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a matrix: ``results`` are the runs that had finished."""

    def __init__(self, results: dict) -> None:
        super().__init__()
        self.results = results


def summarise(results: dict, out: Path) -> str:
    """The matrix's table (a column per controller, by label; ratio = LADRC / PID where both
    ran), metrics.json and report.md in ``out``."""
    rows = []
    labels = list(dict.fromkeys(k[3] for k in results))
    names = {label: label.upper() if label in ("pid", "ladrc") else label for label in labels}
    both = {"pid", "ladrc"} <= set(labels)
    header = (
        f"{'trajectory':9} {'disturbance':11} {'model':13} | "
        + " ".join(f"{names[c] + ' mm':>9}" for c in labels)
        + (f" {'ratio':>6}" if both else "")
        + " | "
        + " ".join(f"{names[c] + ' Nm':>9}" for c in labels)
        + " | sat s "
        + "/".join(names[c][0] if c in ("pid", "ladrc") else c for c in labels)
    )
    lines = [
        "Cartesian RMS error after the entry (mm), RMS torque (N m), saturation time"
        + ("; ratio = LADRC / PID" if both else ""),
        header,
        "-" * len(header),
    ]

    def get(m, k):
        return m[k] if m else float("nan")

    for trajectory, disturbance, model in sorted({k[:3] for k in results}):
        metrics = {
            c: results.get((trajectory, disturbance, model, c), {}).get("metrics") for c in labels
        }
        pid, ladrc = metrics.get("pid"), metrics.get("ladrc")
        ratio = (
            get(ladrc, "cartesian_rms_mm") / get(pid, "cartesian_rms_mm")
            if pid and ladrc
            else float("nan")
        )
        lines.append(
            f"{trajectory:9} {disturbance:11} {model:13} | "
            + " ".join(f"{get(metrics[c], 'cartesian_rms_mm'):9.3f}" for c in labels)
            + (f" {ratio:6.3f}" if both else "")
            + " | "
            + " ".join(f"{get(metrics[c], 'torque_rms_nm'):9.1f}" for c in labels)
            + " | "
            + "/".join(f"{get(metrics[c], 'saturation_time_s'):.2f}" for c in labels)
        )
        rows.append(
            {
                "trajectory": trajectory,
                "disturbance": disturbance,
                "model": model,
                **metrics,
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


def summarise_draws(config: GraphMonteCarlo, results: dict, out: Path) -> str:
    """The Monte Carlo's table; metrics.json (config, summary, every run with its draw) and
    report.md in ``out``."""
    numbers, table = summarise_montecarlo(config, results)
    (out / "metrics.json").write_text(
        json.dumps(
            {**numbers, "runs": {" ".join(k): v for k, v in results.items()}},
            indent=2,
            default=str,
        )
        + "\n"
    )
    (out / "report.md").write_text(
        "# Monte Carlo through the node graph (lockstep)\n\n```\n" + table + "\n```\n\n"
        f"Draws: `numpy.random.default_rng([{config.seed}, i])` for draw i "
        "(delta_studies.montecarlo); each run's draw is in metrics.json and its result.json. "
        f"Regenerate: `scripts/experiment --montecarlo {config.draws} --seed {config.seed}`.\n"
    )
    return table


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _parser() -> argparse.ArgumentParser:
    """The command line of scripts/experiment."""
    parser = argparse.ArgumentParser(
        prog="scripts/experiment",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--out",
        type=Path,
        help="default: runs/experiment-TIME; on a cluster, a path on storage every host shares",
    )
    parser.add_argument("--trajectories", default=",".join(TRAJECTORIES))
    parser.add_argument("--disturbances", default=",".join(DISTURBANCES))
    parser.add_argument("--models", default=",".join(MODELS))
    parser.add_argument(
        "--controllers",
        default=",".join(CONTROLLERS),
        help="comma-separated: pid, ladrc and your own as NAME='CMD ... {joint} ...' "
        "(docs/controller_interface.md); e.g. pid,ladrc,mine='python3 my.py --joint {joint}'",
    )
    parser.add_argument(
        "--duration", type=float, help="simulated seconds per run (default: each scenario's)"
    )
    parser.add_argument("--limit", type=int, help="only the first N cells of the matrix")
    add_cluster_arguments(
        parser, "one per two cores, at least 2 where there are two: graph runs overlap"
    )
    parser.add_argument(
        "--serial", action="store_true", help="one run after another in this process, no Dask"
    )
    parser.add_argument(
        "--fetch-bags",
        action="store_true",
        help="run in each worker's scratch space and bring the bags (and logs) back into --out",
    )
    parser.add_argument(
        "--montecarlo",
        type=int,
        metavar="N",
        help="instead of the matrix: N draws (payload, friction, b0, disturbance phase, "
        "sensor noise), each run once per controller",
    )
    parser.add_argument(
        "--seed", type=int, help="Monte Carlo seed S (default 1): draw i uses rng([S, i])"
    )
    parser.add_argument(
        "--scenario", help="Monte Carlo scenario, name or path (default figure8_triangle)"
    )
    execution.add_arguments(parser)
    return parser


def _selection(parser: argparse.ArgumentParser, args: argparse.Namespace) -> list:
    """[trajectories, disturbances, models, controller specs] chosen; parser.error otherwise."""
    selection = []
    for value, known in (
        (args.trajectories, TRAJECTORIES),
        (args.disturbances, DISTURBANCES),
        (args.models, MODELS),
    ):
        chosen = [v for v in value.split(",") if v]
        unknown = [v for v in chosen if v not in known]
        if unknown:
            parser.error(f"unknown {unknown}; choose from {list(known)}")
        selection.append(chosen)
    try:
        specs = parse_controller_list(args.controllers)
    except USER_ERRORS as error:
        parser.error(str(error))
    if any(spec.kind == "external" for spec in specs):
        parser.error("--controllers: 'external' belongs to scripts/bringup (one run)")
    selection.append(specs)
    if args.limit is not None and args.limit < 1:
        parser.error(f"--limit must be >= 1, got {args.limit}")
    if args.montecarlo is None and (args.seed is not None or args.scenario is not None):
        parser.error("--seed and --scenario belong to --montecarlo N")
    if args.duration is not None and not args.duration > 0:
        parser.error(f"--duration must be > 0 s, got {args.duration}")
    return selection


_Plan = tuple[list[RunTask], dict, Callable[[dict], str], str]
"""(tasks, extras per task key, the table of the results, what the runs are)."""


def _montecarlo_plan(args: argparse.Namespace, out: Path, specs: list) -> _Plan | None:
    """The Monte Carlo's tasks (``--montecarlo N``); None when refused (printed)."""
    try:
        config = GraphMonteCarlo(
            draws=args.montecarlo,
            seed=1 if args.seed is None else args.seed,
            scenario=args.scenario or "figure8_triangle",
            controllers=tuple(spec.text() for spec in specs),
            duration_s=args.duration,
        )
        tasks = draw_tasks(config, out, fetch=args.fetch_bags)
    except USER_ERRORS as error:
        print(f"[experiment] refused: {error}", file=sys.stderr)
        return None
    tasks = tasks[: args.limit] if args.limit else tasks
    draws = {run_label(i): montecarlo_draw(config, i) for i in range(config.draws)}
    extras = {task.key: {"draw": draws[task.key[0]]} for task in tasks}

    def table(results: dict) -> str:
        return summarise_draws(config, results, out)

    return tasks, extras, table, f"Monte Carlo runs ({config.draws} draws, seed {config.seed})"


def _matrix_plan(args: argparse.Namespace, out: Path, selection: list) -> _Plan:
    """The matrix's tasks (the default); says what ``--limit`` leaves out."""
    every = matrix_tasks(out, selection, args.duration, fetch=args.fetch_bags)
    tasks = every[: args.limit] if args.limit else every
    if len(tasks) < len(every):
        left_out = sorted({t.key[3] for t in every} - {t.key[3] for t in tasks})
        print(
            f"[experiment] --limit {args.limit}: {len(tasks)} of {len(every)} runs"
            + (f"; no run of {', '.join(left_out)}" if left_out else ""),
            flush=True,
        )

    def table(results: dict) -> str:
        return summarise(results, out)

    return tasks, {}, table, "runs"


def _execute(args: argparse.Namespace, out: Path, plan: _Plan) -> int:
    """Run the planned tasks, print the table and ``runs_ok=K/N``; the exit code."""
    tasks, extras, table, what = plan
    where = "serially in this process" if args.serial else "on the Dask engine"
    print(
        f"[experiment] {len(tasks)} {what} through the node graph {where}, into {out}",
        flush=True,
    )
    started = time.monotonic()
    # Ctrl-C and SIGTERM cancel the matrix, even when SIGINT came in ignored (a background job).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        results = run_matrix(tasks, args.scheduler, args.workers, args.serial, extras)
    except Interrupted as interrupt:
        results = interrupt.results
        print("[experiment] interrupted: remaining runs cancelled", flush=True)
        print(table(results))
        ok = sum(v["ok"] for v in results.values())
        print(f"runs_ok={ok}/{len(tasks)}", flush=True)
        return 130
    print(table(results))
    print(
        f"[experiment] report: {out / 'report.md'}; numbers: {out / 'metrics.json'}; "
        f"wall {time.monotonic() - started:.1f} s"
    )
    ok = sum(v["ok"] for v in results.values())
    print(f"runs_ok={ok}/{len(tasks)}", flush=True)
    return 0 if ok == len(tasks) else 1


def main(argv=None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    selection = _selection(parser, args)
    out = args.out or Path("runs") / f"experiment-{time.strftime('%Y%m%dT%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    if args.montecarlo is not None:
        plan = _montecarlo_plan(args, out, selection[3])
        if plan is None:
            return 2
    else:
        plan = _matrix_plan(args, out, selection)
    tasks, extras, table, what = plan
    # the execution flags given, over each run's scenario block (CPU pinning: engine.execute_run)
    tasks = [
        replace(task, options=execution.from_arguments(args, task.scenario.execution))
        for task in tasks
    ]
    return _execute(args, out, (tasks, extras, table, what))


if __name__ == "__main__":
    sys.exit(main())
