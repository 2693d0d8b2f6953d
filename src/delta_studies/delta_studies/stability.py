"""Study 3, stability prediction against simulation: cases, run, report.

For each design (w_c, w_o) and b0 scale s the controllers use b0 = s b0_nom; the real robot's
gain ratio along the reference is

    g_i(t) = k0_i / b0_i = (1 / M_ii(q_ref(t))) / b0_i      (truth model, true payload)

and the tuning tool (delta_ladrc.tuning.b0_mismatch_range, the sampled loop at h with no
input delay, as the offline and lockstep loops run, plant k0/s^2) gives the stable interval
(g_lo, g_hi). Predicted "stable" if [min g, max g] lies inside, "unstable" if it lies wholly
outside, "straddles" otherwise; the continuous Routh verdict is listed too. The same test
is made with the modal ratios eig(M^-1 B0^-1) (B0 = diag(b0)): the ESO and the law act on
v_i = b0_i u_i as on a unit-gain plant, so with one (w_c, w_o) on every joint the
linearised coupled loop y'' = M^-1 B0^-1 v splits exactly into three single-joint loops
with these gains (tests/closed_loop/test_studies.py checks the 18-state matrix). The
simulation's verdict is ``delta_studies.cases.divergence_verdict``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from delta_analysis.plotting import fmt
from delta_bringup.compose import (
    PLANT,
    TRAJECTORY,
    controller_fqn,
)
from delta_bringup.scenario import load_scenario
from delta_ladrc.tuning import (
    predict_stability,
)
from delta_sim.dynamics import TruthDynamics
from delta_sim.plant_setup import JOINTS
from delta_studies.cases import (
    DEFAULT_SCENARIO,
    Mapper,
    StudyCase,
    case_parameters,
    run_case,
    run_cases,
    true_robot,
)
from delta_studies.errors import StudyError
from delta_trajectory.reference_setup import build_reference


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
            f"{fmt(r['cartesian_rms_mm'])} | {r['last_saturated_fraction']:.2f} | "
            f"{fmt(r['growth'])} | {agree(r['agree_predicted'])} | "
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
