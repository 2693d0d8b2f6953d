"""Study 1, the LADRC bandwidth sweep on the offline closed loop: cases, run, report.

Grid w_c x w_o/w_c, seeded Gaussian joint-angle noise of std sigma, no quantization unless
given. Per cell: Cartesian RMS error |FK(q_ref) - FK(q)| of the true joints (mm), RMS torque
(N m), and the noise in the command:

    noise torque    rms(u_noisy - u_clean)  (the same cell run without noise; N m)
    torque step     rms(u_k - u_k-1)        (first difference of the noisy command; N m)
    linear noise    sigma sqrt(sum_k h_k^2), h_k the impulse response from the measurement
                    to u of the single-joint sampled loop (ZOH double integrator with
                    k0 = b0, current-form ESO, discrete law; no reference, no limits)

The linear figure is an independent computation of the noise torque: it shares the ESO and
law matrices of delta_ladrc but none of the nonlinear, coupled plant.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from delta_analysis.plotting import fmt
from delta_bringup.scenario import load_scenario
from delta_ladrc.tuning import (
    linear_noise_torque_rms,
)
from delta_studies.cases import (
    DEFAULT_SCENARIO,
    Mapper,
    StudyCase,
    nominal_b0,
    run_cases,
    shipped_design,
)
from delta_studies.errors import StudyError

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
            f"{fmt(r['cartesian_rms_mm'])} | {fmt(r['cartesian_rms_clean_mm'])} | "
            f"{fmt(r['torque_rms_nm'])} | {fmt(r['noise_torque_rms_nm'])} | "
            f"{fmt(r['noise_torque_linear_nm'])} | {fmt(r['torque_step_rms_nm'])} | "
            f"{r['verdict']} |"
        )
    return "\n".join(lines)
