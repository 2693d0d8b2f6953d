"""scripts/evaluate: grade a controller on the bench, beside LADRC and PID.

    scripts/evaluate --controller-command 'python3 my_controller.py --joint {joint}'

Runs the suite ``delta-bench-1`` (``delta_studies.bench_suite``: the paper's circle, figure-8
helix and Adept cycle, each nominal and under the triangular-wave disturbance; payloads the
controllers were not tuned for; sensor noise at two levels; a torque step on a held pose; with
``--realtime`` the 1 kHz realtime runs too) through the real node graph, each test a run of the
Dask engine (``delta_studies.engine``, as scripts/experiment runs its matrix: a local cluster,
or ``--scheduler ADDRESS``), recorded and read back from its bag. Every test is judged by the
suite's rules (limits of the robot and the task) for the controller given and, beside it, for
LADRC and PID, whose results come from a cache (``--cache DIR``, default
``$XDG_CACHE_HOME/delta_ladrc/evaluate`` or ``~/.cache/delta_ladrc/evaluate``) keyed by the
suite id and a hash of the code and configuration that make the numbers (:func:`code_version`):
computed once, in the same engine session as the controller's own runs, then reused.

Writes into ``--out`` (default runs/evaluate-TIME): ``scorecard.json`` (suite id, every metric,
check and verdict of the three controllers), ``report.md`` with its figures (errors per test,
the worst test's joint errors over time, torque use against the limit, the error vs
noise-torque frontier), and each run's bag under runs/LABEL/TEST/attempt-N/. One progress line
per finished test (done of total, elapsed, expected remaining). A run that ends with a verdict
(a crash, a stale command, a wrong stamp, non-finite commands, ...) is a failed test with that
verdict named; the other tests still run (a failed run is retried once, as every run of the
engine). Exit code: 0 the controller passed every test, 7 (:data:`EXIT_SUITE_FAILED`) it failed
at least one, 2 refused (an argument or a configuration value), 130 interrupted.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import hashlib
import importlib
import json
import math
import os
import signal
import socket
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from delta_bringup.controllers import ControllerSpec
from delta_bringup.errors import USER_ERRORS
from delta_bringup.scenario import config_dir
from delta_protocol.exit_codes import EXIT_SUITE_FAILED
from delta_ros import environment
from delta_studies import bench_suite
from delta_studies.bench_runs import add_rejection, outcome_of
from delta_studies.bench_suite import (
    SUITE_ID,
    BenchTest,
    Limits,
    grade,
    robot_limits,
    suite_passed,
    suite_tests,
)
from delta_studies.cases import denumber, number
from delta_studies.engine import (
    RunResult,
    RunTask,
    add_cluster_arguments,
    make_client,
    run_serial,
    run_tasks,
)

BASELINES = ("ladrc", "pid")
OVERHEAD_S = 6.0  # wall time of a graph run beyond its simulated time, for the ETA [s]
QUICK_TESTS = ("figure8_triangle", "step")
CODE_PACKAGES = (
    "delta_ros",
    "delta_sim",
    "delta_ladrc",
    "delta_trajectory",
    "delta_bag",
    "delta_bringup",
    "delta_analysis",
)
"""Packages whose code makes a baseline's numbers (hashed into :func:`code_version`)."""
PRESENTATION = ("evaluate_figures.py", "study_figures.py", "figures.py", "robot_figure.py")
"""Modules of those packages that only draw: not hashed."""
CODE_MODULES = ("bench_suite", "bench_runs", "cases", "engine", "frontier")
"""Modules of delta_studies hashed into :func:`code_version` (the suite, its runs, its maths)."""


# --------------------------------------------------------------------------- cache


def code_version(tests: Sequence[BenchTest], limits: Limits) -> str:
    """SHA-256 (hex) of the suite's definition, the source of :data:`CODE_PACKAGES` and
    :data:`CODE_MODULES`, and every file of the configuration directory."""
    digest = hashlib.sha256()
    digest.update(json.dumps(bench_suite.definition(tests, limits), sort_keys=True).encode())
    files: list[tuple[str, Path]] = []
    for package in CODE_PACKAGES:
        root = Path(importlib.import_module(package).__file__).resolve().parent
        files += [
            (f"{package}/{p.relative_to(root)}", p)
            for p in root.rglob("*.py")
            if p.name not in PRESENTATION
        ]
    here = Path(__file__).resolve().parent
    for module in CODE_MODULES:
        path = here / f"{module}.py"
        if path.is_file():
            files.append((f"delta_studies/{module}.py", path))
    config = config_dir().resolve()
    files += [(f"config/{p.relative_to(config)}", p) for p in config.rglob("*") if p.is_file()]
    for name, path in sorted(files):
        if "__pycache__" in name:
            continue
        digest.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def default_cache() -> Path:
    """$DELTA_EVALUATE_CACHE, else $XDG_CACHE_HOME/delta_ladrc/evaluate, else
    ~/.cache/delta_ladrc/evaluate."""
    env = environment.evaluate_cache()
    if env:
        return Path(env)
    base = environment.user_cache_dir() or str(Path.home() / ".cache")
    return Path(base) / "delta_ladrc" / "evaluate"


class BaselineCache:
    """The baselines' outcomes and series of one suite id and code version, in
    ``root/SUITE_ID/VERSION/`` (``outcomes.json``, ``series/LABEL-TEST.npz``,
    ``frontier.json``)."""

    def __init__(self, root: Path, version: str) -> None:
        self.dir = Path(root) / SUITE_ID / version[:16]
        self.version = version

    def _read(self) -> dict[str, Any]:
        path = self.dir / "outcomes.json"
        if not path.is_file():
            return {}
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            return {}
        if data.get("suite") != SUITE_ID or data.get("code_version") != self.version:
            return {}
        return denumber(data.get("outcomes", {}))

    def get(self, label: str, test: str) -> tuple[dict[str, Any], dict[str, np.ndarray] | None]:
        """(outcome, series) cached for ``label`` on ``test``; ({}, None) if none."""
        outcome = self._read().get(label, {}).get(test)
        if not outcome:
            return {}, None
        return outcome, load_series(self.dir / "series" / f"{label}-{test}.npz")

    def put(
        self, label: str, test: str, outcome: dict[str, Any], series: dict[str, np.ndarray] | None
    ) -> None:
        """Keep one outcome (and its series); written at once (atomically replaced)."""
        self.dir.mkdir(parents=True, exist_ok=True)
        outcomes = self._read()
        outcomes.setdefault(label, {})[test] = number(outcome)
        data = {"suite": SUITE_ID, "code_version": self.version, "outcomes": outcomes}
        tmp = self.dir / f"outcomes.json.{os.getpid()}"
        tmp.write_text(json.dumps(data, indent=1) + "\n")
        tmp.replace(self.dir / "outcomes.json")
        if series is not None:
            save_series(self.dir / "series" / f"{label}-{test}.npz", series)

    def frontier(self) -> dict[str, Any] | None:
        path = self.dir / "frontier.json"
        if not path.is_file():
            return None
        try:
            return denumber(json.loads(path.read_text()))
        except (OSError, json.JSONDecodeError):
            return None

    def put_frontier(self, data: dict[str, Any]) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        (self.dir / "frontier.json").write_text(json.dumps(number(data), indent=1) + "\n")


def save_series(path: Path, series: Mapping[str, np.ndarray]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.npz")
    np.savez_compressed(tmp, **{k: np.asarray(v) for k, v in series.items()})
    tmp.replace(path)


def load_series(path: Path) -> dict[str, np.ndarray] | None:
    if not path.is_file():
        return None
    try:
        with np.load(path) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError):
        return None


# --------------------------------------------------------------------------- the frontier


def frontier_config(tests: Sequence[BenchTest]) -> Any:
    """The frontier study's configuration matching the suite's noise tests (the tracking run
    = ``noise_low``, the noise-only runs = ``hold_noise`` and ``hold``)."""
    from delta_studies.cases import DEFAULT_SCENARIO
    from delta_studies.frontier import quick_config

    by = {t.name: t for t in tests}
    low, hold = by["noise_low"], by["hold_noise"]
    return quick_config(
        families=BASELINES,
        duration_s=low.duration_s,
        noise_duration_s=hold.duration_s,
        noise_std_rad=low.noise_std_rad,
        quantization_rad=low.quantization_rad,
        sensor_seed=low.sensor_seed,
        scenario_path=str(DEFAULT_SCENARIO),
    )


def offline_frontier(tests: Sequence[BenchTest], say: Callable[[str], None]) -> dict[str, Any]:
    """The offline LADRC and PID tunings of the frontier study (``delta_studies.frontier``) in
    the suite's noise setting, and their frontiers in (noise torque, measured-angle error)."""
    from delta_studies.frontier import check_held_pose, evaluate, pareto_front, shipped_tunings

    config = frontier_config(tests)
    check_held_pose(config)
    tunings = config.tunings()
    started = time.monotonic()
    say(f"[evaluate] frontier: {len(tunings)} LADRC and PID tunings offline (cached after) ...")
    rows = evaluate(tunings, config, None, processes=1)
    fronts = {}
    for family in config.families:
        own = [r for r in rows if r["family"] == family and r["stable"]]
        idx = pareto_front(
            [r["noise_torque_nm"] for r in own], [r["error_measured_mm"] for r in own]
        )
        fronts[family] = [own[i] for i in idx]
    shipped = {f: t.label for f, t in shipped_tunings(config.scenario_path).items()}
    return {
        "config": dataclasses.asdict(config),
        "rows": rows,
        "fronts": fronts,
        "shipped": {f: shipped[f] for f in config.families},
        "wall_s": time.monotonic() - started,
    }


def frontier_point(
    outcomes: Mapping[str, dict[str, Any]], series: Mapping[str, Any]
) -> dict[str, Any] | None:
    """One controller's point: noise torque of ``hold_noise`` against ``hold`` over the held
    window and the measured-angle Cartesian RMS of ``noise_low`` (None if a run is missing)."""
    from delta_studies.frontier import noise_torque_rms

    needed = ("noise_low", "hold_noise", "hold")
    if any(outcomes.get(n, {}).get("verdict") != "completed" for n in needed):
        return None
    a, b = series.get("hold_noise"), series.get("hold")
    if a is None or b is None or not np.array_equal(a["t"], b["t"]):
        return None
    start = outcomes["hold_noise"]["metrics"]["window_s"]
    return {
        "noise_torque_nm": noise_torque_rms(a["t"], a["command"], b["command"], start),
        "error_measured_mm": outcomes["noise_low"]["metrics"]["cartesian_rms_mm"],
    }


def place(point: Mapping[str, float], front: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Where ``point`` sits against a frontier in (noise torque, measured error): the error over
    the frontier's at its noise torque, the noise torque over the frontier's at its error
    (NaN outside the frontier's range), and whether some frontier point dominates it."""
    from delta_studies.frontier import interpolate

    pts = sorted({(r["noise_torque_nm"], r["error_measured_mm"]) for r in front})
    x, y = point["noise_torque_nm"], point["error_measured_mm"]
    out = {"error_ratio": math.nan, "noise_ratio": math.nan, "dominated": False}
    if not pts or not (x > 0 and y > 0):
        return out
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    if min(xs) <= x <= max(xs):
        out["error_ratio"] = float(y / interpolate(pts, np.array([x]))[0])
    if min(ys) <= y <= max(ys):
        flipped = sorted((b, a) for a, b in pts)
        out["noise_ratio"] = float(x / interpolate(flipped, np.array([y]))[0])
    out["dominated"] = any(a <= x and b <= y and (a < x or b < y) for a, b in pts)
    return out


# --------------------------------------------------------------------------- the runs


def _say(line: str) -> None:
    print(line, flush=True)


def _quiet_worker_logs() -> None:
    """On a local worker: no "Compute Failed" traceback for a failed run (it is reported with
    its verdict here; an existing cluster's logging is left alone)."""
    import logging

    logging.getLogger("distributed.worker").setLevel(logging.CRITICAL)


def _engine_say(line: str) -> None:
    if " done, " not in line:  # the engine's own progress: ours is per test
        _say(line)


class Progress:
    """One line per finished test: done of total, elapsed, expected remaining (by the tests'
    simulated durations plus :data:`OVERHEAD_S` each)."""

    def __init__(self, tasks: Sequence[RunTask], started: float | None = None) -> None:
        self.weights = {t.key: t.scenario.duration_s + OVERHEAD_S for t in tasks}
        self.total = len(tasks)
        self.done: list[tuple[str, ...]] = []
        self.started = time.monotonic() if started is None else started

    def line(self, key: tuple[str, ...], what: str, now: float | None = None) -> str:
        self.done.append(key)
        now = time.monotonic() if now is None else now
        elapsed = now - self.started
        done_w = sum(self.weights[k] for k in self.done)
        left_w = sum(w for k, w in self.weights.items() if k not in set(self.done))
        left = elapsed / done_w * left_w if done_w > 0 else math.nan
        return (
            f"[evaluate] {len(self.done)}/{self.total} {key[0]} {key[1]}: {what}  "
            f"[elapsed {elapsed:.0f} s, ~{left:.0f} s remaining]"
        )


def run_phase(
    tasks: Sequence[RunTask],
    on_result: Callable[[RunResult], None],
    scheduler: str | None,
    workers: int | None,
    serial: bool,
    retries: int,
) -> None:
    """The tasks on the engine (a local cluster, or ``scheduler``), or serially."""
    if not tasks:
        return
    if serial:
        run_serial(tasks, on_result, retries=retries)
        return
    with make_client(scheduler, workers, say=_engine_say) as client:
        if not (scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS")):
            client.run(_quiet_worker_logs)
        run_tasks(client, tasks, on_result, retries=retries, say=_engine_say)


def make_tasks(
    tests: Sequence[BenchTest], spec: ControllerSpec, out: Path, fetch: bool
) -> list[RunTask]:
    """One engine task per test for ``spec``, writing under OUT/runs/LABEL/TEST."""
    return [
        RunTask(
            key=(spec.label, test.name),
            scenario=test.scenario(),
            controller=spec.text(),
            run_dir=str((out / "runs" / spec.label / test.name).resolve()),
            fetch=fetch,
        )
        for test in tests
    ]


def describe(outcome: Mapping[str, Any], graded: Mapping[str, Any]) -> str:
    """A progress line's verdict: PASS with the Cartesian max, or FAIL and why."""
    m = outcome.get("metrics") or {}
    if graded["passed"]:
        rms, peak = m["cartesian_rms_mm"], m["cartesian_max_mm"]
        return f"PASS (Cartesian RMS {rms:.3g} mm, max {peak:.3g} mm)"
    if outcome["verdict"] != "completed":
        failure = str(outcome.get("failure", "")).split(" (attempt ")[0]
        return f"FAIL {outcome['verdict']} ({failure[:200]})"
    parts = []
    for c in graded["checks"]:
        if not c["passed"]:
            value = c["value"] if isinstance(c["value"], str) else f"{c['value']:.3g}"
            parts.append(f"{c['check']} {value} {c['unit']} > {c['limit']}".replace("  ", " "))
    return "FAIL " + "; ".join(parts)


def _baseline_plan(
    base_specs: Sequence[ControllerSpec],
    tests: Sequence[BenchTest],
    out: Path,
    cache: BaselineCache | None,
    refresh: bool,
    fetch: bool,
) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]], dict[str, str], list[RunTask]]:
    """Per baseline: its cached outcomes and series, where they come from, and the tasks of the
    tests not in the cache (all of them with ``refresh`` or no cache)."""
    outcomes: dict[str, dict[str, Any]] = {}
    series: dict[str, dict[str, Any]] = {}
    source: dict[str, str] = {}
    tasks: list[RunTask] = []
    for base in base_specs:
        outcomes[base.label], series[base.label] = {}, {}
        missing = []
        for test in tests:
            outcome, kept = (
                ({}, None) if (refresh or cache is None) else cache.get(base.label, test.name)
            )
            if outcome:
                outcomes[base.label][test.name] = outcome
                series[base.label][test.name] = kept
            else:
                missing.append(test)
        source[base.label] = (
            "cache"
            if not missing
            else "computed"
            if len(missing) == len(tests)
            else "cache+computed"
        )
        tasks += make_tasks(missing, base, out, fetch)
    return outcomes, series, source, tasks


def _announce(
    spec: ControllerSpec,
    tests: Sequence[BenchTest],
    tasks: Sequence[RunTask],
    cache: BaselineCache | None,
    base_specs: Sequence[ControllerSpec],
    out: Path,
) -> None:
    """Say what the suite runs: the tests, the baselines not cached, the graph runs."""
    baseline_runs = sum(1 for t in tasks if t.key[0] != spec.label)
    _say(
        f"[evaluate] suite {SUITE_ID}: {len(tests)} tests for {spec.label}"
        + (
            f", plus {baseline_runs} baseline runs not in the cache ({cache.dir})"
            if baseline_runs and cache is not None
            else f", baselines from the cache ({cache.dir})"
            if cache is not None and base_specs
            else ""
        )
        + f"; {len(tasks)} graph runs into {out}"
    )


def _result_handler(
    spec: ControllerSpec,
    by_name: Mapping[str, BenchTest],
    limits: Limits,
    outcomes: dict[str, dict[str, Any]],
    series: dict[str, dict[str, Any]],
    cache: BaselineCache | None,
    progress: Progress,
) -> Callable[[RunResult], None]:
    """What each finished run does: its outcome and series kept (a baseline's cached too), and
    its progress line said."""

    def on_result(result: RunResult) -> None:
        label, name = result.key
        test = by_name[name]
        outcome, kept = outcome_of(test, result, limits)
        outcomes[label][name] = outcome
        series[label][name] = kept
        graded = grade(test, outcome, limits)
        if label != spec.label and cache is not None:
            cache.put(label, name, outcome, kept)
        _say(progress.line(result.key, describe(outcome, graded)))

    return on_result


def _suite_frontier(
    by_name: Mapping[str, BenchTest],
    tests: Sequence[BenchTest],
    cache: BaselineCache | None,
    refresh: bool,
) -> dict[str, Any] | None:
    """The offline frontier (from the cache, else computed and cached), when the suite has the
    tests that place a controller on it (noise_low, hold_noise, hold); else None."""
    frontier: dict[str, Any] | None = None
    if all(n in by_name for n in ("noise_low", "hold_noise", "hold")):
        frontier = (cache.frontier() if cache is not None and not refresh else None) or None
        if frontier is None:
            frontier = number(offline_frontier(tests, _say))
            if cache is not None:
                cache.put_frontier(frontier)
    return frontier


def _placements(
    frontier: Mapping[str, Any] | None, points: Mapping[str, Any]
) -> dict[str, dict[str, Any]]:
    """Per controller with a point, its place against each family's frontier."""
    placement = {}
    if frontier is not None:
        for label, point in points.items():
            if point is not None:
                placement[label] = {
                    family: place(point, frontier["fronts"][family])
                    for family in frontier["fronts"]
                }
    return placement


def evaluate_suite(
    spec: ControllerSpec,
    tests: Sequence[BenchTest],
    out: Path,
    cache: BaselineCache | None,
    baselines: Sequence[str],
    scheduler: str | None = None,
    workers: int | None = None,
    serial: bool = False,
    fetch: bool = False,
    retries: int = 1,
    refresh: bool = False,
) -> dict[str, Any]:
    """Run the suite for ``spec`` (and the baselines not cached) and grade everything.

    Returns the mapping ``scorecard.json`` holds (``write_report`` writes it): the suite, the
    controllers, per test each controller's outcome and grade, the frontier, timings.
    """
    limits = robot_limits()
    started = time.monotonic()
    by_name = {t.name: t for t in tests}
    base_specs = [ControllerSpec.parse(b) for b in baselines]
    tasks = make_tasks(tests, spec, out, fetch)
    outcomes, series, source, base_tasks = _baseline_plan(
        base_specs, tests, out, cache, refresh, fetch
    )
    tasks += base_tasks
    outcomes[spec.label], series[spec.label] = {}, {}
    source[spec.label] = "run"
    lockstep = [t for t in tasks if t.scenario.mode != "realtime"]
    realtime = [t for t in tasks if t.scenario.mode == "realtime"]
    _announce(spec, tests, tasks, cache, base_specs, out)
    progress = Progress(tasks, started)
    on_result = _result_handler(spec, by_name, limits, outcomes, series, cache, progress)
    run_phase(lockstep, on_result, scheduler, workers, serial, retries)
    if realtime:
        _say(f"[evaluate] {len(realtime)} realtime runs, one at a time")
        run_phase(realtime, on_result, scheduler, 1, serial, retries)
    graph_s = time.monotonic() - started

    frontier = _suite_frontier(by_name, tests, cache, refresh)
    labels = [spec.label, *[b.label for b in base_specs]]
    for label in labels:
        add_rejection(tests, outcomes[label], series[label])
    grades = {
        label: {name: grade(by_name[name], outcomes[label][name], limits) for name in by_name}
        for label in labels
        if all(name in outcomes[label] for name in by_name)
    }
    points = {label: frontier_point(outcomes[label], series[label]) for label in labels}
    placement = _placements(frontier, points)
    passed = suite_passed(grades.get(spec.label, {}))
    return {
        "suite": bench_suite.definition(tests, limits),
        "suite_id": SUITE_ID,
        "code_version": cache.version if cache is not None else None,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "host": socket.gethostname(),
        "controller": {"label": spec.label, "command": spec.command or spec.label},
        "labels": labels,
        "baseline_source": source,
        "cache_dir": str(cache.dir) if cache is not None else None,
        "tests": {
            name: {
                "definition": by_name[name].to_dict(),
                "results": {
                    label: {
                        **outcomes[label].get(name, {}),
                        "grade": grades.get(label, {}).get(name),
                    }
                    for label in labels
                },
            }
            for name in by_name
        },
        "passed": {label: suite_passed(g) for label, g in grades.items()},
        "suite_passed": passed,
        "exit_code": 0 if passed else EXIT_SUITE_FAILED,
        "frontier": {"points": points, "placement": placement, **(frontier or {})},
        "timings": {"graph_s": graph_s, "total_s": time.monotonic() - started},
        "_series": series,
    }


# --------------------------------------------------------------------------- command line


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def parse_args(argv: Sequence[str] | None) -> tuple[argparse.Namespace, argparse.ArgumentParser]:
    parser = argparse.ArgumentParser(
        prog="scripts/evaluate",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--controller-command",
        required=True,
        metavar="CMD",
        help="your controller, started per joint ({joint}) or once for all ({joints}); "
        "docs/controller_interface.md",
    )
    parser.add_argument(
        "--controller-label", metavar="NAME", help="its label (default: its program)"
    )
    parser.add_argument("--out", type=Path, help="output directory (default runs/evaluate-TIME)")
    parser.add_argument(
        "--tests",
        help="only these tests, comma-separated (a disturbed test brings its undisturbed pair); "
        "the suite's: " + ",".join(t.name for t in suite_tests(realtime=True)),
    )
    parser.add_argument(
        "--quick", action="store_true", help=f"only {','.join(QUICK_TESTS)} (and their pairs)"
    )
    parser.add_argument("--realtime", action="store_true", help="the 1 kHz realtime tests too")
    parser.add_argument(
        "--cache",
        type=Path,
        help="baseline cache directory (default: ~/.cache/delta_ladrc/evaluate)",
    )
    parser.add_argument(
        "--refresh-baselines",
        action="store_true",
        help="recompute LADRC and PID, not from the cache",
    )
    parser.add_argument(
        "--baselines",
        default=",".join(BASELINES),
        help="controllers graded beside yours: ladrc,pid (default) or none",
    )
    add_cluster_arguments(parser, "one per two cores, at least 2 where there are two")
    parser.add_argument("--serial", action="store_true", help="one run after another, no Dask")
    parser.add_argument(
        "--fetch-bags",
        action="store_true",
        help="run in each worker's scratch space and bring the bags back into --out",
    )
    parser.add_argument(
        "--retries", type=int, choices=(0, 1), default=1, help="runs of a failed test again (1)"
    )
    return parser.parse_args(argv), parser


def main(argv: Sequence[str] | None = None) -> int:
    args, parser = parse_args(argv)
    try:
        spec = ControllerSpec.parse(args.controller_command, label=args.controller_label)
    except USER_ERRORS as error:
        parser.error(str(error))
    if spec.kind != "command":
        parser.error("--controller-command: give a command (ours are the baselines)")
    baselines = [] if args.baselines == "none" else [b for b in args.baselines.split(",") if b]
    if any(b not in BASELINES for b in baselines):
        parser.error(f"--baselines: choose from {','.join(BASELINES)} or none")
    names = [n for n in (args.tests or "").split(",") if n] or (
        list(QUICK_TESTS) if args.quick else None
    )
    try:
        tests = bench_suite.select(suite_tests(realtime=args.realtime or bool(names)), names)
    except ValueError as error:
        parser.error(str(error))
    if not args.realtime and not names:
        tests = [t for t in tests if t.mode != "realtime"]
    out = args.out or Path("runs") / f"evaluate-{time.strftime('%Y%m%dT%H%M%S')}"
    started = time.monotonic()
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        out.mkdir(parents=True, exist_ok=True)
        limits = robot_limits()
        cache = BaselineCache(args.cache or default_cache(), code_version(tests, limits))
        card = evaluate_suite(
            spec,
            tests,
            out,
            cache,
            baselines,
            scheduler=args.scheduler,
            workers=args.workers,
            serial=args.serial,
            fetch=args.fetch_bags,
            retries=args.retries,
            refresh=args.refresh_baselines,
        )
    except KeyboardInterrupt:
        print("[evaluate] interrupted: remaining runs cancelled", flush=True)
        return 130
    except USER_ERRORS as error:
        print(f"[evaluate] refused: {error}", file=sys.stderr)
        return 2
    from delta_studies.evaluate_report import write_report

    card["command"] = "scripts/evaluate " + " ".join(
        _quote(a) for a in (sys.argv[1:] if argv is None else list(argv))
    )
    card["timings"]["wall_s"] = time.monotonic() - started
    paths = write_report(card, out)
    print(paths["table"])
    user = card["tests"]
    failed = [
        n
        for n, t in user.items()
        if not (t["results"][spec.label].get("grade") or {}).get("passed")
    ]
    print(
        f"[evaluate] {SUITE_ID}: {spec.label} "
        + (
            "PASSED every test"
            if card["suite_passed"]
            else f"FAILED {len(failed)}/{len(user)}: {', '.join(failed)}"
        )
    )
    print(f"[evaluate] report: {paths['report']}; scorecard: {paths['scorecard']}")
    print(f"[evaluate] wall {card['timings']['wall_s']:.1f} s", flush=True)
    return card["exit_code"]


def _quote(text: str) -> str:
    import shlex

    return shlex.quote(text)


if __name__ == "__main__":
    sys.exit(main())
