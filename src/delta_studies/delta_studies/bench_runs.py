"""One graph run of the evaluation bench read back: its verdict, metrics and series.

``outcome_of`` turns a finished engine run (``delta_studies.engine.RunResult``) of a test of
``delta_studies.bench_suite`` into what the scorecard holds for it: the verdict the run ended
with (``classify_failure``), the metrics of its bag over the test's window (``bench_metrics``:
``delta_analysis.metrics``, the divergence verdict of ``delta_studies.cases``, the step
response and realtime timing of ``delta_analysis.grading``) and the series the report draws;
``add_rejection`` adds the disturbance-rejection ratio of each disturbed test against its pair.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from delta_analysis.grading import disturbance_rejection, realtime_timing, step_recovery
from delta_analysis.metrics import RunSeries, tracking_metrics
from delta_analysis.runs import DEFAULT_SETTLE_S, load_bag_run
from delta_protocol.exit_codes import EXIT_MEANINGS
from delta_sim.disturbance import disturbance_from_config
from delta_studies.bench_suite import (
    PRE_STEP_WINDOW_S,
    STEP_AMPLITUDE_NM,
    STEP_START_S,
    BenchTest,
    Limits,
)
from delta_studies.cases import divergence_verdict
from delta_studies.engine import RunResult


def classify_failure(failure: str) -> str:
    """The verdict a failed run ended with, from the engine's failure text: ``crash`` (a
    controller process exited with a non-zero code), ``stopped_early``, the plant's own
    verdicts (``stale_command``, ``wrong_stamp``, ``invalid``, ``intruder``,
    ``step_timeout``), ``timeout`` (the run's wall-time limit), ``recording_incomplete``,
    ``interrupted`` or ``failed``."""
    text = failure or ""
    for word, verdict in (
        ("interrupted", "interrupted"),
        ("recording incomplete", "recording_incomplete"),
        ("run exceeded", "timeout"),
    ):
        if word in text:
            return verdict
    if "controller exited with code" in text or "controllers exited with code" in text:
        return "crash"  # the cause, whatever the plant then said (participant_left)
    if "plant exited with code" in text:
        code = text.split("plant exited with code", 1)[1].split()[0].rstrip(":,")
        with contextlib.suppress(ValueError):
            meaning = EXIT_MEANINGS.get(int(code), "")
            name = meaning.split(" ", 1)[0]
            if int(code) not in (0, 1) and name:
                return name
        if "timeout" in text:
            return "step_timeout"
        return "failed"
    if "stopped early" in text:
        return "stopped_early"
    if "timeout" in text:
        return "step_timeout"
    return "failed"


def run_series(run: Any) -> dict[str, np.ndarray]:
    """What a report keeps of a recorded run: t, q, q_ref, qd_ref and the command."""
    return {
        "t": np.asarray(run.t),
        "q": np.asarray(run.q),
        "q_ref": np.asarray(run.q_ref),
        "qd_ref": np.asarray(run.qd_ref),
        "command": np.asarray(run.command),
    }


def _bag_of(run_dir: str) -> Path | None:
    """The bag directory under a failed attempt's directory (None if none)."""
    if not run_dir or ":" in run_dir.split("/", 1)[0]:
        return None
    found = sorted(Path(run_dir).glob("*/metadata.yaml")) + sorted(Path(run_dir).glob("*/*.mcap"))
    return found[0].parent if found else None


def bench_metrics(
    test: BenchTest, run: Any, limits: Limits, settle_s: float | None = None
) -> dict[str, Any]:
    """The metrics of a recorded run of ``test`` (``delta_analysis.metrics`` over the test's
    window, the divergence verdict, the step response, the realtime loop timing)."""
    if settle_s is None:
        entry = run.info.entry_time_s
        settle_s = test.window_s if test.window_s is not None else entry
        settle_s = DEFAULT_SETTLE_S if settle_s is None else settle_s
    metrics = tracking_metrics(
        RunSeries(run.t, run.q, run.q_ref, run.command),
        run.info.kinematics,
        limits.torque_limit_nm,
        settle_s,
    )
    metrics.pop("per_joint", None)
    loop = SimpleNamespace(t=run.t, q=run.q, q_ref=run.q_ref, command=run.command, faults=[])
    diverged, reason, indicators = divergence_verdict(loop, limits.torque_limit_nm, settle_s)
    metrics.update(divergence=reason, window_s=float(settle_s))
    metrics["last_second_rms_mrad"] = indicators["last_rms_mrad"]
    if test.kind == "step":
        step = step_recovery(
            run.t,
            run.q_ref - run.q,
            STEP_START_S,
            limits.recovery_band_mrad * 1e-3,
            PRE_STEP_WINDOW_S,
        )
        metrics.update(step)
        metrics["step_peak_mrad_per_nm"] = step["peak_deviation_mrad"] / STEP_AMPLITUDE_NM
    if test.mode == "realtime":
        metrics.update(realtime_timing(run.plant_timing))
        if run.timing is not None:
            timing = run.timing.to_dict()
            metrics["late_steps"] = timing.get("late_steps")
            metrics["on_time_fraction"] = timing.get("on_time_fraction")
    return metrics


def host_floor(run_dir: str | Path) -> dict[str, float | None]:
    """What the bring-up measured of the host before a realtime run (``host.json`` in its run
    directory): the bare round trip's deadline-miss rate and median at the same period, and the
    CPU stolen during the run; None where it was not measured."""
    try:
        host = json.loads((Path(run_dir) / "host.json").read_text())
    except (OSError, ValueError):
        host = {}
    floor = host.get("floor") or {}
    return {
        "floor_miss_rate": floor.get("miss_rate"),
        "floor_rtt_median_us": floor.get("rtt_median_us"),
        "steal_fraction": host.get("steal_fraction_during_run"),
    }


def outcome_of(
    test: BenchTest, result: RunResult, limits: Limits
) -> tuple[dict[str, Any], dict[str, np.ndarray] | None]:
    """(outcome, series) of one finished run: its verdict, failure text, metrics (completed
    runs) and, where a bag could be read (a failed run's too, up to where it ended), its
    series."""
    outcome: dict[str, Any] = {
        "verdict": "completed" if result.ok else classify_failure(result.failure),
        "failure": result.failure,
        "wall_s": result.wall_s,
        "host": result.host,
        "attempt": result.attempt,
        "run_dir": result.run_dir,
        "bag": result.bag,
    }
    series = None
    if result.ok:
        try:
            run = load_bag_run(result.bag, label=test.name)
        except Exception as error:  # a bag that cannot be read: a failed test
            outcome.update(verdict="unreadable_bag", failure=f"{type(error).__name__}: {error}")
            return outcome, None
        if run.incomplete:
            outcome.update(verdict="recording_incomplete", failure=run.missing or run.ended_early)
        outcome["metrics"] = bench_metrics(test, run, limits)
        if test.mode == "realtime":
            outcome["metrics"].update(host_floor(result.run_dir))
        series = run_series(run)
    else:
        bag = _bag_of(result.run_dir)
        if bag is not None:
            with contextlib.suppress(Exception):  # a partial bag is a bonus, not a need
                series = run_series(load_bag_run(bag, label=test.name, salvage=True))
        outcome["logs"] = result.logs[-4000:]
    return outcome, series


def add_rejection(
    tests: Sequence[BenchTest],
    outcomes: Mapping[str, dict[str, Any]],
    series: Mapping[str, Mapping[str, np.ndarray] | None],
) -> None:
    """Put the disturbance-rejection ratio (``delta_analysis.grading``) into the metrics of
    every completed disturbed test whose undisturbed pair completed too, in place."""
    for test in tests:
        pair = test.pair
        if pair is None or pair not in outcomes:
            continue
        a, b = series.get(test.name), series.get(pair)
        m = outcomes[test.name].get("metrics")
        if a is None or b is None or m is None or outcomes[pair].get("verdict") != "completed":
            continue
        if len(a["t"]) != len(b["t"]) or not np.array_equal(a["t"], b["t"]):
            continue
        d = disturbance_from_config(test.disturbance).torque_many(a["t"])
        m.update(disturbance_rejection(a["t"], a["q"], b["q"], d, m["window_s"]))
