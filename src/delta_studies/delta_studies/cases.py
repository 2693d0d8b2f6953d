"""One offline case of the studies: what it is, how it runs, how it is judged and summarised.

A case (:class:`StudyCase`) is one run of the offline twin of the node graph
(``delta_bringup.compose``: the same plant, reference, sensor and controllers a lockstep
bring-up builds), on one scenario (default figure8_triangle: the figure-8 helix under the 15 N m,
1.5 Hz triangular disturbance), with metrics over t >= T_e, the trajectory's entry time. Shared
by every study of this package (sweep, robustness, stability, frontier, delay study), with the
helpers of their reports (``number``, ``fmt``, ``denumber``, ``load_summary``).

Divergence (the simulation's verdict, :func:`divergence_verdict`), over t >= T_e, any one of:
non-finite state (the run stopped), saturation locked (some joint at the torque limit during
more than half of the last second), error grows (joint error RMS over the last second above
3 times that over the first second of the window and above 10 mrad), or error large (joint
error RMS over the last second above 50 mrad: ~20 mm at the platform, ~70 times the
nominal 0.7 mrad).

Where the simulations run (:func:`run_cases`): through a mapper of the Dask engine
(``delta_studies.engine.BatchMap``: many cases per task, a local cluster of one worker per core
by default, ``--scheduler ADDRESS`` for an existing cluster), or in this process; every case is
deterministic on its own, so the numbers are the same either way.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from delta_analysis.metrics import RunSeries, tracking_metrics
from delta_bringup.compose import (
    PLANT,
    TRAJECTORY,
    controller_fqn,
    load_controller_blocks,
    node_parameters,
)
from delta_bringup.scenario import CONTROLLERS, ModelError, Scenario, config_dir, load_scenario
from delta_ladrc.errors import ObserverTooFastWarning
from delta_ladrc.factory import build_controller, resolve_controller_parameters
from delta_sim.closed_loop import ClosedLoopResult, SensorModel, run_closed_loop
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import RobotParams
from delta_sim.plant import Plant
from delta_sim.plant_setup import JOINTS, build_plant
from delta_studies.engine import BatchMap, make_client
from delta_studies.errors import StudyError
from delta_trajectory.reference_setup import build_reference

DEFAULT_SCENARIO = config_dir() / "scenarios" / "figure8_triangle.yaml"
# divergence thresholds (module docstring)
SATURATION_LOCK_FRACTION = 0.5  # of the last second
GROWTH_FACTOR = 3.0  # last-second RMS over first-second RMS
GROWTH_FLOOR_MRAD = 10.0  # growth only counts above this RMS
LARGE_ERROR_MRAD = 50.0  # last-second joint error RMS


# --------------------------------------------------------------------------- one case


@dataclass(frozen=True)
class StudyCase:
    """One offline run: a design, a true plant and a sensor on the scenario's trajectory (or
    another of trajectories.yaml), with or without its disturbance."""

    controller: str = "ladrc"  # ladrc | pid
    controller_bandwidth_rad_s: float = 40.0  # w_c [rad/s], > 0 (PID: matched at it)
    observer_bandwidth_rad_s: float = 200.0  # w_o [rad/s], > 0 (LADRC only)
    b0_scale: float = 1.0  # controllers' b0 = scale * nominal [-], > 0
    payload_kg: float | None = None  # true payload [kg], >= 0; None: nominal
    viscous_friction_scale: float = 1.0  # true F_v = scale * robot.yaml's [-], >= 0
    coulomb_friction_scale: float = 1.0  # true F_c = scale * robot.yaml's [-], >= 0
    noise_std_rad: float = 0.0  # joint-angle noise std [rad], >= 0
    quantization_rad: float = 0.0  # joint-angle quantizer step [rad], >= 0
    sensor_seed: int = 1  # noise seed, in [0, 2^31)
    duration_s: float = 5.0  # simulated time [s], > entry time
    scenario_path: str = str(DEFAULT_SCENARIO)
    noise_free_twin: bool = False  # also run without noise (noise torque)
    trajectory: str | None = None  # key of trajectories.yaml; None: the scenario's
    disturbance_on: bool = True  # False: the scenario's injected disturbance switched off
    # further controller parameters (names of delta_ladrc.factory.CONTROLLER_PARAMETERS), the
    # same on every joint, e.g. (("pid_velocity_feedforward", False),)
    controller_overrides: tuple[tuple[str, Any], ...] = ()
    window_start_s: float | None = None  # metrics over t >= this [s], >= 0; None: entry time

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise StudyError(
                f"case.controller must be one of {CONTROLLERS}, got {self.controller!r}"
            )
        for name in (
            "controller_bandwidth_rad_s",
            "observer_bandwidth_rad_s",
            "b0_scale",
            "duration_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise StudyError(f"case.{name} must be finite and > 0, got {value!r}")
        for name in (
            "viscous_friction_scale",
            "coulomb_friction_scale",
            "noise_std_rad",
            "quantization_rad",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise StudyError(f"case.{name} must be finite and >= 0, got {value!r}")
        if self.payload_kg is not None and not (
            math.isfinite(self.payload_kg) and self.payload_kg >= 0.0
        ):
            raise StudyError(f"case.payload_kg must be >= 0 kg or None, got {self.payload_kg!r}")
        if not 0 <= int(self.sensor_seed) < 2**31 or int(self.sensor_seed) != self.sensor_seed:
            raise StudyError(
                f"case.sensor_seed must be an integer in [0, 2^31), got {self.sensor_seed!r}"
            )
        if self.window_start_s is not None and not (
            math.isfinite(self.window_start_s) and self.window_start_s >= 0.0
        ):
            raise StudyError(
                f"case.window_start_s must be >= 0 s or None, got {self.window_start_s!r}"
            )


@dataclass
class CaseRun:
    """A simulated case: the loop's time series and what it was built from."""

    case: StudyCase
    parameters: dict[str, dict[str, Any]]  # node parameters (true payload in /plant)
    robot: RobotParams  # the true robot (payload, friction)
    result: ClosedLoopResult
    clean: ClosedLoopResult | None  # the noise-free twin, if asked
    settle_s: float  # metrics window start (entry time) [s]
    torque_limit_nm: float


def case_scenario(case: StudyCase) -> Scenario:
    """The case's scenario: its duration, b0 scale and sensor replace the file's."""
    base = load_scenario(case.scenario_path)
    return dataclasses.replace(
        base,
        duration_s=case.duration_s,
        controller=case.controller,
        trajectory=case.trajectory or base.trajectory,
        disturbance=base.disturbance if case.disturbance_on else {"type": "none"},
        model_error=ModelError(payload_scale=1.0, b0_scale=case.b0_scale),
        sensor=SensorModel(case.noise_std_rad, case.quantization_rad, int(case.sensor_seed)),
    )


def case_parameters(case: StudyCase, check_feasibility: bool = False) -> dict[str, dict[str, Any]]:
    """Node parameters of the case (``delta_bringup.compose.node_parameters`` plus its edits).

    The controllers' b0 comes from the nominal model (scenario payload) times ``b0_scale``; the
    true payload (``payload_kg``) goes to the plant and the trajectory's feasibility model only.
    """
    scenario = case_scenario(case)
    parameters = node_parameters(scenario, case.controller, check_feasibility=check_feasibility)
    if case.payload_kg is not None:
        parameters[PLANT]["payload_kg"] = float(case.payload_kg)
        parameters[TRAJECTORY]["payload_kg"] = float(case.payload_kg)
    for joint in JOINTS:
        block = dict(parameters[controller_fqn(joint)])
        block["controller_bandwidth_rad_s"] = float(case.controller_bandwidth_rad_s)
        block["observer_bandwidth_rad_s"] = float(case.observer_bandwidth_rad_s)
        block.update(case.controller_overrides)
        parameters[controller_fqn(joint)] = resolve_controller_parameters(block)
    return parameters


def true_robot(case: StudyCase, parameters: dict[str, dict[str, Any]]) -> RobotParams:
    """The robot the plant simulates: payload from the parameters, friction scaled."""
    robot = build_plant(parameters[PLANT]).robot
    return robot.replace(
        viscous_friction_nms_per_rad=robot.viscous_friction_nms_per_rad
        * case.viscous_friction_scale,
        coulomb_friction_nm=robot.coulomb_friction_nm * case.coulomb_friction_scale,
    )


def _loop(
    parameters: dict[str, dict[str, Any]],
    robot: RobotParams,
    duration_s: float,
    sensor: SensorModel,
) -> ClosedLoopResult:
    setup = build_plant(parameters[PLANT])
    plant = Plant(
        robot,
        control_period_s=setup.plant.control_period_s,
        substeps=setup.plant.substeps,
        disturbance=setup.plant.disturbance,
    )
    reference = build_reference(parameters[TRAJECTORY], check=False).reference
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ObserverTooFastWarning)  # w_o h > 0.5 is studied on purpose
        controllers = [build_controller(parameters[controller_fqn(j)]) for j in JOINTS]
    return run_closed_loop(plant, controllers, reference, duration_s, x0=setup.x0, sensor=sensor)


def simulate_case(case: StudyCase) -> CaseRun:
    """Run the case offline (and its noise-free twin if ``case.noise_free_twin``)."""
    parameters = case_parameters(case)
    robot = true_robot(case, parameters)
    setup = build_plant(parameters[PLANT])
    result = _loop(parameters, robot, case.duration_s, setup.sensor)
    clean = (
        _loop(parameters, robot, case.duration_s, SensorModel()) if case.noise_free_twin else None
    )
    settle = (
        float(build_reference(parameters[TRAJECTORY], check=False).reference.entry_time_s)
        if case.window_start_s is None
        else float(case.window_start_s)
    )
    if settle + 1.0 > case.duration_s:
        raise StudyError(
            f"case.duration_s = {case.duration_s:g} s must exceed the metrics window's "
            f"start {settle:g} s by at least 1 s"
        )
    limit = min(
        [robot.torque_limit_nm]
        + [float(parameters[controller_fqn(j)]["torque_limit_nm"]) for j in JOINTS]
    )
    return CaseRun(case, parameters, robot, result, clean, settle, limit)


def divergence_verdict(
    result: ClosedLoopResult, torque_limit_nm: float, settle_s: float
) -> tuple[bool, str, dict[str, float]]:
    """The simulation's stability verdict (module docstring gives the rule).

    Returns
    -------
    diverged : bool
    reason : str
        'bounded', 'non-finite state', 'saturation locked', 'error grows' or 'error large'.
    indicators : dict
        ``first_rms_mrad``, ``last_rms_mrad`` (joint error RMS over the first and last second of
        the window), ``growth`` (their ratio), ``last_saturated_fraction``.
    """
    t = result.t
    finite = np.all(np.isfinite(result.q), axis=1)
    t_end = float(t[-1])
    first = (t >= settle_s - 1e-12) & (t < settle_s + 1.0 - 1e-12)
    last = t >= t_end - 1.0 + 1e-12
    e = result.q_ref - result.q

    def rms(mask: np.ndarray) -> float:
        x = e[mask]
        return float(np.sqrt(np.mean(x**2))) * 1e3 if np.all(np.isfinite(x)) else math.inf

    first_rms, last_rms = rms(first), rms(last)
    saturated = np.any(np.abs(result.command[last]) >= torque_limit_nm * (1.0 - 1e-9), axis=1)
    sat_fraction = float(np.mean(saturated))
    growth = last_rms / first_rms if first_rms > 0 else math.inf
    indicators = {
        "first_rms_mrad": first_rms,
        "last_rms_mrad": last_rms,
        "growth": growth,
        "last_saturated_fraction": sat_fraction,
    }
    if not np.all(finite) or any("non-finite" in f for f in result.faults):
        return True, "non-finite state", indicators
    if sat_fraction > SATURATION_LOCK_FRACTION:
        return True, "saturation locked", indicators
    if growth > GROWTH_FACTOR and last_rms > GROWTH_FLOOR_MRAD:
        return True, "error grows", indicators
    if last_rms > LARGE_ERROR_MRAD:
        return True, "error large", indicators
    return False, "bounded", indicators


def _rms(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x**2))) if x.size and np.all(np.isfinite(x)) else math.inf


def case_summary(run: CaseRun) -> dict[str, Any]:
    """The numbers of one case (JSON-ready floats; inf for diverged errors)."""
    r = run.result
    kin = DeltaKinematics(run.robot)
    metrics = tracking_metrics(
        RunSeries(r.t, r.q, r.q_ref, r.command), kin, run.torque_limit_nm, run.settle_s
    )
    diverged, reason, indicators = divergence_verdict(r, run.torque_limit_nm, run.settle_s)
    window = r.t >= run.settle_s - 1e-12
    u = r.command[window]
    out: dict[str, Any] = {
        "cartesian_rms_mm": metrics["cartesian_rms_mm"],
        "cartesian_max_mm": metrics["cartesian_max_mm"],
        "joint_rms_mrad": metrics["joint_rms_mrad"],
        "torque_rms_nm": metrics["torque_rms_nm"],
        "torque_peak_nm": metrics["torque_peak_nm"],
        "saturation_time_s": metrics["saturation_time_s"],
        "torque_step_rms_nm": _rms(np.diff(u, axis=0)),
        "diverged": bool(diverged),
        "verdict": reason,
        **indicators,
        "faults": len(r.faults),
        "b0": [float(run.parameters[controller_fqn(j)]["b0"]) for j in JOINTS],
    }
    if run.clean is not None:
        c = run.clean
        out["cartesian_rms_clean_mm"] = tracking_metrics(
            RunSeries(c.t, c.q, c.q_ref, c.command), kin, run.torque_limit_nm, run.settle_s
        )["cartesian_rms_mm"]
        out["noise_torque_rms_nm"] = _rms(u - c.command[window])
    return out


def run_case(case: StudyCase) -> dict[str, Any]:
    """Simulate one case and return :func:`case_summary` (what the worker processes send)."""
    return case_summary(simulate_case(case))


class Mapper(Protocol):
    """Runs ``function`` over ``items`` somewhere (``delta_studies.engine.BatchMap``), results
    in order, on ``cores`` cores."""

    cores: int

    def __call__(
        self, function: Callable[[StudyCase], dict[str, Any]], items: Sequence[StudyCase]
    ) -> list[dict[str, Any]]: ...


def simulated_seconds(cases: Sequence[StudyCase]) -> float:
    """Simulated time of the cases' loops [s] (a noise-free twin counts as a second loop)."""
    return float(sum(c.duration_s * (2 if c.noise_free_twin else 1) for c in cases))


def run_cases(
    cases: Sequence[StudyCase],
    processes: int = 2,
    runner: Callable[[StudyCase], dict[str, Any]] = run_case,
    mapper: Mapper | None = None,
    throughput: dict[str, float] | None = None,
) -> list[dict[str, Any]]:
    """Run the cases, in order: through ``mapper`` (the Dask engine's ``BatchMap``) if given,
    else on a local cluster of the engine with ``processes`` workers (1, or one case: in this
    process).

    The result depends on neither: every case is deterministic on its own. ``throughput``, if
    given, receives ``simulated_s``, ``wall_s``, ``cores`` and ``per_core`` (simulated seconds
    per wall second per core).
    """
    if processes < 1:
        raise StudyError(f"processes must be >= 1, got {processes}")
    if mapper is None and processes > 1 and len(cases) > 1:
        workers = min(processes, len(cases))
        with make_client(workers=workers, say=lambda _: None, cores_per_task=1) as client:
            return run_cases(
                cases, 1, runner, BatchMap(client, say=lambda _: None), throughput=throughput
            )
    started = time.perf_counter()
    if mapper is not None:
        cores = mapper.cores
        summaries = mapper(runner, cases)
    else:
        cores = 1
        summaries = [runner(c) for c in cases]
    if throughput is not None:
        wall = time.perf_counter() - started
        simulated = simulated_seconds(cases)
        throughput.update(
            simulated_s=simulated,
            wall_s=wall,
            cores=cores,
            per_core=simulated / wall / max(1, cores) if wall > 0 else math.nan,
        )
    return summaries


def shipped_design(scenario_path: str | Path = DEFAULT_SCENARIO) -> tuple[float, float]:
    """(w_c, w_o) of joint 1 in the scenario's controllers.yaml (the shipped configuration)."""
    scenario = load_scenario(scenario_path)
    block = load_controller_blocks(scenario.config_path("controllers_config"))[JOINTS[0]]
    return float(block["controller_bandwidth_rad_s"]), float(block["observer_bandwidth_rad_s"])


def nominal_b0(scenario_path: str | Path = DEFAULT_SCENARIO) -> float:
    """Joint 1's nominal b0 of the scenario (rad/s^2 per N m)."""
    return float(
        node_parameters(load_scenario(scenario_path), "ladrc", check_feasibility=False)[
            controller_fqn(JOINTS[0])
        ]["b0"]
    )


# --------------------------------------------------------------------------- reports


def number(value: Any) -> Any:
    """``value`` made JSON-ready: non-finite floats as the strings 'inf', '-inf', 'nan',
    numpy scalars as Python numbers, tuples as lists (``denumber`` undoes it)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, dict):
        return {k: number(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [number(v) for v in value]
    if isinstance(value, (np.floating, np.integer)):
        return number(value.item())
    return value


def denumber(value: Any) -> Any:
    """The inverse of ``number`` on what ``json.loads`` gives back."""
    if isinstance(value, str) and value in ("inf", "-inf", "nan"):
        return float(value)
    if isinstance(value, dict):
        return {k: denumber(v) for k, v in value.items()}
    if isinstance(value, list):
        return [denumber(v) for v in value]
    return value


def load_summary(path: Path) -> dict[str, Any]:
    """A summary.json back as the results mapping (the strings 'inf' and 'nan' as floats)."""
    return denumber(json.loads(Path(path).read_text()))
