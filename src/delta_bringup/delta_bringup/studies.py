"""Studies beyond the paper on the offline closed loop (the library of scripts/studies).

Every run is the offline twin of the node graph (``delta_bringup.compose``: the same plant,
reference, sensor and controllers a lockstep bring-up builds), with one scenario (default
figure8_triangle: the figure-8 helix under the 15 N m, 1.5 Hz triangular disturbance) and
metrics over t >= T_e, the trajectory's entry time. Three studies:

1. Bandwidth sweep (LADRC, w_c x w_o/w_c grid, seeded Gaussian joint-angle noise of std sigma,
   no quantization unless given). Per cell: Cartesian RMS error |FK(q_ref) - FK(q)| of the true
   joints (mm), RMS torque (N m), and the noise in the command:

       noise torque    rms(u_noisy - u_clean)  (the same cell run without noise; N m)
       torque step     rms(u_k - u_k-1)        (first difference of the noisy command; N m)
       linear noise    sigma sqrt(sum_k h_k^2), h_k the impulse response from the measurement
                       to u of the single-joint sampled loop (ZOH double integrator with
                       k0 = b0, current-form ESO, discrete law; no reference, no limits)

   The linear figure is an independent computation of the noise torque: it shares the ESO and
   law matrices of delta_ladrc but none of the nonlinear, coupled plant.

2. Monte Carlo robustness, LADRC and PID (matched at the same w_c on J_n = 1/b0, with the same
   reference feedforward), paired draws: true payload ~ U(0, 4) kg (nominal 2 kg), viscous and
   Coulomb friction scaled by U(0.5, 1.5) each, the controllers' b0 scaled log-uniformly in
   [0.5, 2] (one scale for the three joints). Distribution of the Cartesian RMS error.

3. Stability prediction against simulation. For each design (w_c, w_o) and b0 scale s the
   controllers use b0 = s b0_nom; the real robot's gain ratio along the reference is

       g_i(t) = k0_i / b0_i = (1 / M_ii(q_ref(t))) / b0_i      (truth model, true payload)

   and the tuning tool (delta_ladrc.tuning.b0_mismatch_range, the sampled loop at h with no
   input delay, as the offline and lockstep loops run, plant k0/s^2) gives the stable interval
   (g_lo, g_hi). Predicted "stable" if [min g, max g] lies inside, "unstable" if it lies wholly
   outside, "straddles" otherwise; the continuous Routh verdict is listed too. The same test
   is made with the modal ratios eig(M^-1 B0^-1) (B0 = diag(b0)): the ESO and the law act on
   v_i = b0_i u_i as on a unit-gain plant, so with one (w_c, w_o) on every joint the
   linearised coupled loop y'' = M^-1 B0^-1 v splits exactly into three single-joint loops
   with these gains (tests/closed_loop/test_studies.py checks the 18-state matrix).

Divergence (the simulation's verdict, :func:`divergence_verdict`), over t >= T_e, any one of:
non-finite state (the run stopped), saturation locked (some joint at the torque limit during
more than half of the last second), error grows (joint error RMS over the last second above
3 times that over the first second of the window and above 10 mrad), or error large (joint
error RMS over the last second above 50 mrad: ~20 mm at the platform, ~70 times the
nominal 0.7 mrad).

Where the simulations run: ``scripts/studies`` hands the cases to the Dask engine
(``delta_bringup.engine.map_batches``: many cases per task, a local cluster of one worker per
core by default, ``--scheduler ADDRESS`` for an existing cluster) or, with ``--serial``, runs
them in this process; every case is deterministic on its own, so the numbers are the same either
way. Each study prints its throughput: simulated seconds per wall second per core.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import multiprocessing
import sys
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
from delta_bringup.engine import BatchMap, add_cluster_arguments, make_client
from delta_bringup.errors import USER_ERRORS, ConfigError
from delta_bringup.scenario import CONTROLLERS, ModelError, Scenario, config_dir, load_scenario
from delta_ladrc.errors import ObserverTooFastWarning
from delta_ladrc.eso import observer_update_matrices
from delta_ladrc.factory import build_controller, resolve_controller_parameters
from delta_ladrc.ladrc import controller_gains
from delta_ladrc.tuning import (
    b0_mismatch_range,
    ladrc_discrete_closed_loop,
    spectral_radius,
    zoh_plant,
)
from delta_sim.closed_loop import ClosedLoopResult, SensorModel, run_closed_loop
from delta_sim.dynamics import TruthDynamics
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import RobotParams
from delta_sim.plant import Plant
from delta_sim.plant_setup import JOINTS, build_plant
from delta_trajectory.reference_setup import build_reference

DEFAULT_SCENARIO = config_dir() / "scenarios" / "figure8_triangle.yaml"
STUDIES = ("sweep", "montecarlo", "stability")

# divergence thresholds (module docstring)
SATURATION_LOCK_FRACTION = 0.5  # of the last second
GROWTH_FACTOR = 3.0  # last-second RMS over first-second RMS
GROWTH_FLOOR_MRAD = 10.0  # growth only counts above this RMS
LARGE_ERROR_MRAD = 50.0  # last-second joint error RMS


class StudyError(ConfigError):
    """A study or case asked for something out of range (names the field)."""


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
    """Runs ``function`` over ``items`` somewhere (``delta_bringup.engine.BatchMap``), results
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
    """Run the cases, in order: through ``mapper`` (the Dask engine) if given, else on
    ``processes`` worker processes (1: in this process).

    The result depends on neither: every case is deterministic on its own. ``throughput``, if
    given, receives ``simulated_s``, ``wall_s``, ``cores`` and ``per_core`` (simulated seconds
    per wall second per core).
    """
    if processes < 1:
        raise StudyError(f"processes must be >= 1, got {processes}")
    started = time.perf_counter()
    if mapper is not None:
        cores = mapper.cores
        summaries = mapper(runner, cases)
    else:
        cores = 1 if processes == 1 or len(cases) <= 1 else min(processes, len(cases))
        summaries = _run_local(cases, processes, runner)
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


def _run_local(
    cases: Sequence[StudyCase], processes: int, runner: Callable[[StudyCase], dict[str, Any]]
) -> list[dict[str, Any]]:
    if processes == 1 or len(cases) <= 1:
        return [runner(c) for c in cases]
    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    with multiprocessing.get_context(method).Pool(min(processes, len(cases))) as pool:
        return list(pool.imap(runner, cases, chunksize=1))


# --------------------------------------------------------------------------- analysis helpers


def linear_noise_torque_rms(
    controller_bandwidth_rad_s: float,
    observer_bandwidth_rad_s: float,
    b0: float,
    k0: float,
    sample_time_s: float,
    noise_std_rad: float,
    gains: str = "discrete",
    steps: int = 20000,
) -> float:
    """RMS torque [N m] that white measurement noise of std ``noise_std_rad`` causes in the
    sampled single-joint LADRC loop (plant k0/s^2 with ZOH, zero reference, no limits).

    State s(k) = [y, ydot, z(k-1) (3), u(k-1)]; z(k) = M z(k-1) + N u(k-1) + L (y(k) + n(k)),
    u(k) = -(kp z1 + kd z2 + z3)/b0, x(k+1) = Phi x(k) + Gamma u(k). The variance is
    sigma^2 sum_k h_k^2 with h the impulse response from n to u (summed until it has decayed).
    """
    h = float(sample_time_s)
    kp, kd = controller_gains(controller_bandwidth_rad_s, h, gains)
    m, n_obs, l_obs = observer_update_matrices(observer_bandwidth_rad_s, b0, h)
    phi, gam = zoh_plant(k0, 0.0, 0.0, h)
    k_law = np.array([kp, kd, 1.0]) / b0
    x = np.zeros(2)
    z = np.zeros(3)
    u_prev = 0.0
    total = 0.0
    for k in range(steps):
        noise = 1.0 if k == 0 else 0.0
        z = m @ z + n_obs * u_prev + l_obs * (x[0] + noise)
        u = -float(k_law @ z)
        total += u * u
        x = phi @ x + gam * u
        u_prev = u
        if k > 100 and abs(u) < 1e-14 * math.sqrt(total):
            break
    return float(noise_std_rad) * math.sqrt(total)


def gain_ratio_along_reference(case: StudyCase, every: int = 10) -> dict[str, float]:
    """Ranges over the run (and the joints or modes) of the true-to-design gain ratio g.

    Evaluated on the reference q_ref(t_k), every ``every``-th control step, with the truth
    model of the true robot (payload) and the controllers' b0 (scale included), B0 = diag(b0):

    - ``g_min``, ``g_max``: (1 / M_ii) / b0_i, joint i alone with the other joints held;
    - ``g_free_min``, ``g_free_max``: (M^-1)_ii / b0_i, the other joints free;
    - ``g_modal_min``, ``g_modal_max``: eigenvalues of M^-1 B0^-1. The law and the ESO act
      on v_i = b0_i u_i exactly as on a unit-gain plant, so with the same (w_c, w_o) on every
      joint the linearised three-joint loop y = M^-1 B0^-1 v / s^2 splits into three modal
      loops whose gains are these eigenvalues (real and positive: the matrix is similar to
      B0^-1/2 M^-1 B0^-1/2).
    """
    parameters = case_parameters(case)
    robot = true_robot(case, parameters)
    reference = build_reference(parameters[TRAJECTORY], check=False).reference
    h = float(parameters[PLANT]["control_period_s"])
    b0 = np.array([parameters[controller_fqn(j)]["b0"] for j in JOINTS])
    scale = 1.0 / np.sqrt(b0)
    dyn = TruthDynamics(robot)
    steps = int(round(case.duration_s / h))
    held, free, modal = [], [], []
    for k in range(0, steps + 1, every):
        mass = dyn.mass_matrix(reference.sample(k * h)[0])
        inverse = np.linalg.inv(mass)
        held.append(1.0 / np.diag(mass) / b0)
        free.append(np.diag(inverse) / b0)
        modal.append(np.linalg.eigvalsh(scale[:, None] * inverse * scale[None, :]))
    held, free, modal = np.array(held), np.array(free), np.array(modal)
    return {
        "g_min": float(held.min()),
        "g_max": float(held.max()),
        "g_free_min": float(free.min()),
        "g_free_max": float(free.max()),
        "g_modal_min": float(modal.min()),
        "g_modal_max": float(modal.max()),
    }


def predict_stability(
    controller_bandwidth_rad_s: float,
    observer_bandwidth_rad_s: float,
    sample_time_s: float,
    g_min: float,
    g_max: float,
    gains: str = "discrete",
) -> dict[str, Any]:
    """The tuning tool's verdict for the gain-ratio interval [g_min, g_max].

    Returns
    -------
    dict
        ``sampled_range`` and ``continuous_range`` (stable g intervals of
        :func:`delta_ladrc.tuning.b0_mismatch_range`, sampled at h without delay and continuous
        Routh), ``predicted`` and ``predicted_continuous`` ('stable': the interval lies
        inside, 'unstable': wholly outside, 'straddles'), and the sampled loop's spectral
        radius at both ends (``radius_at_g_min``, ``radius_at_g_max``).
    """
    wc, wo = float(controller_bandwidth_rad_s), float(observer_bandwidth_rad_s)
    sampled = b0_mismatch_range(wc, wo, sample_time_s=sample_time_s, gains=gains, delay_samples=0)
    continuous = b0_mismatch_range(wc, wo)

    def verdict(rng) -> str:
        if rng.low < g_min and g_max < rng.high:
            return "stable"
        if g_max <= rng.low or g_min >= rng.high:
            return "unstable"
        return "straddles"

    radius = [
        spectral_radius(
            ladrc_discrete_closed_loop(wc, wo, 1.0, g, 0.0, 0.0, sample_time_s, gains, 0)
        )
        for g in (g_min, g_max)
    ]
    return {
        "sampled_range": [sampled.low, sampled.high],
        "continuous_range": [continuous.low, continuous.high],
        "predicted": verdict(sampled),
        "predicted_continuous": verdict(continuous),
        "radius_at_g_min": radius[0],
        "radius_at_g_max": radius[1],
    }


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


# --------------------------------------------------------------------------- study 1: sweep


@dataclass(frozen=True)
class SweepConfig:
    """The bandwidth grid and the sensor of the sweep."""

    controller_bandwidths_rad_s: tuple[float, ...] = (20.0, 30.0, 40.0, 60.0, 80.0)  # w_c
    observer_ratios: tuple[float, ...] = (3.0, 5.0, 8.0, 10.0)  # w_o / w_c [-]
    noise_std_rad: float = 20e-6  # rad, >= 0
    quantization_rad: float = 0.0  # rad, >= 0 (0: none)
    sensor_seed: int = 7
    duration_s: float = 5.0  # s
    scenario_path: str = str(DEFAULT_SCENARIO)

    def __post_init__(self) -> None:
        if not self.controller_bandwidths_rad_s or min(self.controller_bandwidths_rad_s) <= 0:
            raise StudyError("sweep.controller_bandwidths_rad_s: give values > 0 rad/s")
        if not self.observer_ratios or min(self.observer_ratios) <= 0:
            raise StudyError("sweep.observer_ratios: give values > 0")

    def cases(self) -> list[StudyCase]:
        return [
            StudyCase(
                "ladrc",
                wc,
                r * wc,
                noise_std_rad=self.noise_std_rad,
                quantization_rad=self.quantization_rad,
                sensor_seed=self.sensor_seed,
                duration_s=self.duration_s,
                scenario_path=self.scenario_path,
                noise_free_twin=True,
            )
            for r in self.observer_ratios
            for wc in self.controller_bandwidths_rad_s
        ]


def bandwidth_sweep(
    config: SweepConfig, processes: int = 2, mapper: Mapper | None = None
) -> dict[str, Any]:
    """Run the sweep; rows ordered by ratio then w_c, with the linear noise prediction."""
    cases = config.cases()
    throughput: dict[str, float] = {}
    summaries = run_cases(cases, processes, mapper=mapper, throughput=throughput)
    b0 = nominal_b0(config.scenario_path)
    h = load_scenario(config.scenario_path).control_period_s
    shipped = shipped_design(config.scenario_path)
    rows = []
    for case, s in zip(cases, summaries):
        wc, wo = case.controller_bandwidth_rad_s, case.observer_bandwidth_rad_s
        rows.append(
            {
                "w_c_rad_s": wc,
                "w_o_rad_s": wo,
                "ratio": wo / wc,
                "w_o_h": wo * h,
                "shipped": bool(abs(wc - shipped[0]) < 1e-9 and abs(wo - shipped[1]) < 1e-9),
                "noise_torque_linear_nm": linear_noise_torque_rms(
                    wc, wo, b0, b0, h, config.noise_std_rad
                ),
                **s,
            }
        )
    return {
        "config": dataclasses.asdict(config),
        "shipped": list(shipped),
        "b0_nominal": b0,
        "rows": rows,
        "exponents": sweep_exponents(rows),
        "throughput": throughput,
    }


def sweep_exponents(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Least-squares slopes of log(metric) against log(w_c) at each ratio w_o/w_c.

    ``{"RATIO": {"cartesian_rms_mm": p, "noise_torque_rms_nm": q}}``: error ~ w_c^p and noise
    torque ~ w_c^q along a line of the grid (NaN with fewer than two finite points).
    """
    out: dict[str, dict[str, float]] = {}
    for ratio in sorted({r["ratio"] for r in rows}):
        sel = [r for r in rows if r["ratio"] == ratio]
        fits = {}
        for key in ("cartesian_rms_mm", "noise_torque_rms_nm"):
            pts = [
                (math.log(r["w_c_rad_s"]), math.log(r[key]))
                for r in sel
                if key in r and math.isfinite(r[key]) and r[key] > 0
            ]
            fits[key] = float(np.polyfit(*zip(*pts), 1)[0]) if len(pts) >= 2 else math.nan
        out[f"{ratio:g}"] = fits
    return out


# --------------------------------------------------------------------------- study 2: Monte Carlo


@dataclass(frozen=True)
class MonteCarloConfig:
    """Uncertainty of the true plant and of b0, for LADRC and PID at the same w_c."""

    runs: int = 40  # paired draws, >= 1
    seed: int = 2024
    payload_kg: tuple[float, float] = (0.0, 4.0)  # uniform, kg
    viscous_scale: tuple[float, float] = (0.5, 1.5)  # uniform, -
    coulomb_scale: tuple[float, float] = (0.5, 1.5)  # uniform, -
    b0_scale: tuple[float, float] = (0.5, 2.0)  # log-uniform, -
    controller_bandwidth_rad_s: float = 40.0
    observer_bandwidth_rad_s: float = 200.0
    controllers: tuple[str, ...] = ("ladrc", "pid")
    duration_s: float = 5.0
    scenario_path: str = str(DEFAULT_SCENARIO)

    def __post_init__(self) -> None:
        if int(self.runs) != self.runs or self.runs < 1:
            raise StudyError(f"montecarlo.runs must be an integer >= 1, got {self.runs!r}")
        for name in ("payload_kg", "viscous_scale", "coulomb_scale", "b0_scale"):
            lo, hi = getattr(self, name)
            if not (0.0 <= lo <= hi) or (name == "b0_scale" and lo <= 0.0):
                raise StudyError(
                    f"montecarlo.{name} must be an interval 0 <= low <= high "
                    f"(b0_scale: low > 0), got {(lo, hi)}"
                )
        bad = [c for c in self.controllers if c not in CONTROLLERS]
        if bad or not self.controllers:
            raise StudyError(
                f"montecarlo.controllers must be from {CONTROLLERS}, got {self.controllers!r}"
            )

    def draws(self) -> list[dict[str, float]]:
        """The sampled plants, a function of ``seed`` and ``runs`` only."""
        rng = np.random.default_rng(self.seed)
        out = []
        for _ in range(self.runs):
            payload = rng.uniform(*self.payload_kg)
            viscous = rng.uniform(*self.viscous_scale)
            coulomb = rng.uniform(*self.coulomb_scale)
            b0 = math.exp(rng.uniform(math.log(self.b0_scale[0]), math.log(self.b0_scale[1])))
            out.append(
                {
                    "payload_kg": float(payload),
                    "viscous_scale": float(viscous),
                    "coulomb_scale": float(coulomb),
                    "b0_scale": float(b0),
                }
            )
        return out

    def cases(self) -> list[StudyCase]:
        return [
            StudyCase(
                c,
                self.controller_bandwidth_rad_s,
                self.observer_bandwidth_rad_s,
                b0_scale=d["b0_scale"],
                payload_kg=d["payload_kg"],
                viscous_friction_scale=d["viscous_scale"],
                coulomb_friction_scale=d["coulomb_scale"],
                duration_s=self.duration_s,
                scenario_path=self.scenario_path,
            )
            for d in self.draws()
            for c in self.controllers
        ]


def _quantile(values: np.ndarray, q: float) -> float:
    """A sample of ``values`` (inverted empirical CDF; an infinite value stays infinite)."""
    return float(np.quantile(np.asarray(values, dtype=float), q, method="inverted_cdf"))


def distribution_summary(values: Sequence[float], diverged: Sequence[bool]) -> dict[str, float]:
    """median, p95, max (diverged runs count as infinite error), mean of the bounded, diverged."""
    v = np.array([math.inf if d else x for x, d in zip(values, diverged)], dtype=float)
    bounded = v[np.isfinite(v)]
    return {
        "median": _quantile(v, 0.5),
        "p95": _quantile(v, 0.95),
        "max": float(np.max(v)),
        "mean_bounded": float(np.mean(bounded)) if bounded.size else math.nan,
        "diverged": int(np.sum(~np.isfinite(v))),
        "runs": int(v.size),
    }


def monte_carlo(
    config: MonteCarloConfig, processes: int = 2, mapper: Mapper | None = None
) -> dict[str, Any]:
    """Run the paired draws for every controller; per-run rows and per-controller statistics."""
    draws = config.draws()
    throughput: dict[str, float] = {}
    summaries = run_cases(config.cases(), processes, mapper=mapper, throughput=throughput)
    per: dict[str, list[dict[str, Any]]] = {c: [] for c in config.controllers}
    it = iter(summaries)
    for d in draws:
        for c in config.controllers:
            per[c].append({**d, **next(it)})
    stats = {
        c: distribution_summary(
            [r["cartesian_rms_mm"] for r in rows], [r["diverged"] for r in rows]
        )
        for c, rows in per.items()
    }
    out: dict[str, Any] = {
        "config": dataclasses.asdict(config),
        "draws": draws,
        "runs": per,
        "statistics": stats,
        "throughput": throughput,
    }
    if "ladrc" in per and "pid" in per:
        ratio = np.array(
            [
                a["cartesian_rms_mm"] / b["cartesian_rms_mm"]
                for a, b in zip(per["ladrc"], per["pid"])
            ]
        )
        out["paired_ratio_ladrc_over_pid"] = {
            "median": _quantile(ratio, 0.5),
            "min": float(np.min(ratio)),
            "max": float(np.max(ratio)),
            "ladrc_better": int(np.sum(ratio < 1.0)),
        }
        out["spearman_vs_cartesian_rms"] = {
            c: {
                k: _spearman([r[k] for r in rows], [r["cartesian_rms_mm"] for r in rows])
                for k in ("payload_kg", "viscous_scale", "coulomb_scale", "b0_scale")
            }
            for c, rows in per.items()
        }
    return out


def _spearman(x: Sequence[float], y: Sequence[float]) -> float:
    """Spearman rank correlation (ties are not expected for continuous draws)."""
    if len(x) < 3:
        return math.nan
    rx = np.argsort(np.argsort(np.asarray(x, dtype=float))).astype(float)
    ry = np.argsort(np.argsort(np.asarray(y, dtype=float))).astype(float)
    return float(np.corrcoef(rx, ry)[0, 1])


# --------------------------------------------------------------------------- study 3: stability


@dataclass(frozen=True)
class StabilityConfig:
    """Designs (w_c, w_o) and b0 scales spanning predicted-stable and -unstable loops."""

    designs: tuple[tuple[float, float], ...] = (
        (40.0, 120.0),
        (40.0, 200.0),
        (40.0, 400.0),
        (80.0, 800.0),
    )  # (w_c, w_o) [rad/s]
    b0_scales: tuple[float, ...] = (
        0.1,
        0.15,
        0.2,
        0.25,
        0.3,
        0.4,
        0.5,
        1.0,
        2.0,
        3.0,
        4.0,
        6.0,
        8.0,
        12.0,
    )
    duration_s: float = 5.0
    scenario_path: str = str(DEFAULT_SCENARIO)

    def __post_init__(self) -> None:
        if not self.designs or any(wc <= 0 or wo <= 0 for wc, wo in self.designs):
            raise StudyError("stability.designs: give (w_c, w_o) pairs > 0 rad/s")
        if not self.b0_scales or min(self.b0_scales) <= 0:
            raise StudyError("stability.b0_scales: give scales > 0")

    def cases(self) -> list[StudyCase]:
        return [
            StudyCase(
                "ladrc",
                wc,
                wo,
                b0_scale=s,
                duration_s=self.duration_s,
                scenario_path=self.scenario_path,
            )
            for wc, wo in self.designs
            for s in self.b0_scales
        ]


def _agreement(rows: list[dict[str, Any]], key: str) -> dict[str, int]:
    decided = [r for r in rows if r[key] != "straddles"]
    straddling = [r for r in rows if r[key] == "straddles"]
    return {
        "decided": len(decided),
        "agree": sum((r[key] == "unstable") == r["diverged"] for r in decided),
        "straddling": len(straddling),
        "straddling_diverged": sum(r["diverged"] for r in straddling),
    }


def stability_case(case: StudyCase) -> dict[str, Any]:
    """One case of the stability study, what a task runs: the simulation's ``summary``
    (:func:`case_summary`), the gain ratios along the reference (``gain``) and the two
    predictions (``held``: per joint, ``modal``)."""
    h = load_scenario(case.scenario_path).control_period_s
    wc, wo = case.controller_bandwidth_rad_s, case.observer_bandwidth_rad_s
    g = gain_ratio_along_reference(case)
    return {
        "summary": run_case(case),
        "gain": g,
        "held": predict_stability(wc, wo, h, g["g_min"], g["g_max"]),
        "modal": predict_stability(wc, wo, h, g["g_modal_min"], g["g_modal_max"]),
    }


def stability_study(
    config: StabilityConfig, processes: int = 2, mapper: Mapper | None = None
) -> dict[str, Any]:
    """Predict each case with the tuning tool, simulate it, compare.

    Two predictions per case: from the per-joint ratio g = (1/M_ii)/b0 (``predicted``, the
    single-joint reading) and from the modal ratios eig(M^-1 B0^-1) (``predicted_modal``);
    each with its sampled (h) and continuous verdict. ``counts`` gives the agreement of each.
    A case's predictions are made in its task, beside its simulation (:func:`stability_case`).
    """
    cases = config.cases()
    throughput: dict[str, float] = {}
    done = run_cases(cases, processes, stability_case, mapper, throughput)
    h = load_scenario(config.scenario_path).control_period_s
    rows = []
    for case, one in zip(cases, done):
        wc, wo = case.controller_bandwidth_rad_s, case.observer_bandwidth_rad_s
        s, g, held, modal = one["summary"], one["gain"], one["held"], one["modal"]
        rows.append(
            {
                "w_c_rad_s": wc,
                "w_o_rad_s": wo,
                "w_o_h": wo * h,
                "b0_scale": case.b0_scale,
                **g,
                **held,
                "predicted_modal": modal["predicted"],
                "predicted_modal_continuous": modal["predicted_continuous"],
                "radius_at_g_modal_min": modal["radius_at_g_min"],
                "radius_at_g_modal_max": modal["radius_at_g_max"],
                "observed": "diverged" if s["diverged"] else "bounded",
                **s,
            }
        )
    for r in rows:
        for key in ("predicted", "predicted_modal"):
            r[f"agree_{key}"] = (
                None if r[key] == "straddles" else (r[key] == "unstable") == r["diverged"]
            )
    counts = {
        "cases": len(rows),
        **{
            f"{key}": _agreement(rows, key)
            for key in (
                "predicted",
                "predicted_continuous",
                "predicted_modal",
                "predicted_modal_continuous",
            )
        },
    }
    return {
        "config": dataclasses.asdict(config),
        "rows": rows,
        "counts": counts,
        "throughput": throughput,
    }


# --------------------------------------------------------------------------- figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plain_ticks(ax, axes: str = "xy") -> None:
    """Log axes labelled 0.5, 1, 2 rather than 5 x 10^-1."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    fmt = FuncFormatter(lambda v, _: f"{v:g}")
    for name in axes:
        axis = ax.xaxis if name == "x" else ax.yaxis
        if (ax.get_xscale() if name == "x" else ax.get_yscale()) != "log":
            continue
        axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
        axis.set_major_formatter(fmt)
        axis.set_minor_formatter(NullFormatter())


def _null_format():
    from matplotlib.ticker import NullFormatter

    return NullFormatter()


def _plain_format():
    from matplotlib.ticker import FuncFormatter

    return FuncFormatter(lambda v, _: f"{v:g}")


def plot_sweep(sweep: dict[str, Any], path: Path) -> Path:
    """Three heat maps (w_c across, w_o/w_c down): error, torque RMS, noise torque."""
    plt = _plt()
    rows = sweep["rows"]
    wcs = sorted({r["w_c_rad_s"] for r in rows})
    ratios = sorted({r["ratio"] for r in rows})
    panels = [
        ("cartesian_rms_mm", "Cartesian error RMS [mm]", "viridis", True),
        ("torque_rms_nm", "torque RMS [N m]", "magma", False),
        (
            "noise_torque_rms_nm",
            "noise-induced torque RMS [N m]\nrms(u_noisy - u_noise-free)",
            "inferno",
            True,
        ),
    ]
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.2), constrained_layout=True)
    cfg = sweep["config"]
    for ax, (key, title, cmap, log) in zip(axes, panels):
        grid = np.full((len(ratios), len(wcs)), np.nan)
        for r in rows:
            grid[ratios.index(r["ratio"]), wcs.index(r["w_c_rad_s"])] = r[key]
        finite = np.where(np.isfinite(grid), grid, np.nan)
        positive = finite[finite > 0]
        from matplotlib.colors import LogNorm, Normalize

        if not positive.size:
            norm = None
        elif log:
            norm = LogNorm(vmin=positive.min(), vmax=positive.max())
        else:
            norm = Normalize(vmin=positive.min(), vmax=positive.max())
        im = ax.imshow(finite, origin="lower", cmap=cmap, norm=norm, aspect="auto")
        label = title.split("\n")[0] + (" (log scale)" if log else "")
        bar = fig.colorbar(im, ax=ax, shrink=0.85, label=label, format=_plain_format())
        bar.ax.yaxis.set_minor_formatter(_null_format())
        for i in range(len(ratios)):
            for j in range(len(wcs)):
                v = grid[i, j]
                text = "div." if not np.isfinite(v) else f"{v:.3g}"
                rgba = im.cmap(im.norm(v)) if np.isfinite(v) else (1, 1, 1, 1)
                light = 0.299 * rgba[0] + 0.587 * rgba[1] + 0.114 * rgba[2] > 0.55
                ax.text(
                    j,
                    i,
                    text,
                    ha="center",
                    va="center",
                    fontsize=9,
                    color="black" if light else "white",
                )
        for r in rows:
            if r["shipped"]:
                ax.add_patch(
                    plt.Rectangle(
                        (wcs.index(r["w_c_rad_s"]) - 0.5, ratios.index(r["ratio"]) - 0.5),
                        1,
                        1,
                        fill=False,
                        edgecolor="cyan",
                        linewidth=3,
                        label="shipped (controllers.yaml)",
                    )
                )
        ax.set_xticks(range(len(wcs)), [f"{w:g}" for w in wcs])
        ax.set_yticks(range(len(ratios)), [f"{q:g}" for q in ratios])
        ax.set_xlabel("controller bandwidth w_c [rad/s]")
        ax.set_ylabel("observer / controller bandwidth w_o / w_c [-]")
        ax.set_title(title, fontsize=11)
        ax.legend(loc="upper left", fontsize=8, framealpha=0.8)
    fig.suptitle(
        f"LADRC bandwidth sweep on {Path(cfg['scenario_path']).stem}, sensor noise "
        f"{cfg['noise_std_rad'] * 1e6:g} urad std (seed {cfg['sensor_seed']}), "
        f"quantization {'none' if cfg['quantization_rad'] == 0 else cfg['quantization_rad']}"
        f", metrics over t >= entry time",
        fontsize=12,
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_sweep_lines(sweep: dict[str, Any], path: Path) -> Path:
    """Error and noise torque against w_c, one line per ratio (noisy and noise-free error)."""
    plt = _plt()
    rows = sweep["rows"]
    ratios = sorted({r["ratio"] for r in rows})
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), constrained_layout=True)
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(ratios)))
    for color, q in zip(colors, ratios):
        sel = sorted((r for r in rows if r["ratio"] == q), key=lambda r: r["w_c_rad_s"])
        wc = [r["w_c_rad_s"] for r in sel]
        axes[0].plot(
            wc,
            [r["cartesian_rms_mm"] for r in sel],
            "o-",
            color=color,
            label=f"w_o/w_c = {q:g}, with noise",
        )
        axes[0].plot(
            wc,
            [r["cartesian_rms_clean_mm"] for r in sel],
            "s--",
            color=color,
            alpha=0.6,
            label=f"w_o/w_c = {q:g}, noise-free",
        )
        axes[1].plot(
            wc,
            [r["noise_torque_rms_nm"] for r in sel],
            "o-",
            color=color,
            label=f"w_o/w_c = {q:g}, simulated",
        )
        axes[1].plot(
            wc,
            [r["noise_torque_linear_nm"] for r in sel],
            "x:",
            color=color,
            label=f"w_o/w_c = {q:g}, linear prediction",
        )
    for r in rows:
        if r["shipped"]:
            axes[0].plot(
                r["w_c_rad_s"],
                r["cartesian_rms_mm"],
                "*",
                ms=18,
                mfc="none",
                mec="red",
                mew=2,
                label="shipped",
            )
            axes[1].plot(
                r["w_c_rad_s"],
                r["noise_torque_rms_nm"],
                "*",
                ms=18,
                mfc="none",
                mec="red",
                mew=2,
                label="shipped",
            )
    axes[0].set(
        xscale="log",
        yscale="log",
        xlabel="controller bandwidth w_c [rad/s]",
        ylabel="Cartesian error RMS [mm]",
        title="tracking error (figure-8 + triangle disturbance)",
    )
    axes[1].set(
        xscale="log",
        yscale="log",
        xlabel="controller bandwidth w_c [rad/s]",
        ylabel="noise-induced torque RMS [N m]",
        title="noise in the command: simulated vs single-joint linear loop",
    )
    wcs = sorted({r["w_c_rad_s"] for r in rows})
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
        _plain_ticks(ax, "y")
        ax.set_xticks(wcs, [f"{w:g}" for w in wcs])
        ax.xaxis.set_minor_formatter(_null_format())
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_monte_carlo(mc: dict[str, Any], path: Path) -> Path:
    """ECDF of the Cartesian RMS error per controller, and the error against the b0 scale."""
    plt = _plt()
    cfg = mc["config"]
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), constrained_layout=True)
    styles = {"ladrc": ("tab:blue", "LADRC"), "pid": ("tab:orange", "PID (matched, feedforward)")}
    finite_all = [
        r["cartesian_rms_mm"]
        for rows in mc["runs"].values()
        for r in rows
        if math.isfinite(r["cartesian_rms_mm"])
    ]
    top = max(finite_all) * 1.5 if finite_all else 1.0
    for c, rows in mc["runs"].items():
        color, label = styles.get(c, (None, c))
        st = mc["statistics"][c]
        v = np.sort([r["cartesian_rms_mm"] if not r["diverged"] else math.inf for r in rows])
        y = np.concatenate([[0.0], np.arange(1, len(v) + 1) / len(v)])
        shown = np.where(np.isfinite(v), v, top)
        shown = np.concatenate([[shown[0]], shown])
        axes[0].step(
            shown,
            y,
            where="post",
            color=color,
            lw=2,
            label=f"{label}: median {st['median']:.3g}, p95 {st['p95']:.3g}, "
            f"max {st['max']:.3g} mm, diverged {st['diverged']}/{st['runs']}",
        )
        axes[0].axvline(st["median"], color=color, ls=":", alpha=0.7)
        x = [r["b0_scale"] for r in rows]
        yy = [r["cartesian_rms_mm"] if not r["diverged"] else top for r in rows]
        sc = axes[1].scatter(
            x,
            yy,
            c=[r["payload_kg"] for r in rows],
            cmap="viridis",
            vmin=cfg["payload_kg"][0],
            vmax=cfg["payload_kg"][1],
            marker="o" if c == "ladrc" else "^",
            edgecolors=color,
            linewidths=1.2,
            s=40,
            label=label,
        )
    fig.colorbar(sc, ax=axes[1], label="true payload [kg] (nominal 2 kg)")
    axes[0].set(
        xscale="log",
        xlabel="Cartesian error RMS [mm] (log)",
        ylabel="fraction of runs with error <= x",
        title=f"ECDF over {cfg['runs']} paired draws (seed {cfg['seed']})",
    )
    axes[0].set_ylim(0.0, 1.02)
    axes[0].legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.13))
    axes[1].set(
        xscale="log",
        yscale="log",
        xlabel="controllers' b0 / nominal b0 [-] (log)",
        ylabel="Cartesian error RMS [mm] (log)",
        title="error against the b0 error (colour: payload)",
    )
    axes[1].legend(fontsize=8)
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        _plain_ticks(ax)
    if any(r["diverged"] for rows in mc["runs"].values() for r in rows):
        axes[0].axvline(top, color="gray", ls="--", lw=1)
        axes[0].annotate("diverged", (top, 0.05), rotation=90, fontsize=8, color="gray")
    fig.suptitle(
        f"Monte Carlo on {Path(cfg['scenario_path']).stem}: payload U"
        f"{tuple(cfg['payload_kg'])} kg, viscous and Coulomb friction x U"
        f"{tuple(cfg['viscous_scale'])}, b0 x log-U{tuple(cfg['b0_scale'])}; "
        f"w_c = {cfg['controller_bandwidth_rad_s']:g} rad/s, LADRC w_o = "
        f"{cfg['observer_bandwidth_rad_s']:g} rad/s",
        fontsize=11,
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_stability(st: dict[str, Any], path: Path) -> Path:
    """Per design: the predicted stable band of g = k0/b0, and per case its g intervals (thick:
    per joint 1/M_ii, thin: modal), coloured by what the simulation did."""
    plt = _plt()
    rows = st["rows"]
    designs = list(dict.fromkeys((r["w_c_rad_s"], r["w_o_rad_s"]) for r in rows))
    ncols = 2 if len(designs) > 1 else 1
    nrows = int(math.ceil(len(designs) / ncols))
    per = max(sum(1 for r in rows if (r["w_c_rad_s"], r["w_o_rad_s"]) == d) for d in designs)
    fig, axes = plt.subplots(
        nrows,
        ncols,
        figsize=(8 * ncols, 0.33 * per * nrows + 2.2 * nrows),
        sharex=True,
        constrained_layout=True,
        squeeze=False,
    )
    g_all = [r["g_modal_min"] for r in rows] + [r["g_modal_max"] for r in rows]
    lo_x, hi_x = min(g_all) / 1.5, max(g_all) * 1.5
    symbol = {"stable": "S", "unstable": "U", "straddles": "~"}
    for ax, (wc, wo) in zip(axes.flat, designs):
        sel = sorted(
            (r for r in rows if (r["w_c_rad_s"], r["w_o_rad_s"]) == (wc, wo)),
            key=lambda r: -r["b0_scale"],
        )
        s_lo, s_hi = sel[0]["sampled_range"]
        c_lo, c_hi = sel[0]["continuous_range"]
        ax.axvspan(
            max(s_lo, lo_x),
            min(s_hi, hi_x),
            color="tab:green",
            alpha=0.15,
            label="predicted stable g (sampled loop at h)",
        )
        for x in (c_lo, c_hi):
            ax.axvline(x, color="tab:green", ls="--", lw=1)
        ax.plot([], [], color="tab:green", ls="--", lw=1, label="continuous Routh edges")
        for y, r in enumerate(sel):
            color = "tab:red" if r["diverged"] else "tab:blue"
            ax.plot([r["g_modal_min"], r["g_modal_max"]], [y, y], color=color, lw=1.2)
            ax.plot([r["g_min"], r["g_max"]], [y, y], color=color, lw=5, solid_capstyle="butt")
            ax.plot(r["g_modal_max"], y, "X" if r["diverged"] else "o", color=color, ms=7)
            wrong = [
                name
                for key, name in (("agree_predicted", "joint"), ("agree_predicted_modal", "modal"))
                if r[key] is False
            ]
            ax.annotate(
                f"b0 x{r['b0_scale']:g}  [{symbol[r['predicted']]}/"
                f"{symbol[r['predicted_modal']]}]"
                + (f" wrong: {', '.join(wrong)}" if wrong else ""),
                (r["g_modal_max"], y),
                textcoords="offset points",
                xytext=(8, -3),
                fontsize=7.5,
                color="black" if not wrong else "darkred",
            )
        ax.plot([], [], "o-", color="tab:blue", label="simulation bounded")
        ax.plot([], [], "X-", color="tab:red", label="simulation diverged")
        ax.set_title(
            f"w_c = {wc:g}, w_o = {wo:g} rad/s (w_o/w_c = {wo / wc:g}, w_o h = "
            f"{sel[0]['w_o_h']:g})\nstable g in ({s_lo:.3g}, {s_hi:.3g}) sampled, "
            f"({c_lo:.3g}, {c_hi:.3g}) Routh",
            fontsize=9.5,
        )
        ax.set_yticks([])
        ax.set_ylim(-0.8, len(sel) - 0.2)
        ax.grid(True, axis="x", which="both", alpha=0.3)
        ax.set_xscale("log")
        ax.set_xlim(lo_x, hi_x)
        _plain_ticks(ax, "x")
        ax.set_xlabel("gain ratio g = k0 / b0 along the reference [-]")
    for ax in list(axes.flat)[len(designs) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7.5, loc="upper left")
    c = st["counts"]
    j, m = c["predicted"], c["predicted_modal"]
    fig.suptitle(
        "Tuning-tool stability prediction vs simulation (LADRC, "
        f"{Path(st['config']['scenario_path']).stem}). Thick: per-joint g = (1/M_ii)/b0; "
        "thin: modal g = eig(M^-1)/b0; [per-joint/modal prediction: S stable, "
        "U unstable, ~ straddles an edge]\n"
        f"per-joint: {j['agree']}/{j['decided']} decided agree, {j['straddling']} "
        f"straddle ({j['straddling_diverged']} diverged);  modal: {m['agree']}/"
        f"{m['decided']} decided agree, {m['straddling']} straddle "
        f"({m['straddling_diverged']} diverged)",
        fontsize=10.5,
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- reports


def _num(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, dict):
        return {k: _num(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_num(v) for v in value]
    if isinstance(value, (np.floating, np.integer)):
        return _num(value.item())
    return value


def _f(value: float, digits: int = 3) -> str:
    if isinstance(value, str):
        return value
    if not math.isfinite(value):
        return "inf" if value > 0 else str(value)
    return f"{value:.{digits}g}"


def sweep_table(sweep: dict[str, Any]) -> str:
    lines = [
        "| w_c [rad/s] | w_o/w_c | w_o [rad/s] | w_o h | Cart. RMS [mm] | noise-free [mm] "
        "| torque RMS [N m] | noise torque [N m] | linear pred. [N m] | torque step RMS "
        "[N m] | verdict |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in sweep["rows"]:
        mark = " **(shipped)**" if r["shipped"] else ""
        lines.append(
            f"| {r['w_c_rad_s']:g}{mark} | {r['ratio']:g} | {r['w_o_rad_s']:g} | {r['w_o_h']:g} | "
            f"{_f(r['cartesian_rms_mm'])} | {_f(r['cartesian_rms_clean_mm'])} | "
            f"{_f(r['torque_rms_nm'])} | {_f(r['noise_torque_rms_nm'])} | "
            f"{_f(r['noise_torque_linear_nm'])} | {_f(r['torque_step_rms_nm'])} | {r['verdict']} |"
        )
    return "\n".join(lines)


def monte_carlo_table(mc: dict[str, Any]) -> str:
    lines = [
        "| controller | median [mm] | p95 [mm] | max [mm] | mean of bounded [mm] | diverged |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for c, s in mc["statistics"].items():
        lines.append(
            f"| {c} | {_f(s['median'])} | {_f(s['p95'])} | {_f(s['max'])} | "
            f"{_f(s['mean_bounded'])} | {s['diverged']}/{s['runs']} |"
        )
    if "paired_ratio_ladrc_over_pid" in mc:
        p = mc["paired_ratio_ladrc_over_pid"]
        lines.append("")
        lines.append(
            f"Paired LADRC/PID Cartesian RMS ratio: median {_f(p['median'])}, range "
            f"[{_f(p['min'])}, {_f(p['max'])}]; LADRC better in {p['ladrc_better']} of "
            f"{mc['config']['runs']} draws."
        )
        lines.append("")
        lines.append(
            "Spearman rank correlation of the Cartesian RMS with each uncertain parameter:"
        )
        lines.append("")
        lines.append("| controller | payload | viscous | Coulomb | b0 scale |")
        lines.append("|---|---:|---:|---:|---:|")
        for c, s in mc["spearman_vs_cartesian_rms"].items():
            lines.append(
                f"| {c} | {_f(s['payload_kg'], 2)} | {_f(s['viscous_scale'], 2)} | "
                f"{_f(s['coulomb_scale'], 2)} | {_f(s['b0_scale'], 2)} |"
            )
    return "\n".join(lines)


def stability_table(st: dict[str, Any]) -> str:
    def agree(value: bool | None) -> str:
        return "-" if value is None else ("yes" if value else "**NO**")

    lines = [
        "| w_c | w_o | w_o h | b0 scale | g joint (1/M_ii)/b0 | g modal eig(M^-1)/b0 "
        "| sampled stable g | pred. joint | pred. modal | Routh joint/modal "
        "| rho at modal g ends | observed | reason | Cart. RMS [mm] | sat. last s | growth "
        "| agree joint | agree modal |",
        "|---:|---:|---:|---:|---|---|---|---|---|---|---|---|---|---:|---:|---:|---|---|",
    ]
    for r in st["rows"]:
        lines.append(
            f"| {r['w_c_rad_s']:g} | {r['w_o_rad_s']:g} | {r['w_o_h']:g} | {r['b0_scale']:g} | "
            f"{r['g_min']:.3f}-{r['g_max']:.3f} | {r['g_modal_min']:.3f}-{r['g_modal_max']:.3f} | "
            f"({r['sampled_range'][0]:.3g}, {r['sampled_range'][1]:.3g}) | {r['predicted']} | "
            f"{r['predicted_modal']} | {r['predicted_continuous']}/"
            f"{r['predicted_modal_continuous']} | {r['radius_at_g_modal_min']:.4f}, "
            f"{r['radius_at_g_modal_max']:.4f} | {r['observed']} | {r['verdict']} | "
            f"{_f(r['cartesian_rms_mm'])} | {r['last_saturated_fraction']:.2f} | "
            f"{_f(r['growth'])} | {agree(r['agree_predicted'])} | "
            f"{agree(r['agree_predicted_modal'])} |"
        )
    lines.append("")
    lines.append("Agreement counts:")
    lines.append("")
    for key, label in (
        ("predicted", "per-joint g, sampled"),
        ("predicted_continuous", "per-joint g, continuous Routh"),
        ("predicted_modal", "modal g, sampled"),
        ("predicted_modal_continuous", "modal g, continuous Routh"),
    ):
        c = st["counts"][key]
        lines.append(
            f"- {label}: {c['agree']} of {c['decided']} decided cases agree with the "
            f"simulation; {c['straddling']} straddle an edge along the trajectory "
            f"({c['straddling_diverged']} of them diverged)."
        )
    lines += ["", *stability_findings(st)]
    return "\n".join(lines)


def stability_findings(st: dict[str, Any]) -> list[str]:
    """Plain-text reading of the disagreements and the straddling cases (Markdown bullets)."""
    rows = st["rows"]
    out = ["Where prediction and simulation part:", ""]
    wrong = [r for r in rows if r["agree_predicted"] is False]
    coupled = [
        r
        for r in wrong
        if r["g_modal_max"] >= r["sampled_range"][1] or r["g_modal_min"] <= r["sampled_range"][0]
    ]
    if wrong:
        out.append(
            f"- The per-joint ratio (1/M_ii)/b0 misses {len(wrong)} case(s) ("
            + ", ".join(
                f"w_c {r['w_c_rad_s']:g}/w_o {r['w_o_rad_s']:g} b0 x{r['b0_scale']:g}"
                for r in wrong
            )
            + f"): predicted {', '.join(sorted({r['predicted'] for r in wrong}))}, simulated "
            f"{', '.join(sorted({r['verdict'] for r in wrong}))}. In {len(coupled)} of them the "
            "modal ratio eig(M^-1)/b0 leaves the predicted stable range: the joints are coupled "
            "(M has negative off-diagonal terms: in the mode with all three arms moving together, "
            "the platform's vertical motion, the gain eig_max(M^-1) reaches "
            f"{max(r['g_modal_max'] / r['g_max'] for r in rows):.2f}x the largest per-joint "
            "1/M_ii), so the loop is unstable in that mode while each joint, read alone, looks "
            "stable."
        )
    else:
        out.append("- The per-joint ratio (1/M_ii)/b0 makes no wrong call on the decided cases.")
    mwrong = [r for r in rows if r["agree_predicted_modal"] is False]
    out.append(
        f"- The modal prediction makes {len(mwrong)} wrong call(s) on "
        f"{st['counts']['predicted_modal']['decided']} decided cases."
        if mwrong
        else f"- The modal prediction agrees on all {st['counts']['predicted_modal']['decided']}"
        " decided cases."
    )
    strad = [r for r in rows if r["predicted_modal"] == "straddles"]
    calm = [r for r in strad if not r["diverged"]]
    if strad:
        out.append(
            f"- {len(strad)} case(s) straddle an edge (the frozen-pose prediction changes along "
            f"the trajectory); {len(strad) - len(calm)} diverged, {len(calm)} stayed bounded"
            + (
                " ("
                + ", ".join(
                    f"w_c {r['w_c_rad_s']:g}/w_o {r['w_o_rad_s']:g} b0 x{r['b0_scale']:g}"
                    for r in calm
                )
                + ")"
                if calm
                else ""
            )
            + ". A time-varying loop that is unstable over part of the cycle can still stay "
            "bounded if it leaves the unstable poses before the oscillation builds up; the "
            "frozen-pose analysis cannot decide these."
        )
    sat = [
        r
        for r in rows
        if r["verdict"] == "saturation locked"
        and math.isfinite(r["cartesian_rms_mm"])
        and r["cartesian_rms_mm"] < 20.0
    ]
    if sat:
        out.append(
            f"- {len(sat)} diverged case(s) keep a small position error (< 20 mm RMS) because "
            "the torque limit caps the unstable high-frequency mode into a limit cycle: the "
            "command chatters between +-limit (saturated most of the last second), which a "
            "linear analysis calls unstable and a real drive would not survive."
        )
    cont = [r for r in rows if r["predicted_modal_continuous"] == "stable" and r["diverged"]]
    if cont:
        out.append(
            f"- Sampling: {len(cont)} case(s) are stable for the continuous Routh test on the "
            "modal ratio but diverge ("
            + ", ".join(
                f"w_c {r['w_c_rad_s']:g}/w_o {r['w_o_rad_s']:g} b0 x{r['b0_scale']:g}, "
                f"w_o h = {r['w_o_h']:g}"
                for r in cont
            )
            + "); the sampled analysis at h moves the upper edge down and calls them correctly"
            " or straddling."
        )
    return out


def write_outputs(results: dict[str, Any], out_dir: Path) -> dict[str, str]:
    """Figures (PNG), summary.json and summary.md in ``out_dir``; returns the paths written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths: dict[str, str] = {}
    md = [
        "# Studies beyond the paper (offline closed loop)",
        "",
        f"Command: `{results['command']}`; run time {results['wall_time_s']:.1f} s on "
        f"{results['processes']} process(es).",
        "",
    ]
    for name in STUDIES:
        if "throughput" in results.get(name, {}):
            md += [f"- {name}: {throughput_line(results[name]['throughput'])}"]
    md += [""] if any("throughput" in results.get(n, {}) for n in STUDIES) else []
    if "sweep" in results:
        s = results["sweep"]
        paths["sweep_heatmaps"] = str(plot_sweep(s, out_dir / "sweep_heatmaps.png"))
        paths["sweep_lines"] = str(plot_sweep_lines(s, out_dir / "sweep_lines.png"))
        cfg = s["config"]
        md += [
            "## 1. Bandwidth sweep (LADRC)",
            "",
            f"Scenario {Path(cfg['scenario_path']).stem}, {cfg['duration_s']:g} s, sensor "
            f"noise {cfg['noise_std_rad'] * 1e6:g} urad std (seed {cfg['sensor_seed']}), "
            f"quantization {cfg['quantization_rad']:g} rad (0: none); nominal b0 "
            f"{s['b0_nominal']:.4g} rad/s^2 per N m. Noise torque = rms(u_noisy - "
            f"u_noise-free); linear pred. = the single-joint sampled loop's response to white "
            f"noise (k0 = b0); torque step = rms(u_k - u_k-1).",
            "",
            sweep_table(s),
            "",
            "Power-law slopes along w_c at each w_o/w_c "
            "(error ~ w_c^p, noise torque ~ w_c^q): "
            + "; ".join(
                f"{k}: p = {v['cartesian_rms_mm']:.2f}, q = {v['noise_torque_rms_nm']:.2f}"
                for k, v in s.get("exponents", {}).items()
            )
            + ".",
            "",
            f"![sweep]({Path(paths['sweep_heatmaps']).name})",
            f"![sweep lines]({Path(paths['sweep_lines']).name})",
            "",
        ]
    if "montecarlo" in results:
        m = results["montecarlo"]
        paths["montecarlo"] = str(plot_monte_carlo(m, out_dir / "montecarlo.png"))
        cfg = m["config"]
        md += [
            "## 2. Monte Carlo robustness",
            "",
            f"{cfg['runs']} paired draws (seed {cfg['seed']}) on "
            f"{Path(cfg['scenario_path']).stem}, {cfg['duration_s']:g} s: true payload "
            f"U{tuple(cfg['payload_kg'])} kg, viscous and Coulomb friction scaled by "
            f"U{tuple(cfg['viscous_scale'])}, controllers' b0 scaled log-uniformly in "
            f"{tuple(cfg['b0_scale'])}; no sensor noise. LADRC w_c "
            f"{cfg['controller_bandwidth_rad_s']:g}, w_o {cfg['observer_bandwidth_rad_s']:g} "
            f"rad/s; PID matched at the same w_c on J_n = 1/b0 with the same reference "
            f"feedforward. Cartesian RMS error after the entry time; a diverged run counts as "
            f"infinite.",
            "",
            monte_carlo_table(m),
            "",
            f"![montecarlo]({Path(paths['montecarlo']).name})",
            "",
        ]
    if "stability" in results:
        st = results["stability"]
        paths["stability"] = str(plot_stability(st, out_dir / "stability.png"))
        md += [
            "## 3. Stability prediction vs simulation (LADRC)",
            "",
            "g = k0/b0 along the reference, truth model: per joint k0 = 1/M_ii (the other "
            "joints held), modal k0 = eig(M^-1) (the linearised three-joint loop with the "
            "same w_c, w_o on every joint splits into these modal loops). Prediction: the "
            "sampled loop of delta_ladrc.tuning.b0_mismatch_range (h, no delay, plant "
            "k0/s^2); rho = its spectral radius at the ends of the modal g interval; Routh = "
            "the continuous polynomial (eq. 18). Observed: divergence_verdict (non-finite; "
            "saturation locked over > 50 % of the last second; error growth > 3x and "
            "> 10 mrad; or last-second joint RMS > 50 mrad).",
            "",
            stability_table(st),
            "",
            f"![stability]({Path(paths['stability']).name})",
            "",
        ]
    (out_dir / "summary.md").write_text("\n".join(md) + "\n")
    paths["summary_md"] = str(out_dir / "summary.md")
    (out_dir / "summary.json").write_text(json.dumps(_num(results), indent=1) + "\n")
    paths["summary_json"] = str(out_dir / "summary.json")
    return paths


def _denum(value: Any) -> Any:
    if isinstance(value, str) and value in ("inf", "-inf", "nan"):
        return float(value)
    if isinstance(value, dict):
        return {k: _denum(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_denum(v) for v in value]
    return value


def load_summary(path: Path) -> dict[str, Any]:
    """A summary.json back as the results mapping (the strings 'inf' and 'nan' as floats)."""
    return _denum(json.loads(Path(path).read_text()))


# --------------------------------------------------------------------------- command line


def configs(
    quick: bool, seed: int, scenario: str
) -> tuple[SweepConfig, MonteCarloConfig, StabilityConfig]:
    """The three studies' configurations (``quick``: a smaller grid, fewer runs, 3 s runs)."""
    if quick:
        return (
            SweepConfig(
                (20.0, 40.0, 80.0),
                (3.0, 5.0, 10.0),
                duration_s=3.0,
                sensor_seed=seed,
                scenario_path=scenario,
            ),
            MonteCarloConfig(runs=8, seed=seed, duration_s=3.0, scenario_path=scenario),
            StabilityConfig(
                designs=((40.0, 200.0), (80.0, 800.0)),
                b0_scales=(0.1, 0.2, 0.5, 1.0, 2.0, 8.0),
                duration_s=3.0,
                scenario_path=scenario,
            ),
        )
    return (
        SweepConfig(sensor_seed=seed, scenario_path=scenario),
        MonteCarloConfig(seed=seed, scenario_path=scenario),
        StabilityConfig(scenario_path=scenario),
    )


def throughput_line(t: dict[str, float]) -> str:
    """``simulated_s in wall_s on cores: per_core`` as one line."""
    return (
        f"{t['simulated_s']:.0f} simulated s in {t['wall_s']:.1f} s wall on {t['cores']} "
        f"core(s): throughput={t['per_core']:.2f} simulated s per wall s per core"
    )


def _say(line: str) -> None:
    print(line, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    args_in = list(sys.argv[1:] if argv is None else argv)
    if args_in[:1] == ["frontier"]:  # its own options: delta_bringup.frontier
        from delta_bringup.frontier import main as frontier_main

        return frontier_main(args_in[1:])
    if args_in[:1] == ["delay"]:  # its own options: delta_bringup.delay_study (needs root)
        from delta_bringup.delay_study import main as delay_main

        return delay_main(args_in[1:])
    parser = argparse.ArgumentParser(
        prog="scripts/studies",
        description="Bandwidth sweep, Monte Carlo robustness and stability prediction vs "
        "simulation on the offline closed loop; PNG figures, summary.json and "
        "summary.md in --out. Two more studies take their own options: "
        "`scripts/studies frontier --help` (the error vs noise-torque frontiers of LADRC and "
        "PID) and `scripts/studies delay --help` (error and stability against the delay of an "
        "emulated network, needs root).",
        epilog="studies: sweep, montecarlo, stability, all (these three), frontier, delay",
    )
    parser.add_argument("study", nargs="?", default="all", choices=(*STUDIES, "all"))
    parser.add_argument("--out", type=Path, default=Path("runs/studies"), help="output directory")
    parser.add_argument(
        "--quick", action="store_true", help="smaller grids, fewer and shorter runs"
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=7,
        help="seed of the sweep's sensor noise and of the Monte Carlo draws",
    )
    parser.add_argument("--runs", type=int, help="Monte Carlo draws (default 40, --quick 8)")
    add_cluster_arguments(parser, "one per core", aliases=("--processes",))
    parser.add_argument(
        "--batch",
        type=int,
        help="simulations per Dask task (default: about 4 tasks per worker thread)",
    )
    parser.add_argument(
        "--serial", action="store_true", help="every simulation in this process, no Dask"
    )
    parser.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    parser.add_argument(
        "--replot",
        action="store_true",
        help="no simulation: redraw the figures and summary.md from --out/summary.json",
    )
    args = parser.parse_args(args_in)
    if args.replot:
        try:
            paths = write_outputs(load_summary(args.out / "summary.json"), args.out)
        except (OSError, ValueError, KeyError) as error:
            print(
                f"[studies] refused: cannot replot from {args.out / 'summary.json'}: {error}",
                file=sys.stderr,
            )
            return 2
        for key, value in paths.items():
            print(f"[studies] wrote {key}: {value}")
        return 0
    if args.batch is not None and args.batch < 1:
        parser.error(f"--batch must be >= 1, got {args.batch}")
    if not 0 <= args.seed < 2**31:
        parser.error(f"--seed must be in [0, 2^31), got {args.seed}")
    started = time.perf_counter()
    try:
        sweep_cfg, mc_cfg, st_cfg = configs(args.quick, args.seed, str(args.scenario.resolve()))
        if args.runs is not None:
            mc_cfg = dataclasses.replace(mc_cfg, runs=args.runs)
        # the feasibility check of the nominal reference runs once, up front
        node_parameters(load_scenario(args.scenario), "ladrc", check_feasibility=True)
        studies = STUDIES if args.study == "all" else (args.study,)
        results: dict[str, Any] = {}
        timings = {}
        with contextlib.ExitStack() as stack:
            mapper = None
            if not args.serial:
                client = stack.enter_context(
                    make_client(args.scheduler, args.workers, say=_say, cores_per_task=1)
                )
                mapper = BatchMap(client, args.batch, say=_say)
            results["processes"] = 1 if mapper is None else mapper.cores
            results["engine"] = "serial" if mapper is None else "dask"
            for name in studies:
                t0 = time.perf_counter()
                print(f"[studies] {name} ...", flush=True)
                if name == "sweep":
                    results[name] = bandwidth_sweep(sweep_cfg, 1, mapper)
                    print(sweep_table(results[name]))
                elif name == "montecarlo":
                    results[name] = monte_carlo(mc_cfg, 1, mapper)
                    print(monte_carlo_table(results[name]))
                else:
                    results[name] = stability_study(st_cfg, 1, mapper)
                    print(stability_table(results[name]))
                timings[name] = time.perf_counter() - t0
                print(f"[studies] {name}: {timings[name]:.1f} s", flush=True)
                print(f"[studies] {name}: {throughput_line(results[name]['throughput'])}")
        results["timings_s"] = timings
        results["wall_time_s"] = time.perf_counter() - started
        results["command"] = "scripts/studies " + " ".join(
            sys.argv[1:] if argv is None else list(argv)
        )
        paths = write_outputs(results, args.out)
    except USER_ERRORS as error:
        print(f"[studies] refused: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # a scheduler that cannot be reached
        print(f"[studies] refused: {type(error).__name__}: {error}", file=sys.stderr)
        return 2
    for key, value in paths.items():
        print(f"[studies] wrote {key}: {value}")
    print(f"[studies] total {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
