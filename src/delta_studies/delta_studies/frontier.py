"""Pareto frontiers of tracking error against noise torque: LADRC and PID (studies frontier).

Every run is the offline twin of the node graph (``delta_studies.studies.simulate_case``) with a
seeded joint-angle sensor: Gaussian noise of std sigma, then a quantizer of step q
(:class:`FrontierConfig`). Per tuning (:func:`tuning_cases`):

- tracking run (the scenario, sensor on, over t >= T_e, the entry time): Cartesian RMS error
  e = rms |FK(q_ref) - FK(q)| of the true joints [mm], peak and RMS |u| [N m], time at the
  torque limit [s], and the verdict of ``studies.divergence_verdict``;
- noise-only run (reference held at the tracking trajectory's start pose, disturbance off, same
  sensor and seed) and its perfect-sensor twin, whose commands u and u* give the noise torque

      T_n = sqrt( mean over k with t_k >= T_e, joints i, of (u_k,i - u*_k,i)^2 )   [N m]

Tunings: LADRC over w_c x w_o/w_c; PID matched at w_c (``PidParams.matched``) over w_c x its
derivative-filter pole p = 1/Tf - 3 w_c as a multiple of w_c, with the feedforward (``pid``) and
without it (``pid_plain``). Stable: the noise-only run bounded and the tracking run bounded or
only "error large" (``TRACKING_BOUNDED``). A frontier (:func:`pareto_front`) is the set of stable
tunings that no other has both T_n' <= T_n and e' <= e, one strictly smaller.
:func:`compare_frontiers`: over the common range of T_n of two frontiers, at ``samples``
log-spaced values, the log-log interpolated ratio e_LADRC / e_PID at equal noise torque (and the
noise-torque ratio at equal error over the common range of e); ``frontier_ratio`` is its median
against ``pid``. The comparison is repeated under each model error (``MODEL_ERRORS``: the
frontier tunings re-run) and :func:`graph_checks` re-runs frontier points through the node graph.

The method in full and the measured frontiers: docs/results.md, "The fair comparison as a
frontier".
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import sys
import time
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from delta_analysis.metrics import RunSeries, tracking_metrics
from delta_analysis.plotting import fmt
from delta_analysis.report import analyse_run
from delta_analysis.runs import Run, load_bag_run
from delta_analysis.study_figures import plot_frontier
from delta_bringup.compose import (
    PLANT,
    TRAJECTORY,
    load_controller_blocks,
    node_parameters,
)
from delta_bringup.errors import USER_ERRORS
from delta_bringup.scenario import ModelError, load_scenario
from delta_ladrc.pid import PidParams
from delta_ladrc.tuning import loop_margins, loop_transfer_function
from delta_sim.kinematics import DeltaKinematics
from delta_sim.plant_setup import JOINTS
from delta_studies.cases import (
    DEFAULT_SCENARIO,
    Mapper,
    StudyCase,
    case_parameters,
    case_scenario,
    case_summary,
    load_summary,
    number,
    run_cases,
    simulate_case,
)
from delta_studies.engine import (
    BatchMap,
    RunResult,
    RunTask,
    add_cluster_arguments,
    make_client,
    run_in_order,
)
from delta_studies.errors import StudyError
from delta_trajectory.reference_setup import build_reference

FAMILIES = ("ladrc", "pid", "pid_plain")
FAMILY_LABELS = {
    "ladrc": "LADRC (+ rddot)",
    "pid": "PID, feedforward",
    "pid_plain": "PID, plain",
}
MODEL_ERRORS = (
    ("payload+100%", ModelError(payload_scale=2.0)),
    ("b0-50%", ModelError(b0_scale=0.5)),
)
SAMPLES = 200  # log-spaced abscissae of a comparison
# Tracking verdicts (studies.divergence_verdict) of a stable loop: "error large" is a size
# threshold (joint RMS > 50 mrad over the last second), which plain PID at low w_c passes by
# lagging the figure-8, not by diverging; the noise-only run (held reference) must be bounded.
TRACKING_BOUNDED = ("bounded", "error large")
PID_DEFAULT_FILTER_RATIO = 7.0  # p/w_c of Tf = 1/(10 w_c), controllers.yaml's 0 with matched


# --------------------------------------------------------------------------- tunings


@dataclass(frozen=True)
class Tuning:
    """One tuning of one controller family."""

    family: str  # ladrc | pid (with feedforward) | pid_plain
    controller_bandwidth_rad_s: float  # w_c [rad/s], > 0
    ratio: float  # LADRC: w_o / w_c; PID: filter pole p / w_c [-], > 0

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise StudyError(f"tuning.family must be one of {FAMILIES}, got {self.family!r}")
        for name in ("controller_bandwidth_rad_s", "ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise StudyError(f"tuning.{name} must be finite and > 0, got {value!r}")

    @property
    def controller(self) -> str:
        return "ladrc" if self.family == "ladrc" else "pid"

    @property
    def observer_bandwidth_rad_s(self) -> float:
        """w_o [rad/s] (LADRC); PID: the unused default 5 w_c."""
        scale = self.ratio if self.family == "ladrc" else 5.0
        return scale * self.controller_bandwidth_rad_s

    @property
    def derivative_filter_time_s(self) -> float:
        """PID: Tf = 1 / ((3 + p/w_c) w_c) [s]; LADRC: NaN."""
        if self.family == "ladrc":
            return math.nan
        return 1.0 / ((3.0 + self.ratio) * self.controller_bandwidth_rad_s)

    def overrides(self) -> tuple[tuple[str, Any], ...]:
        """Controller parameters beyond w_c and w_o (delta_ladrc.factory names)."""
        if self.family == "ladrc":
            return (("acceleration_feedforward", True),)
        feedforward = self.family == "pid"
        return (
            ("pid_tuning", "matched"),
            ("pid_derivative_filter_time_s", self.derivative_filter_time_s),
            ("pid_velocity_feedforward", feedforward),
            ("pid_acceleration_feedforward", feedforward),
        )

    @property
    def label(self) -> str:
        knob = "w_o/w_c" if self.family == "ladrc" else "p/w_c"
        return f"{self.family} w_c {self.controller_bandwidth_rad_s:g} {knob} {self.ratio:g}"

    def key(self) -> tuple[str, float, float]:
        return (self.family, self.controller_bandwidth_rad_s, self.ratio)


def peak_sensitivity(tuning: Tuning) -> float:
    """Ms = max |1 / (1 + L(jw))| of the tuning's continuous nominal loop [-].

    L = C P with P = b0 / s^2 (the nominal joint) and C the feedback part of the controller:
    LADRC's equivalent C(s) of docs/model.md 5 (continuous gains), PID's kp + ki/s +
    kd s/(Tf s + 1) (matched gains; D acts on the measurement in both PID forms). C scales with
    1/b0, so Ms depends on the tuning alone. No sampling, no delay: a robustness reading the
    frontier (which prices noise, not margins) leaves out.
    """
    wc = tuning.controller_bandwidth_rad_s
    if tuning.family == "ladrc":
        num, den = loop_transfer_function(wc, tuning.observer_bandwidth_rad_s, 1.0, 1.0)
    else:
        tf = tuning.derivative_filter_time_s
        pid = PidParams.matched(wc, 1.0, derivative_filter_time_s=tf)
        kp, ki, kd = pid.kp_nm_rad, pid.ki_nm_rad_s, pid.kd_nm_s_rad
        num = np.array([kp * tf + kd, kp + ki * tf, ki])
        den = np.polymul([tf, 1.0, 0.0], [1.0, 0.0, 0.0])
    return float(loop_margins(num, den).peak_sensitivity)


def shipped_tunings(scenario_path: str | Path = DEFAULT_SCENARIO) -> dict[str, Tuning]:
    """The shipped tuning of each family, from the scenario's controllers.yaml (joint 1)."""
    scenario = load_scenario(scenario_path)
    block = load_controller_blocks(scenario.config_path("controllers_config"))[JOINTS[0]]
    wc = float(block["controller_bandwidth_rad_s"])
    wo = float(block["observer_bandwidth_rad_s"])
    tf = float(block.get("pid_derivative_filter_time_s", 0.0))
    p_ratio = PID_DEFAULT_FILTER_RATIO if tf == 0.0 else 1.0 / (tf * wc) - 3.0
    return {
        "ladrc": Tuning("ladrc", wc, wo / wc),
        "pid": Tuning("pid", wc, p_ratio),
        "pid_plain": Tuning("pid_plain", wc, p_ratio),
    }


# --------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class FrontierConfig:
    """The tuning grids, the sensor and the runs of the frontier study."""

    controller_bandwidths_rad_s: tuple[float, ...] = (10, 14, 20, 28, 40, 56, 80, 113, 160)
    # LADRC w_o / w_c [-] and PID p / w_c [-]: wide enough that the frontier leaves the grid's
    # edge of the second knob (a frontier along the edge says the grid, not the controller,
    # ends there)
    observer_ratios: tuple[float, ...] = (0.5, 0.7, 1, 1.5, 2, 3, 4, 5, 7, 10)
    filter_pole_ratios: tuple[float, ...] = (0.1, 0.25, 0.5, 1, 2, 4, 7, 15, 30)
    families: tuple[str, ...] = FAMILIES
    noise_std_rad: float = 20e-6  # rad, >= 0 (the bandwidth sweep's)
    quantization_rad: float = 2.0 * math.pi / 2**20  # rad, >= 0: a 20-bit encoder on the arm
    sensor_seed: int = 7  # one noise sequence for every run (common random numbers)
    duration_s: float = 5.0  # tracking run [s]
    noise_duration_s: float = 3.0  # noise-only run [s], > T_e + 1 s
    noise_trajectory: str = "hold"  # held reference of the noise-only run
    model_errors: tuple[tuple[str, ModelError], ...] = MODEL_ERRORS
    scenario_path: str = str(DEFAULT_SCENARIO)

    def __post_init__(self) -> None:
        for name in ("controller_bandwidths_rad_s", "observer_ratios", "filter_pole_ratios"):
            values = getattr(self, name)
            if not values or not all(math.isfinite(v) and v > 0 for v in values):
                raise StudyError(f"frontier.{name}: give finite values > 0, got {values!r}")
        bad = [f for f in self.families if f not in FAMILIES]
        if bad or not self.families:
            raise StudyError(f"frontier.families must be from {FAMILIES}, got {self.families!r}")
        for name in ("noise_std_rad", "quantization_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise StudyError(f"frontier.{name} must be finite and >= 0, got {value!r}")
        if self.noise_std_rad == 0.0 and self.quantization_rad == 0.0:
            raise StudyError("frontier: a perfect sensor has no noise torque; give noise or q")

    def tunings(self) -> list[Tuning]:
        """The grid of every family, plus the shipped tunings if the grid misses them."""
        out = []
        for family in self.families:
            ratios = self.observer_ratios if family == "ladrc" else self.filter_pole_ratios
            out += [
                Tuning(family, float(wc), float(r))
                for r in ratios
                for wc in self.controller_bandwidths_rad_s
            ]
        keys = {t.key() for t in out}
        shipped = shipped_tunings(self.scenario_path)
        out += [shipped[f] for f in self.families if shipped[f].key() not in keys]
        return out


def quick_config(**overrides: Any) -> FrontierConfig:
    """A small grid and short runs (``--quick``, tests)."""
    values: dict[str, Any] = dict(
        controller_bandwidths_rad_s=(14.0, 28.0, 56.0, 113.0),
        observer_ratios=(3.0, 5.0, 10.0),
        filter_pole_ratios=(1.0, 7.0, 30.0),
        duration_s=3.0,
        noise_duration_s=2.5,
    )
    values.update(overrides)
    return FrontierConfig(**values)


def tuning_cases(
    tuning: Tuning, config: FrontierConfig, model_error: ModelError | None = None
) -> tuple[StudyCase, StudyCase]:
    """(tracking run, noise-only run with its perfect-sensor twin) of a tuning."""
    error = model_error or ModelError()
    scenario = load_scenario(config.scenario_path)
    payload = None if error.payload_scale == 1.0 else scenario.payload_kg * error.payload_scale
    common = dict(
        controller=tuning.controller,
        controller_bandwidth_rad_s=tuning.controller_bandwidth_rad_s,
        observer_bandwidth_rad_s=tuning.observer_bandwidth_rad_s,
        b0_scale=error.b0_scale,
        payload_kg=payload,
        noise_std_rad=config.noise_std_rad,
        quantization_rad=config.quantization_rad,
        sensor_seed=config.sensor_seed,
        scenario_path=config.scenario_path,
        controller_overrides=tuning.overrides(),
    )
    tracking = StudyCase(duration_s=config.duration_s, **common)
    noise = StudyCase(
        duration_s=config.noise_duration_s,
        trajectory=config.noise_trajectory,
        disturbance_on=False,
        noise_free_twin=True,
        window_start_s=entry_time(config.scenario_path),
        **common,
    )
    return tracking, noise


@functools.lru_cache(maxsize=8)
def entry_time(scenario_path: str | Path) -> float:
    """T_e of the scenario's trajectory [s]: both runs' metrics windows start there."""
    parameters = node_parameters(load_scenario(scenario_path), check_feasibility=False)
    return float(build_reference(parameters[TRAJECTORY], check=False).reference.entry_time_s)


def check_held_pose(config: FrontierConfig) -> None:
    """Refuse a noise-only trajectory that does not hold the tracking trajectory's start pose
    (the noise torque is measured there), checked every 0.1 s of the noise-only run."""
    tracking, noise = tuning_cases(Tuning("ladrc", 40.0, 5.0), config)
    start = build_reference(case_parameters(tracking)[TRAJECTORY], check=False).reference
    held = build_reference(case_parameters(noise)[TRAJECTORY], check=False).reference
    q_start = np.asarray(start.sample(0.0)[0])
    for t in np.arange(0.0, noise.duration_s + 1e-9, 0.1):
        q, qd, qdd = (np.asarray(v) for v in held.sample(float(t)))
        if not (np.allclose(q, q_start, rtol=0, atol=1e-9) and not np.any(qd) and not np.any(qdd)):
            raise StudyError(
                f"frontier.noise_trajectory {config.noise_trajectory!r} must hold the start "
                f"pose {np.round(q_start, 6).tolist()} rad of the scenario's trajectory; at "
                f"t = {t:g} s it is at {np.round(q, 6).tolist()} rad"
            )


def run_frontier_case(case: StudyCase) -> dict[str, Any]:
    """``studies.case_summary`` plus the Cartesian RMS error of the measured angles
    (``cartesian_rms_measured_mm``: what a bag of the node graph shows)."""
    run = simulate_case(case)
    out = case_summary(run)
    r = run.result
    out["cartesian_rms_measured_mm"] = tracking_metrics(
        RunSeries(r.t, r.measured, r.q_ref, r.command),
        DeltaKinematics(run.robot),
        run.torque_limit_nm,
        run.settle_s,
    )["cartesian_rms_mm"]
    return out


def tuning_row(tuning: Tuning, tracking: dict[str, Any], noise: dict[str, Any]) -> dict[str, Any]:
    """One tuning's numbers (JSON-ready)."""
    stable = tracking["verdict"] in TRACKING_BOUNDED and noise["verdict"] == "bounded"
    return {
        "family": tuning.family,
        "w_c_rad_s": tuning.controller_bandwidth_rad_s,
        "ratio": tuning.ratio,
        "w_o_rad_s": tuning.observer_bandwidth_rad_s if tuning.family == "ladrc" else None,
        "tf_s": None if tuning.family == "ladrc" else tuning.derivative_filter_time_s,
        "error_mm": tracking["cartesian_rms_mm"],
        "error_max_mm": tracking["cartesian_max_mm"],
        "error_measured_mm": tracking["cartesian_rms_measured_mm"],
        "noise_torque_nm": noise["noise_torque_rms_nm"],
        "torque_rms_nm": tracking["torque_rms_nm"],
        "torque_peak_nm": tracking["torque_peak_nm"],
        "saturation_time_s": tracking["saturation_time_s"],
        "noise_saturation_time_s": noise["saturation_time_s"],
        "noise_torque_peak_nm": noise["torque_peak_nm"],
        "verdict": tracking["verdict"],
        "noise_verdict": noise["verdict"],
        "stable": bool(stable),
        "peak_sensitivity": peak_sensitivity(tuning),
        "faults": tracking["faults"] + noise["faults"],
    }


def evaluate(
    tunings: Sequence[Tuning],
    config: FrontierConfig,
    model_error: ModelError | None = None,
    processes: int = 2,
    mapper: Mapper | None = None,
) -> list[dict[str, Any]]:
    """Both runs of every tuning (through ``mapper``, else on a local cluster of ``processes``
    workers, 1: in this process; ``studies.run_cases``); one :func:`tuning_row` each."""
    cases = [c for t in tunings for c in tuning_cases(t, config, model_error)]
    summaries = run_cases(cases, processes, runner=run_frontier_case, mapper=mapper)
    return [tuning_row(t, summaries[2 * i], summaries[2 * i + 1]) for i, t in enumerate(tunings)]


def row_tuning(row: dict[str, Any]) -> Tuning:
    return Tuning(row["family"], row["w_c_rad_s"], row["ratio"])


# --------------------------------------------------------------------------- frontier maths


def pareto_front(x: Sequence[float], y: Sequence[float]) -> np.ndarray:
    """Indices of the non-dominated points of the cloud (x_i, y_i), both to be minimised.

    Point j dominates i when x_j <= x_i and y_j <= y_i with at least one strict. Exact
    duplicates do not dominate each other: all copies of a non-dominated point are returned.
    Points with a non-finite coordinate take no part. Indices come sorted by x, then y, then
    index (O(n log n): one sweep in x order keeping the running minimum of y).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise StudyError(
            f"pareto_front: x and y must be 1-D of one length, got {x.shape}, {y.shape}"
        )
    ok = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
    order = ok[np.lexsort((ok, y[ok], x[ok]))]
    front: list[int] = []
    best = math.inf
    last: tuple[float, float] | None = None
    for i in order:
        point = (float(x[i]), float(y[i]))
        if point[1] < best:
            front.append(int(i))
            best, last = point[1], point
        elif point == last:
            front.append(int(i))
    return np.array(front, dtype=int)


def frontier_rows(rows: Sequence[dict[str, Any]], family: str) -> list[dict[str, Any]]:
    """The frontier of one family's stable rows, sorted by noise torque."""
    own = [r for r in rows if r["family"] == family and r["stable"]]
    idx = pareto_front([r["noise_torque_nm"] for r in own], [r["error_mm"] for r in own])
    return [own[i] for i in idx]


def _curve(points: Sequence[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """log x, log y of a frontier, strictly increasing in x (duplicates merged)."""
    pts = sorted(set((float(a), float(b)) for a, b in points))
    if not pts or any(a <= 0 or b <= 0 for a, b in pts):
        raise StudyError("frontier curve: needs at least one point, all coordinates > 0")
    lx, ly = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    if np.any(np.diff(lx) <= 0) or np.any(np.diff(ly) >= 0):
        raise StudyError("frontier curve: the points are not a non-dominated set")
    return lx, ly


def interpolate(points: Sequence[tuple[float, float]], x: np.ndarray) -> np.ndarray:
    """y of the frontier ``points`` [(x, y)] at ``x`` (inside its range), linear in log-log."""
    lx, ly = _curve(points)
    return np.exp(np.interp(np.log(x), lx, ly))


MARKS = (0.01, 0.1, 1.0, 10.0)  # abscissae (N m or mm) at which ratios are also given


def _ratio_over(
    a: Sequence[tuple[float, float]], b: Sequence[tuple[float, float]], samples: int
) -> dict[str, Any]:
    """Ratio y_a(x) / y_b(x) over the common x range of two frontiers (and at ``MARKS``)."""
    lo = max(min(p[0] for p in a), min(p[0] for p in b))
    hi = min(max(p[0] for p in a), max(p[0] for p in b))
    if not lo <= hi:
        return {"range": None, "median": math.nan, "min": math.nan, "max": math.nan}
    x = np.exp(np.linspace(math.log(lo), math.log(hi), samples)) if hi > lo else np.array([lo])
    ratio = interpolate(a, x) / interpolate(b, x)
    return {
        "range": [lo, hi],
        "median": float(np.median(ratio)),
        "min": float(np.min(ratio)),
        "max": float(np.max(ratio)),
        "at": {
            f"{m:g}": float(interpolate(a, np.array([m]))[0] / interpolate(b, np.array([m]))[0])
            for m in MARKS
            if lo <= m <= hi
        },
        "x": x.tolist(),
        "ratio": ratio.tolist(),
    }


def compare_frontiers(
    a: Sequence[tuple[float, float]], b: Sequence[tuple[float, float]], samples: int = SAMPLES
) -> dict[str, Any]:
    """Frontier a against frontier b, both [(noise torque, error)] (module docstring).

    Returns ``equal_noise`` (error ratio a/b over the common noise-torque range: ``range``,
    ``median``, ``min``, ``max``, and the samples ``x``, ``ratio``) and ``equal_error`` (the
    noise-torque ratio a/b over the common error range, the same keys). A range is None (ratios
    NaN) when the two frontiers do not overlap, or when either is empty.
    """
    if not a or not b:
        empty = {"range": None, "median": math.nan, "min": math.nan, "max": math.nan}
        return {"equal_noise": dict(empty), "equal_error": dict(empty)}
    return {
        "equal_noise": _ratio_over(a, b, samples),
        "equal_error": _ratio_over([(e, n) for n, e in a], [(e, n) for n, e in b], samples),
    }


def _points(front: Sequence[dict[str, Any]]) -> list[tuple[float, float]]:
    return [(r["noise_torque_nm"], r["error_mm"]) for r in front]


def place_on_frontier(row: dict[str, Any], front: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Where a tuning sits against its frontier: on it, or how far above.

    ``error_ratio``: its error over the frontier's at its noise torque; ``noise_ratio``: its
    noise torque over the frontier's at its error (each NaN outside the frontier's range);
    ``neighbours``: labels of the frontier points on either side in noise torque.
    """
    key = row_tuning(row).key()
    index = next((i for i, r in enumerate(front) if row_tuning(r).key() == key), None)
    pts = _points(front)
    x, y = row["noise_torque_nm"], row["error_mm"]
    xs = [p[0] for p in pts]
    ys = [p[1] for p in pts]
    inside_x = pts and min(xs) <= x <= max(xs)
    inside_y = pts and min(ys) <= y <= max(ys)
    others = [r for r in front if row_tuning(r).key() != key]
    below = [r for r in others if r["noise_torque_nm"] <= x]
    above = [r for r in others if r["noise_torque_nm"] > x]
    return {
        "on_frontier": index is not None,
        "error_ratio": float(y / interpolate(pts, np.array([x]))[0]) if inside_x else math.nan,
        "noise_ratio": float(x / interpolate([(b, a) for a, b in pts], np.array([y]))[0])
        if inside_y
        else math.nan,
        "neighbours": [row_tuning(r).label for r in (below[-1:] + above[:1])],
        "frontier_index": index,
    }


# --------------------------------------------------------------------------- graph check


def graph_task(case: StudyCase, run_dir: Path) -> RunTask:
    """``case`` as a task of the engine: a lockstep, recorded bring-up with exactly the case's
    node parameters (those that differ from the scenario's composition as overrides)."""
    scenario = dataclasses.replace(case_scenario(case), name=run_dir.name, record=True)
    wanted = case_parameters(case)
    base = node_parameters(scenario, case.controller, check_feasibility=False)
    changes = {
        name: {k: v for k, v in values.items() if base[name].get(k) != v}
        for name, values in wanted.items()
    }
    return RunTask(
        key=(run_dir.name,),
        scenario=scenario,
        controller=case.controller,
        run_dir=str(Path(run_dir).resolve()),
        plant_overrides=changes.pop(PLANT),
        node_overrides={name: values for name, values in changes.items() if values},
    )


def graph_run(result: RunResult) -> Run:
    """The recorded run of a finished task (delta_analysis); StudyError if it failed."""
    if not result.ok:
        raise StudyError(f"graph run {result.run_dir} failed: {result.failure}\n{result.logs}")
    return load_bag_run(Path(result.bag), label=result.key[0])


def noise_torque_rms(
    t: np.ndarray, command: np.ndarray, twin_command: np.ndarray, start_s: float
) -> float:
    """T_n (module docstring) of two commands (n, 3) on one grid t (n,), over t >= start_s."""
    window = np.asarray(t) >= start_s - 1e-12
    d = np.asarray(command, dtype=float)[window] - np.asarray(twin_command, dtype=float)[window]
    return float(np.sqrt(np.mean(d**2))) if d.size and np.all(np.isfinite(d)) else math.inf


GRAPH_KEYS = {  # frontier row key: graph metric (analyse_run of the tracking bag)
    "error_measured_mm": "cartesian_rms_mm",
    "torque_rms_nm": "torque_rms_nm",
    "torque_peak_nm": "torque_peak_nm",
    "saturation_time_s": "saturation_time_s",
}


GRAPH_RUNS = ("tracking", "noise", "twin")


def graph_tasks(row: dict[str, Any], config: FrontierConfig, out_dir: Path) -> list[RunTask]:
    """A frontier point's three runs through the node graph (``GRAPH_RUNS``): the tracking run,
    the noise-only run and its perfect-sensor twin."""
    tuning = row_tuning(row)
    tracking, noise = tuning_cases(tuning, config)
    twin = dataclasses.replace(
        noise, noise_std_rad=0.0, quantization_rad=0.0, noise_free_twin=False
    )
    slug = tuning.label.replace(" ", "_").replace("/", "")
    cases = dict(zip(GRAPH_RUNS, (tracking, noise, twin)))
    return [graph_task(cases[name], Path(out_dir) / f"{slug}-{name}") for name in GRAPH_RUNS]


def graph_comparison(
    row: dict[str, Any], config: FrontierConfig, results: Sequence[RunResult]
) -> dict[str, Any]:
    """A frontier point's three graph runs (``results``, in ``GRAPH_RUNS`` order) against its
    offline numbers.

    Returns the offline and graph values of ``error_measured_mm``, ``torque_rms_nm``,
    ``torque_peak_nm``, ``saturation_time_s`` and ``noise_torque_nm``, their relative
    differences, and per run the largest |q_bag - q_measured| [rad] and |u_bag - u| [N m]
    against the offline arrays (NaN where a bag misses a sample).
    """
    tracking, noise = tuning_cases(row_tuning(row), config)
    bags = {name: graph_run(result) for name, result in zip(GRAPH_RUNS, results)}
    offline_tracking, offline_noise = simulate_case(tracking), simulate_case(noise)
    offline = {
        "tracking": offline_tracking.result,
        "noise": offline_noise.result,
        "twin": offline_noise.clean,
    }
    arrays = {}
    for name, bag in bags.items():
        sim = offline[name]
        arrays[name] = {
            "max_q_diff_rad": float(np.max(np.abs(bag.q - sim.measured))),
            "max_u_diff_nm": float(np.max(np.abs(bag.command - sim.command))),
            "samples": len(bag.t),
        }
    window = noise.window_start_s
    metrics = analyse_run(bags["tracking"], settle_s=offline_tracking.settle_s).metrics
    graph = {key: float(metrics[name]) for key, name in GRAPH_KEYS.items()}
    graph["noise_torque_nm"] = noise_torque_rms(
        bags["noise"].t, bags["noise"].command, bags["twin"].command, window
    )
    values = {key: float(row[key]) for key in graph}
    rel = {
        key: abs(graph[key] - values[key]) / abs(values[key]) if values[key] else abs(graph[key])
        for key in graph
    }
    return {
        "tuning": row_tuning(row).label,
        "family": row["family"],
        "offline": values,
        "graph": graph,
        "relative_difference": rel,
        "max_relative_difference": max(rel.values()),
        "arrays": arrays,
        "bags": {name: str(bag.info.source) for name, bag in bags.items()},
        "wall_s": float(sum(result.wall_s or 0.0 for result in results)),
    }


def graph_points(front: Sequence[dict[str, Any]], count: int) -> list[dict[str, Any]]:
    """``count`` frontier points spread along it in noise torque (first, last, evenly between)."""
    if count <= 0 or not front:
        return []
    idx = sorted({int(round(i)) for i in np.linspace(0, len(front) - 1, min(count, len(front)))})
    return [front[i] for i in idx]


def graph_checks(
    rows: Sequence[dict[str, Any]],
    config: FrontierConfig,
    out_dir: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    serial: bool = False,
    say=print,
) -> list[dict[str, Any]]:
    """:func:`graph_comparison` of each row, its three runs and every other row's through the
    engine at once (``delta_studies.engine.run_in_order``: a local cluster of ``workers`` by
    default, each run on a ROS_DOMAIN_ID leased on its host, retried once; ``scheduler``: an
    existing cluster; ``serial``: one after another in this process). ``wall_s`` of a check is
    the wall time of its three runs, summed."""
    tasks = [task for row in rows for task in graph_tasks(row, config, out_dir)]
    results = run_in_order(tasks, scheduler, workers, serial, say=say)
    n = len(GRAPH_RUNS)
    return [
        graph_comparison(row, config, results[n * i : n * (i + 1)]) for i, row in enumerate(rows)
    ]


def graph_check(
    row: dict[str, Any],
    config: FrontierConfig,
    out_dir: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    serial: bool = False,
) -> dict[str, Any]:
    """A frontier point's three runs through the node graph against the offline numbers
    (:func:`graph_comparison`; the runs as in :func:`graph_checks`)."""
    return graph_checks([row], config, out_dir, workers, scheduler, serial, say=lambda _: None)[0]


# --------------------------------------------------------------------------- the study


def _pairs(families: Sequence[str]) -> list[tuple[str, str]]:
    return [
        (a, b) for a, b in (("ladrc", "pid"), ("ladrc", "pid_plain")) if {a, b} <= set(families)
    ]


def _comparisons(
    fronts: dict[str, list[dict[str, Any]]], families: Sequence[str]
) -> dict[str, dict[str, Any]]:
    return {
        f"{a}/{b}": compare_frontiers(_points(fronts[a]), _points(fronts[b]))
        for a, b in _pairs(families)
    }


def frontier_study(
    config: FrontierConfig,
    processes: int = 2,
    graph_count: int = 3,
    graph_workers: int = 1,
    graph_dir: Path | None = None,
    say=print,
    mapper: Mapper | None = None,
    scheduler: str | None = None,
    serial: bool = False,
) -> dict[str, Any]:
    """Run the study (module docstring); the results mapping (JSON-ready with ``cases.number``).

    The offline simulations go through ``mapper`` (the engine's ``BatchMap``), else on a local
    cluster of ``processes`` workers (1: in this process); the graph checks through the engine
    (:func:`graph_checks`: ``graph_workers`` runs at a time on a local cluster, or on
    ``scheduler``, or ``serial``)."""
    timings: dict[str, float] = {}
    started = time.perf_counter()
    check_held_pose(config)
    tunings = config.tunings()
    say(f"[frontier] {len(tunings)} tunings x 3 runs (tracking, noise-only, its twin) ...")
    rows = evaluate(tunings, config, None, processes, mapper)
    timings["nominal_s"] = time.perf_counter() - started
    fronts = {f: frontier_rows(rows, f) for f in config.families}
    shipped = shipped_tunings(config.scenario_path)
    by_key = {row_tuning(r).key(): r for r in rows}
    placement = {
        f: {"tuning": shipped[f].label, **place_on_frontier(by_key[shipped[f].key()], fronts[f])}
        for f in config.families
    }
    simulations = 3 * len(tunings)
    simulated_s = len(tunings) * (config.duration_s + 2 * config.noise_duration_s)

    on_front = [row_tuning(r) for f in config.families for r in fronts[f]]
    models: dict[str, Any] = {}
    t0 = time.perf_counter()
    for name, error in config.model_errors:
        say(f"[frontier] {name}: the {len(on_front)} frontier tunings again ...")
        error_rows = evaluate(on_front, config, error, processes, mapper)
        error_fronts = {f: frontier_rows(error_rows, f) for f in config.families}
        models[name] = {
            "model_error": dataclasses.asdict(error),
            "rows": error_rows,
            "fronts": error_fronts,
            "comparisons": _comparisons(error_fronts, config.families),
            "stable": {
                f: sum(r["stable"] for r in error_rows if r["family"] == f) for f in config.families
            },
            "tunings": {f: sum(r["family"] == f for r in error_rows) for f in config.families},
        }
        simulations += 3 * len(on_front)
        simulated_s += len(on_front) * (config.duration_s + 2 * config.noise_duration_s)
    timings["model_errors_s"] = time.perf_counter() - t0
    timings["offline_s"] = time.perf_counter() - started

    checks: list[dict[str, Any]] = []
    if graph_count > 0:
        selected = [r for f in config.families for r in graph_points(fronts[f], graph_count)]
        say(f"[frontier] {len(selected)} frontier points through the node graph (3 runs each) ...")
        t0 = time.perf_counter()
        checks = graph_checks(
            selected,
            config,
            graph_dir or Path("runs/studies/frontier-graph"),
            graph_workers,
            scheduler,
            serial,
            say=say,
        )
        timings["graph_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - started
    return {
        "config": dataclasses.asdict(config),
        "rows": rows,
        "fronts": fronts,
        "comparisons": _comparisons(fronts, config.families),
        "shipped": placement,
        "model_errors": models,
        "graph_checks": checks,
        "throughput": {
            "processes": processes if mapper is None else mapper.cores,
            "simulations": simulations,
            "simulated_s": simulated_s,
            "offline_wall_s": timings["offline_s"],
            "simulations_per_s": simulations / timings["offline_s"],
            "simulated_s_per_wall_s": simulated_s / timings["offline_s"],
        },
        "timings": timings,
    }


# --------------------------------------------------------------------------- reports


def _models(results: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """("nominal", results), then (name, block) per model error; each has "fronts" and
    "comparisons"."""
    return [("nominal", results), *results["model_errors"].items()]


def _knob(row: dict[str, Any]) -> str:
    if row["family"] == "ladrc":
        return f"w_o/w_c {row['ratio']:g} (w_o {row['w_o_rad_s']:g})"
    return f"p/w_c {row['ratio']:g} (Tf {row['tf_s'] * 1e3:.3g} ms)"


def frontier_table(results: dict[str, Any]) -> str:
    """The frontier of each family, by noise torque (Markdown)."""
    shipped = {f: p["tuning"] for f, p in results["shipped"].items()}
    lines = [
        "| controller | w_c [rad/s] | second knob | noise torque [N m] | Cart. RMS [mm] "
        "| measured-angle RMS [mm] | peak torque [N m] | torque RMS [N m] | saturated [s] "
        "| Ms |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for family, front in results["fronts"].items():
        for r in front:
            mark = " **(shipped)**" if row_tuning(r).label == shipped.get(family) else ""
            lines.append(
                f"| {FAMILY_LABELS[family]} | {r['w_c_rad_s']:g}{mark} | {_knob(r)} | "
                f"{fmt(r['noise_torque_nm'])} | {fmt(r['error_mm'])} | "
                f"{fmt(r['error_measured_mm'])} | {fmt(r['torque_peak_nm'])} | "
                f"{fmt(r['torque_rms_nm'])} | {r['saturation_time_s']:.3g} | "
                f"{r['peak_sensitivity']:.2f} |"
            )
    return "\n".join(lines)


def _range(rng: Sequence[float] | None, unit: str) -> str:
    return "no overlap" if rng is None else f"{fmt(rng[0])}-{fmt(rng[1])} {unit}"


def _marks(ratio: dict[str, Any]) -> str:
    at = ratio.get("at", {})
    return " / ".join(fmt(at[f"{m:g}"], 2) if f"{m:g}" in at else "-" for m in MARKS)


def comparison_table(results: dict[str, Any]) -> str:
    """The ratios read off the frontiers, nominal and under each model error (Markdown)."""
    lines = [
        "| comparison | model | common noise-torque range | error ratio at equal noise "
        "torque: median [min, max] | common error range | noise-torque ratio at equal error: "
        "median [min, max] | error ratio at T_n = 0.01 / 0.1 / 1 / 10 N m | frontier points "
        "(non-dominated / stable / re-run) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for model, block in _models(results):
        for pair, c in block["comparisons"].items():
            a, b = pair.split("/")
            n, e = c["equal_noise"], c["equal_error"]
            count = ", ".join(
                f"{len(block['fronts'][f])}"
                + ("" if model == "nominal" else f"/{block['stable'][f]}/{block['tunings'][f]}")
                for f in (a, b)
            )
            lines.append(
                f"| {FAMILY_LABELS[a]} / {FAMILY_LABELS[b]} | {model} | "
                f"{_range(n['range'], 'N m')} | {fmt(n['median'])} [{fmt(n['min'])}, "
                f"{fmt(n['max'])}] | {_range(e['range'], 'mm')} | {fmt(e['median'])} "
                f"[{fmt(e['min'])}, {fmt(e['max'])}] | {_marks(n)} | {count} |"
            )
    return "\n".join(lines)


def shipped_lines(results: dict[str, Any]) -> list[str]:
    out = []
    by_label = {row_tuning(r).label: r for r in results["rows"]}
    for family, p in results["shipped"].items():
        r = by_label[p["tuning"]]
        where = (
            f"on the frontier (point {p['frontier_index'] + 1} of "
            f"{len(results['fronts'][family])} by noise torque)"
            if p["on_frontier"]
            else f"off the frontier: {fmt(p['error_ratio'])} x the frontier's error at its noise "
            f"torque, {fmt(p['noise_ratio'])} x the frontier's noise torque at its error"
        )
        out.append(
            f"- {FAMILY_LABELS[family]} shipped ({p['tuning']}): {fmt(r['error_mm'])} mm with "
            f"{fmt(r['noise_torque_nm'])} N m of noise torque, {where}; frontier neighbours: "
            f"{', '.join(p['neighbours']) or 'none'}."
        )
    return out


def graph_table(results: dict[str, Any]) -> str:
    lines = [
        "| frontier point | quantity | offline | node graph | relative difference |",
        "|---|---|---:|---:|---:|",
    ]
    for c in results["graph_checks"]:
        for key in c["offline"]:
            lines.append(
                f"| {c['tuning']} | {key} | {c['offline'][key]:.9g} | {c['graph'][key]:.9g} | "
                f"{c['relative_difference'][key]:.2g} |"
            )
    worst_q = max(
        (a["max_q_diff_rad"] for c in results["graph_checks"] for a in c["arrays"].values()),
        default=math.nan,
    )
    worst_u = max(
        (a["max_u_diff_nm"] for c in results["graph_checks"] for a in c["arrays"].values()),
        default=math.nan,
    )
    lines += [
        "",
        f"Largest difference of the bags' angles from the offline measured angles: "
        f"{worst_q:.3g} rad; of the bags' commands from the offline commands: {worst_u:.3g} N m "
        f"({len(results['graph_checks'])} points x 3 runs).",
    ]
    return "\n".join(lines)


def cloud_table(rows: Sequence[dict[str, Any]]) -> str:
    lines = [
        "| controller | w_c | second knob | noise torque [N m] | Cart. RMS [mm] | peak [N m] "
        "| saturated [s] | Ms | tracking verdict | noise-run verdict |",
        "|---|---:|---|---:|---:|---:|---:|---:|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {FAMILY_LABELS[r['family']]} | {r['w_c_rad_s']:g} | {_knob(r)} | "
            f"{fmt(r['noise_torque_nm'])} | {fmt(r['error_mm'])} | {fmt(r['torque_peak_nm'])} | "
            f"{r['saturation_time_s']:.3g} | {r['peak_sensitivity']:.2f} | {r['verdict']} | "
            f"{r['noise_verdict']} |"
        )
    return "\n".join(lines)


def headline(results: dict[str, Any]) -> list[str]:
    """The printed ``frontier_ratio=`` lines (median error ratio at equal noise torque)."""
    out = []
    for model, block in _models(results):
        for pair, c in block["comparisons"].items():
            n = c["equal_noise"]
            tag = "" if pair == "ladrc/pid" else "_" + pair.split("/")[1]
            tag += "" if model == "nominal" else f"[{model}]"
            over = (
                "no common noise-torque range"
                if n["range"] is None
                else f"median over noise torque {fmt(n['range'][0])}-{fmt(n['range'][1])} N m"
            )
            out.append(
                f"frontier_ratio{tag}={fmt(n['median'])} ({pair} Cartesian RMS at equal noise "
                f"torque, {over}; noise-torque ratio at equal error "
                f"{fmt(c['equal_error']['median'])})"
            )
    return out


# --------------------------------------------------------------------------- figure


def write_outputs(results: dict[str, Any], out_dir: Path) -> dict[str, str]:
    """frontier.png, frontier.md and frontier.json in ``out_dir``; the paths written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    row_labels = [row_tuning(r).label for r in results["rows"]]
    paths = {
        "figure": str(plot_frontier(results, out_dir / "frontier.png", FAMILY_LABELS, row_labels))
    }
    cfg, tp = results["config"], results["throughput"]
    md = [
        "# Error vs noise torque: Pareto frontiers of LADRC and PID (offline closed loop)",
        "",
        f"Command: `{results.get('command', 'scripts/studies frontier')}`. Scenario "
        f"{Path(cfg['scenario_path']).stem}, tracking runs {cfg['duration_s']:g} s, noise-only "
        f"runs {cfg['noise_duration_s']:g} s (reference held: `{cfg['noise_trajectory']}`, "
        f"disturbance off), sensor noise {cfg['noise_std_rad'] * 1e6:g} urad std and "
        f"quantization {cfg['quantization_rad'] * 1e6:.4g} urad (seed {cfg['sensor_seed']}); "
        "metrics over t >= the entry time. Noise torque = rms(u - u*) of the noise-only run "
        "against its perfect-sensor twin. Definitions: module docstring of "
        "delta_studies.frontier.",
        "",
        f"{tp['simulations']} simulations ({tp['simulated_s']:.0f} simulated s) in "
        f"{tp['offline_wall_s']:.1f} s on {tp['processes']} process(es): "
        f"{tp['simulations_per_s']:.2f} simulations/s, {tp['simulated_s_per_wall_s']:.1f} "
        "simulated s per wall s"
        + (
            f"; node-graph checks {results['timings']['graph_s']:.0f} s."
            if "graph_s" in results["timings"]
            else "."
        ),
        "",
        *[f"    {line}" for line in headline(results)],
        "",
        f"![frontier]({Path(paths['figure']).name})",
        "",
        "## Frontiers",
        "",
        frontier_table(results),
        "",
        *shipped_lines(results),
        "",
        "## Comparison read off the frontiers",
        "",
        comparison_table(results),
        "",
    ]
    if results["graph_checks"]:
        md += ["## Frontier points through the node graph (lockstep)", "", graph_table(results), ""]
    md += ["## Every tuning (nominal model)", "", cloud_table(results["rows"]), ""]
    (out_dir / "frontier.md").write_text("\n".join(md) + "\n")
    paths["markdown"] = str(out_dir / "frontier.md")
    (out_dir / "frontier.json").write_text(json.dumps(number(results), indent=1) + "\n")
    paths["json"] = str(out_dir / "frontier.json")
    return paths


# --------------------------------------------------------------------------- command line


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/studies frontier",
        description="Pareto frontiers of Cartesian error against noise torque for LADRC and "
        "PID (with and without feedforward) on the disturbed figure-8, offline; the ratios "
        "read off them; frontier points re-run through the node graph. frontier.png, "
        "frontier.md and frontier.json in --out.",
    )
    parser.add_argument("--out", type=Path, default=Path("runs/studies"), help="output directory")
    parser.add_argument("--quick", action="store_true", help="a small grid and short runs")
    parser.add_argument("--seed", type=int, default=7, help="sensor noise seed")
    parser.add_argument("--noise-std", type=float, help="sensor noise std [rad] (20e-6)")
    parser.add_argument("--quantization", type=float, help="quantizer step [rad] (2 pi / 2^20)")
    add_cluster_arguments(parser, "one per core", aliases=("--processes",))
    parser.add_argument(
        "--serial",
        action="store_true",
        help="every simulation and graph run in this process, no Dask",
    )
    parser.add_argument(
        "--graph-points",
        type=int,
        default=3,
        help="frontier points per controller re-run through the node graph (0: none)",
    )
    parser.add_argument(
        "--graph-workers",
        type=int,
        default=1,
        help="node graphs at a time (workers of the graph runs' local cluster)",
    )
    parser.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    parser.add_argument(
        "--replot", action="store_true", help="no simulation: redraw from --out/frontier.json"
    )
    args = parser.parse_args(argv)
    if args.replot:
        try:
            paths = write_outputs(load_summary(args.out / "frontier.json"), args.out)
        except (OSError, ValueError, KeyError) as error:
            print(f"[frontier] refused: cannot replot from {args.out}: {error}", file=sys.stderr)
            return 2
        for key, value in paths.items():
            print(f"[frontier] wrote {key}: {value}")
        return 0
    if args.graph_workers < 1:
        parser.error("--graph-workers must be >= 1")
    started = time.perf_counter()
    try:
        overrides: dict[str, Any] = {
            "sensor_seed": args.seed,
            "scenario_path": str(args.scenario.resolve()),
        }
        if args.noise_std is not None:
            overrides["noise_std_rad"] = args.noise_std
        if args.quantization is not None:
            overrides["quantization_rad"] = args.quantization
        config = quick_config(**overrides) if args.quick else FrontierConfig(**overrides)
        node_parameters(load_scenario(args.scenario), "ladrc", check_feasibility=True)
        with ExitStack() as stack:
            mapper = None
            if not args.serial:
                client = stack.enter_context(
                    make_client(args.scheduler, args.workers, say=print, cores_per_task=1)
                )
                mapper = BatchMap(client)
            results = frontier_study(
                config,
                1,
                args.graph_points,
                args.graph_workers,
                args.out / "frontier-graph",
                mapper=mapper,
                scheduler=args.scheduler,
                serial=args.serial,
            )
        results["command"] = "scripts/studies frontier " + " ".join(
            sys.argv[1:] if argv is None else list(argv)
        )
        print(frontier_table(results))
        print()
        print("\n".join(shipped_lines(results)))
        print()
        print(comparison_table(results))
        if results["graph_checks"]:
            print()
            print(graph_table(results))
        paths = write_outputs(results, args.out)
    except USER_ERRORS as error:
        print(f"[frontier] refused: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # a scheduler that cannot be reached
        print(f"[frontier] refused: {type(error).__name__}: {error}", file=sys.stderr)
        return 2
    tp = results["throughput"]
    print(
        f"[frontier] offline: {tp['simulations']} simulations, {tp['simulated_s']:.0f} simulated "
        f"s in {tp['offline_wall_s']:.1f} s on {tp['processes']} processes: "
        f"{tp['simulations_per_s']:.2f} simulations/s, {tp['simulated_s_per_wall_s']:.1f} "
        "simulated s per wall s"
    )
    if "graph_s" in results["timings"]:
        print(f"[frontier] node graph: {results['timings']['graph_s']:.0f} s")
    for key, value in paths.items():
        print(f"[frontier] wrote {key}: {value}")
    for line in headline(results):
        print(line)
    print(f"[frontier] total {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
