"""The evaluation's outputs: scorecard.json, report.md and its PNG figures (scripts/evaluate).

``write_report(card, out)`` takes what ``delta_studies.evaluate.evaluate_suite`` returns and
writes, into ``out``: ``scorecard.json`` (everything but the time series), ``report.md``,
``errors.png``, ``worst_joint_errors.png``, ``torque.png`` and, when the frontier could be
placed, ``frontier.png`` (``delta_analysis.evaluate_figures``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from delta_analysis.evaluate_figures import (
    plot_errors,
    plot_frontier_placement,
    plot_torque,
    plot_worst,
    style,
)
from delta_analysis.plotting import fmt
from delta_studies.cases import number


def _name(label: str) -> str:
    return style(label)[2]


def _num(value: Any, digits: int = 3) -> str:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return fmt(float(value), digits) if math.isfinite(value) or math.isinf(value) else "-"
    return "-"


def _metric(entry: Mapping[str, Any], key: str, digits: int = 3) -> str:
    return _num((entry.get("metrics") or {}).get(key), digits)


def _cell(entry: Mapping[str, Any]) -> str:
    """PASS, or FAIL with the failed checks (or the verdict)."""
    grade = entry.get("grade")
    if not grade:
        return "not run"
    if grade["passed"]:
        return "PASS"
    return "FAIL: " + ", ".join(grade["failed"])


def worst_test(card: Mapping[str, Any]) -> str:
    """The user's worst test: the largest Cartesian max error over its bound among completed
    runs; if none completed, the first test with a recorded series; else the first test."""
    label = card["controller"]["label"]
    best, worst = -math.inf, None
    for name, test in card["tests"].items():
        entry = test["results"].get(label, {})
        value = (entry.get("metrics") or {}).get("cartesian_max_mm")
        if entry.get("verdict") == "completed" and isinstance(value, (int, float)):
            score = value / test["definition"]["tracking_max_mm"]
            score = math.inf if math.isnan(score) else score
            if score > best:
                best, worst = score, name
    if worst is not None:
        return worst
    series = card.get("_series", {}).get(label, {})
    return next((n for n in card["tests"] if series.get(n) is not None), next(iter(card["tests"])))


def scorecard_table(card: Mapping[str, Any]) -> str:
    """Pass or fail per test and controller (Markdown)."""
    labels = card["labels"]
    lines = [
        "| test | what | bound RMS / max [mm] | " + " | ".join(_name(x) for x in labels) + " |",
        "|---|---|---|" + "---|" * len(labels),
    ]
    for name, test in card["tests"].items():
        d = test["definition"]
        lines.append(
            f"| {name} | {d['description']} | "
            f"{d['tracking_rms_mm']:g} / {d['tracking_max_mm']:g} | "
            + " | ".join(_cell(test["results"].get(x, {})) for x in labels)
            + " |"
        )
    return "\n".join(lines)


METRIC_COLUMNS = (
    ("cartesian_rms_mm", "Cart. RMS [mm]"),
    ("cartesian_max_mm", "Cart. max [mm]"),
    ("joint_rms_mrad", "joint RMS [mrad]"),
    ("torque_peak_nm", "torque peak [N m]"),
    ("torque_rms_nm", "torque RMS [N m]"),
    ("saturation_time_s", "at limit [s]"),
    ("rejection_mrad_per_nm", "rejection [mrad/N m]"),
    ("recovery_time_s", "recovery [s]"),
)


def metrics_table(card: Mapping[str, Any]) -> str:
    """Every metric per test and controller, with the run's verdict (Markdown)."""
    lines = [
        "| test | controller | verdict | " + " | ".join(t for _, t in METRIC_COLUMNS) + " |",
        "|---|---|---|" + "---:|" * len(METRIC_COLUMNS),
    ]
    for name, test in card["tests"].items():
        for label in card["labels"]:
            entry = test["results"].get(label, {})
            lines.append(
                f"| {name} | {_name(label)} | {entry.get('verdict', 'not run')} | "
                + " | ".join(_metric(entry, k) for k, _ in METRIC_COLUMNS)
                + " |"
            )
    return "\n".join(lines)


def realtime_table(card: Mapping[str, Any]) -> str:
    """Command ages and deadline misses of the realtime tests ('' if none)."""
    rows = [
        (name, label, test["results"].get(label, {}))
        for name, test in card["tests"].items()
        if test["definition"]["mode"] == "realtime"
        for label in card["labels"]
    ]
    if not rows:
        return ""
    lines = [
        "| test | controller | verdict | command age p50 / p99 / max [us] | deadline misses | "
        "host floor's misses | late commands (bag) |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    for name, label, e in rows:
        m = e.get("metrics") or {}
        miss = m.get("deadline_miss_rate")
        lines.append(
            f"| {name} | {_name(label)} | {e.get('verdict', 'not run')} | "
            f"{_num(m.get('command_age_p50_us'))} / {_num(m.get('command_age_p99_us'))} / "
            f"{_num(m.get('command_age_max_us'))} | "
            + (
                f"{100 * miss:.2f} %"
                if isinstance(miss, (int, float)) and math.isfinite(miss)
                else "-"
            )
            + f" | {_percent(m.get('floor_miss_rate'))} | {_num(m.get('late_steps'))} |"
        )
    return "\n".join(lines)


def _percent(value: Any) -> str:
    """A fraction as a percentage, '-' when not measured."""
    if isinstance(value, (int, float)) and math.isfinite(value):
        return f"{100 * value:.2f} %"
    return "-"


def step_lines(card: Mapping[str, Any]) -> list[str]:
    test = card["tests"].get("step")
    if not test:
        return []
    out = []
    for label in card["labels"]:
        m = test["results"].get(label, {}).get("metrics") or {}
        if not m:
            continue
        out.append(
            f"- {_name(label)}: peak deviation {_num(m.get('peak_deviation_mrad'))} mrad "
            f"({_num(m.get('step_peak_mrad_per_nm'))} mrad per N m) "
            f"{_num(m.get('peak_time_s', math.nan))} s after the step, recovered in "
            f"{_num(m.get('recovery_time_s'))} s, final deviation "
            f"{_num(m.get('final_deviation_mrad'))} mrad"
        )
    return out


def frontier_lines(card: Mapping[str, Any]) -> list[str]:
    f = card.get("frontier") or {}
    out = []
    for label in card["labels"]:
        point = (f.get("points") or {}).get(label)
        if not point:
            out.append(f"- {_name(label)}: no point (a noise or held-pose test did not complete)")
            continue
        where = []
        for family, p in (f.get("placement") or {}).get(label, {}).items():
            where.append(
                f"against the {_name(family)} frontier: error {_num(p['error_ratio'])} x the "
                f"frontier's at its noise torque, noise torque {_num(p['noise_ratio'])} x at its "
                f"error" + (" (dominated by a frontier point)" if p["dominated"] else "")
            )
        out.append(
            f"- {_name(label)}: {_num(point['error_measured_mm'])} mm with "
            f"{_num(point['noise_torque_nm'])} N m of noise torque; " + "; ".join(where)
        )
    return out


def _draw_figures(card: Mapping[str, Any], out: Path, worst: str) -> dict[str, Any]:
    """Draw errors.png, torque.png, worst_joint_errors.png and, when placed, frontier.png."""
    labels = card["labels"]
    tests = list(card["tests"])
    results = {n: t["results"] for n, t in card["tests"].items()}
    bounds = {
        n: (t["definition"]["tracking_rms_mm"], t["definition"]["tracking_max_mm"])
        for n, t in card["tests"].items()
    }
    user = card["controller"]["label"]
    limit = card["suite"]["limits"]["torque_limit_nm"]
    figures = {
        "errors": plot_errors(
            tests, labels, results, bounds, out / "errors.png",
            f"{card['suite_id']}: tracking error per test",
        ),
        "torque": plot_torque(
            tests, labels, results, limit, out / "torque.png",
            f"{card['suite_id']}: torque use against the limit (config/robot.yaml)",
        ),
    }  # fmt: skip
    series = card.get("_series", {})
    window = (results[worst].get(user, {}).get("metrics") or {}).get("window_s")
    if window is None:
        window = card["tests"][worst]["definition"]["window_s"]
    figures["worst"] = plot_worst(
        worst,
        {
            label: {
                **series[label][worst],
                "completed": results[worst].get(label, {}).get("verdict") == "completed",
            }
            if series.get(label, {}).get(worst) is not None
            else None
            for label in labels
        },
        out / "worst_joint_errors.png",
        window,
    )
    frontier = card.get("frontier") or {}
    if frontier.get("fronts"):
        figures["frontier"] = plot_frontier_placement(
            frontier, frontier.get("points", {}), out / "frontier.png"
        )
    return figures


def _heading_lines(card: Mapping[str, Any]) -> list[str]:
    """report.md's title, command, run and the suite's verdict for each controller."""
    tests = list(card["tests"])
    results = {n: t["results"] for n, t in card["tests"].items()}
    user = card["controller"]["label"]
    passed = card["passed"]
    user_tests = [n for n in tests if (results[n].get(user, {}).get("grade") or {}).get("passed")]
    return [
        f"# {card['suite_id']}: {_name(user)} on the bench, beside LADRC and PID",
        "",
        f"Command: `{card.get('command', 'scripts/evaluate')}`  ",
        f"Controller: `{card['controller']['command']}`  ",
        f"Run {card['created']} on {card['host']}; code version {str(card['code_version'])[:16]}; "
        f"wall {card['timings'].get('wall_s', card['timings']['total_s']):.0f} s (graph runs "
        f"{card['timings']['graph_s']:.0f} s). Baselines: "
        + ", ".join(f"{_name(k)} {v}" for k, v in card["baseline_source"].items() if k != user)
        + (f" (cache {card['cache_dir']})." if card.get("cache_dir") else "."),
        "",
        f"**{_name(user)}: {'PASSED' if card['suite_passed'] else 'FAILED'} the suite** "
        f"({len(user_tests)} of {len(tests)} tests passed; exit code {card['exit_code']}). "
        + " ".join(
            f"{_name(k)}: {'passed' if v else 'failed'}." for k, v in passed.items() if k != user
        ),
        "",
    ]


def _frontier_section(card: Mapping[str, Any], figures: Mapping[str, Any]) -> list[str]:
    """report.md's section placing each controller on the offline frontier."""
    frontier = card.get("frontier") or {}
    fcfg = frontier.get("config", {})
    return [
        "## Error vs noise torque",
        "",
        "The frontier of LADRC and PID tunings offline (delta_studies.frontier: "
        f"{len(frontier.get('rows', []))} tunings, sensor "
        f"{_num(1e6 * fcfg.get('noise_std_rad', math.nan))} urad + quantization, seed "
        f"{fcfg.get('sensor_seed', '-')}), in the coordinates a bag gives: the Cartesian RMS "
        "error of the measured angles on `noise_low`, and the noise torque of `hold_noise` "
        "against `hold`. Each controller's point comes from its own graph runs.",
        "",
        *frontier_lines(card),
        "",
        f"![frontier]({figures['frontier'].name})",
        "",
    ]


def _report_markdown(card: Mapping[str, Any], figures: Mapping[str, Any]) -> str:
    """The text of report.md for ``card`` (with its ``worst_test``) and its drawn figures."""
    worst = card["worst_test"]
    md = [
        *_heading_lines(card),
        "## Scorecard",
        "",
        scorecard_table(card),
        "",
        "Rules (every test, every controller):",
        "",
        *[f"- `{k}`: {v}" for k, v in card["suite"]["rules"].items()],
        "",
        "## Metrics",
        "",
        "Over each test's window (t >= the trajectory's entry time; the held-pose tests from "
        f"{card['tests'].get('hold', {}).get('definition', {}).get('window_s', 1.0)} s). Joint "
        "and Cartesian errors from the bag's measured angles; torque is the command. Rejection: "
        "RMS of the disturbed run's joint angles minus its undisturbed pair's, per N m RMS of "
        "the injected torque.",
        "",
        metrics_table(card),
        "",
        f"![errors per test]({figures['errors'].name})",
        "",
        f"![torque]({figures['torque'].name})",
        "",
    ]
    if step_lines(card):
        md += ["## The torque step", "", *step_lines(card), ""]
    rt = realtime_table(card)
    if rt:
        md += ["## Realtime (1 kHz, wall clock)", "", rt, ""]
    md += [
        f"## The worst test: {worst}",
        "",
        f"![joint errors of {worst}]({figures['worst'].name})",
        "",
    ]
    if "frontier" in figures:
        md += _frontier_section(card, figures)
    md += [
        "## Files",
        "",
        "`scorecard.json` (every metric, check and verdict); each run's bag, logs and "
        "parameter files under `runs/LABEL/TEST/attempt-N/` for this controller (the "
        "baselines' where they were computed).",
        "",
    ]
    return "\n".join(md)


def _console_table(card: Mapping[str, Any]) -> str:
    """One line per test: each controller's PASS or FAIL, as scripts/evaluate prints it."""
    results = {n: t["results"] for n, t in card["tests"].items()}
    return "\n".join(
        f"{n:20} "
        + "  ".join(f"{_name(x)}: {_cell(results[n].get(x, {}))}" for x in card["labels"])
        for n in card["tests"]
    )


def write_report(card: dict[str, Any], out: Path) -> dict[str, str]:
    """scorecard.json, report.md and the figures in ``out``; the paths and the printed table."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    worst = worst_test(card)
    figures = _draw_figures(card, out, worst)
    card = {k: v for k, v in card.items() if k != "_series"}
    card["worst_test"] = worst
    card["figures"] = {k: Path(v).name for k, v in figures.items()}
    (out / "scorecard.json").write_text(json.dumps(number(card), indent=1) + "\n")
    (out / "report.md").write_text(_report_markdown(card, figures))
    return {
        "report": str(out / "report.md"),
        "scorecard": str(out / "scorecard.json"),
        "table": _console_table(card),
        **{k: str(v) for k, v in figures.items()},
    }
