"""Monte Carlo through the node graph (``scripts/experiment --montecarlo N --seed S``).

Draw i of N (i = 0..N-1) comes from its own generator, ``numpy.random.default_rng([S, i])``, so
it depends on (S, i) only: not on N, on the order the runs finish in, or on which host ran
them. In that order, each draw takes

    payload_kg        ~ U(payload_kg)             true payload [kg] (plant and the trajectory's
                                                  feasibility model; the controllers keep the
                                                  scenario's nominal payload)
    viscous_scale     ~ U(viscous_scale)          true F_v = scale * robot.yaml's
    coulomb_scale     ~ U(coulomb_scale)          true F_c = scale * robot.yaml's
    b0_scale          ~ log-U(b0_scale)           controllers' b0 = scale * nominal b0
    phase_offset_rad  ~ U(0, 2 pi)                added to every joint's disturbance phase
    noise_std_rad     ~ U(noise_std_rad)          joint-angle sensor noise std [rad]
    sensor_seed       ~ integers [0, 2^31)        seed of that noise

and is run once per controller (paired draws: PID and LADRC see the same plant, disturbance and
noise), each as a lockstep bring-up on the Dask engine (``delta_studies.engine``). The summary
gives, per controller, the mean, standard deviation and percentiles of the tracking metrics over
the runs that finished, and the paired LADRC / PID ratio of the Cartesian RMS error.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from delta_bringup.compose import TRAJECTORY
from delta_bringup.controllers import ControllerSpec
from delta_bringup.errors import ConfigError
from delta_bringup.scenario import CONTROLLERS, ModelError, load_scenario
from delta_sim.closed_loop import SensorModel
from delta_sim.params import load_robot_params
from delta_studies.engine import RunTask

SUMMARY_KEYS = ("cartesian_rms_mm", "cartesian_max_mm", "joint_rms_mrad", "torque_rms_nm")
PERCENTILES = (5, 50, 95)


@dataclass(frozen=True)
class GraphMonteCarlo:
    """Draws of the true plant, the design's b0, the disturbance phase and the sensor."""

    draws: int  # N, >= 1
    seed: int  # S, in [0, 2^31)
    scenario: str = "figure8_triangle"  # name or path
    controllers: tuple[str, ...] = CONTROLLERS  # ladrc, pid, NAME=CMD (delta_bringup.controllers)
    duration_s: float | None = None  # simulated time per run [s], > 0; None: the scenario's
    payload_kg: tuple[float, float] = (0.0, 4.0)  # uniform [kg], 0 <= low <= high
    viscous_scale: tuple[float, float] = (0.5, 1.5)  # uniform [-], 0 <= low <= high
    coulomb_scale: tuple[float, float] = (0.5, 1.5)  # uniform [-], 0 <= low <= high
    b0_scale: tuple[float, float] = (0.5, 2.0)  # log-uniform [-], 0 < low <= high
    noise_std_rad: tuple[float, float] = (0.0, 40e-6)  # uniform [rad], 0 <= low <= high

    def __post_init__(self) -> None:
        if isinstance(self.draws, bool) or int(self.draws) != self.draws or self.draws < 1:
            raise ConfigError(f"montecarlo: the number of draws must be >= 1, got {self.draws!r}")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or not 0 <= self.seed < 2**31:
            raise ConfigError(
                f"montecarlo: --seed must be an integer in [0, 2^31), got {self.seed!r}"
            )
        if not self.controllers:
            raise ConfigError("montecarlo: no controllers")
        try:
            specs = [ControllerSpec.parse(c) for c in self.controllers]
        except ConfigError as error:
            raise ConfigError(f"montecarlo: controllers: {error}") from None
        if any(spec.kind == "external" for spec in specs):
            raise ConfigError("montecarlo: 'external' controllers cannot run many draws")
        if len({spec.label for spec in specs}) != len(specs):
            raise ConfigError(f"montecarlo: controller labels must differ: {self.controllers!r}")
        if self.duration_s is not None and not (
            math.isfinite(self.duration_s) and self.duration_s > 0
        ):
            raise ConfigError(f"montecarlo: duration must be > 0 s, got {self.duration_s!r}")
        for name in ("payload_kg", "viscous_scale", "coulomb_scale", "b0_scale", "noise_std_rad"):
            low, high = getattr(self, name)
            if not (0.0 <= low <= high < math.inf) or (name == "b0_scale" and low <= 0.0):
                raise ConfigError(
                    f"montecarlo.{name} must be an interval 0 <= low <= high "
                    f"(b0_scale: low > 0), got {(low, high)}"
                )


def draw(config: GraphMonteCarlo, index: int) -> dict[str, Any]:
    """Draw ``index`` of ``config``: a function of (config.seed, index) and the ranges only."""
    rng = np.random.default_rng([int(config.seed), int(index)])
    b0_low, b0_high = (math.log(v) for v in config.b0_scale)
    return {
        "index": int(index),
        "payload_kg": float(rng.uniform(*config.payload_kg)),
        "viscous_scale": float(rng.uniform(*config.viscous_scale)),
        "coulomb_scale": float(rng.uniform(*config.coulomb_scale)),
        "b0_scale": float(math.exp(rng.uniform(b0_low, b0_high))),
        "phase_offset_rad": float(rng.uniform(0.0, 2.0 * math.pi)),
        "noise_std_rad": float(rng.uniform(*config.noise_std_rad)),
        "sensor_seed": int(rng.integers(0, 2**31)),
    }


def run_label(index: int) -> str:
    return f"draw{index:04d}"


def draw_tasks(config: GraphMonteCarlo, out: Path, fetch: bool = False) -> list[RunTask]:
    """The runs of every draw, draw by draw, each draw once per controller, under ``out``."""
    base = load_scenario(config.scenario)
    if config.duration_s is not None:
        base = replace(base, duration_s=config.duration_s)
    robot = load_robot_params(base.config_path("robot_config"))
    out = Path(out).resolve()
    tasks = []
    for index in range(config.draws):
        d = draw(config, index)
        disturbance = dict(base.disturbance)
        if disturbance.get("type") == "triangle":
            phases = disturbance.get("phase_rad", [0.0, 0.0, 0.0])
            phases = phases if isinstance(phases, Sequence) else [phases] * 3
            disturbance["phase_rad"] = [
                math.fmod(float(p) + d["phase_offset_rad"], 2.0 * math.pi) for p in phases
            ]
        for controller in config.controllers:
            spec = ControllerSpec.parse(controller)
            key = (run_label(index), spec.label)
            scenario = replace(
                base,
                name=f"{base.name}-{run_label(index)}",
                controller=spec.label if spec.kind == "ours" else base.controller,
                disturbance=disturbance,
                model_error=ModelError(payload_scale=1.0, b0_scale=d["b0_scale"]),
                sensor=SensorModel(
                    d["noise_std_rad"], base.sensor.quantization_rad, d["sensor_seed"]
                ),
                record=True,
            )
            tasks.append(
                RunTask(
                    key=key,
                    scenario=scenario,
                    controller=controller,
                    run_dir=str(out / "-".join(key)),
                    plant_overrides={"payload_kg": d["payload_kg"]},
                    node_overrides={TRAJECTORY: {"payload_kg": d["payload_kg"]}},
                    robot_overrides={
                        "viscous_friction_nms_per_rad": robot.viscous_friction_nms_per_rad
                        * d["viscous_scale"],
                        "coulomb_friction_nm": robot.coulomb_friction_nm * d["coulomb_scale"],
                    },
                    fetch=fetch,
                )
            )
    return tasks


def statistics(values: Sequence[float]) -> dict[str, float]:
    """n, mean, standard deviation (n - 1; NaN for one value) and percentiles of ``values``."""
    v = np.asarray([x for x in values if x is not None], dtype=float)
    out: dict[str, float] = {"n": int(v.size)}
    if not v.size:
        nan = {f"p{q}": math.nan for q in PERCENTILES}
        return {**out, "mean": math.nan, "std": math.nan, **nan}
    out["mean"] = float(np.mean(v))
    out["std"] = float(np.std(v, ddof=1)) if v.size > 1 else math.nan
    for q in PERCENTILES:
        out[f"p{q}"] = float(np.percentile(v, q))
    return out


def summarise(
    config: GraphMonteCarlo, runs: Mapping[tuple[str, ...], Mapping[str, Any]]
) -> tuple[dict[str, Any], str]:
    """Per controller and metric: statistics over the finished runs; the paired ratio. Returns
    (numbers, table text). ``runs`` by key (draw label, controller), each with ``ok`` and
    ``metrics`` as scripts/experiment keeps them."""
    numbers: dict[str, Any] = {"per_controller": {}, "config": asdict(config)}
    header = f"{'controller':10} {'metric':18} {'n':>3} {'mean':>9} {'std':>9} " + " ".join(
        f"{'p' + str(q):>9}" for q in PERCENTILES
    )
    lines = [
        f"Monte Carlo through the node graph: {config.draws} draws (seed {config.seed}) on "
        f"{Path(config.scenario).stem}, per controller over the runs that finished",
        header,
        "-" * len(header),
    ]
    labels = [ControllerSpec.parse(c).label for c in config.controllers]
    for controller in labels:
        ok = [r for k, r in runs.items() if k[1] == controller and r["ok"] and r["metrics"]]
        per = {}
        for metric in SUMMARY_KEYS:
            s = statistics([r["metrics"][metric] for r in ok])
            per[metric] = s
            lines.append(
                f"{controller:10} {metric:18} {s['n']:3d} {s['mean']:9.4g} {s['std']:9.3g} "
                + " ".join(f"{s[f'p{q}']:9.4g}" for q in PERCENTILES)
            )
        numbers["per_controller"][controller] = per
    if {"pid", "ladrc"} <= set(labels):
        ratios = []
        for index in range(config.draws):
            pid = runs.get((run_label(index), "pid"))
            ladrc = runs.get((run_label(index), "ladrc"))
            if pid and ladrc and pid["ok"] and ladrc["ok"]:
                ratios.append(
                    ladrc["metrics"]["cartesian_rms_mm"] / pid["metrics"]["cartesian_rms_mm"]
                )
        s = statistics(ratios)
        s["ladrc_better"] = int(sum(r < 1.0 for r in ratios))
        numbers["paired_ratio_ladrc_over_pid"] = s
        lines.append(
            f"paired LADRC / PID Cartesian RMS ratio over {s['n']} draws: median "
            f"{s['p50']:.3f} (p5 {s['p5']:.3f}, p95 {s['p95']:.3f}); LADRC better in "
            f"{s['ladrc_better']}"
        )
    failed = [" ".join(k) + f": {r['failure']}" for k, r in runs.items() if not r["ok"]]
    if failed:
        lines.append("failed runs: " + "; ".join(failed))
    return numbers, "\n".join(lines)
