"""Study 2, Monte Carlo robustness of LADRC and PID on the offline closed loop: cases, run, report.

The controllers are matched at the same w_c on J_n = 1/b0, with the same reference feedforward;
paired draws: true payload ~ U(0, 4) kg (nominal 2 kg), viscous and Coulomb friction scaled by
U(0.5, 1.5) each, the controllers' b0 scaled log-uniformly in [0.5, 2] (one scale for the three
joints). Distribution of the Cartesian RMS error. (The Monte Carlo through the node graph is
``delta_studies.montecarlo``.)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from delta_analysis.plotting import fmt
from delta_bringup.scenario import CONTROLLERS
from delta_studies.cases import DEFAULT_SCENARIO, Mapper, StudyCase, run_cases
from delta_studies.errors import StudyError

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


def monte_carlo_table(mc: dict[str, Any]) -> str:
    lines = [
        "| controller | median [mm] | p95 [mm] | max [mm] | mean of bounded [mm] | diverged |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for c, s in mc["statistics"].items():
        lines.append(
            f"| {c} | {fmt(s['median'])} | {fmt(s['p95'])} | {fmt(s['max'])} | "
            f"{fmt(s['mean_bounded'])} | {s['diverged']}/{s['runs']} |"
        )
    if "paired_ratio_ladrc_over_pid" in mc:
        p = mc["paired_ratio_ladrc_over_pid"]
        lines.append("")
        lines.append(
            f"Paired LADRC/PID Cartesian RMS ratio: median {fmt(p['median'])}, range "
            f"[{fmt(p['min'])}, {fmt(p['max'])}]; LADRC better in {p['ladrc_better']} of "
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
                f"| {c} | {fmt(s['payload_kg'], 2)} | {fmt(s['viscous_scale'], 2)} | "
                f"{fmt(s['coulomb_scale'], 2)} | {fmt(s['b0_scale'], 2)} |"
            )
    return "\n".join(lines)
