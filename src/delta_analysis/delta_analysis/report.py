"""Analysis of one or more runs: metrics, comparison, terminal table, JSON, Markdown, figures.

``analyze_runs(runs, out_dir, settle_s=None)`` takes :class:`~delta_analysis.runs.Run`
objects (from bags or offline results) and, per run, over the samples with t_k >= settle_s:

- tracking and effort (:mod:`delta_analysis.metrics`, the keys scripts/simulate prints):
  cartesian_rms_mm, cartesian_max_mm, joint_rms_mrad, joint_max_mrad, torque_rms_nm,
  torque_peak_nm (of the commanded u_k), saturation_time_s (time with some |u_k,i| at the limit);
- the disturbance numbers of :mod:`delta_analysis.disturbance` (LADRC runs);
- for bags, the loop timing the bag shows (:class:`~delta_analysis.runs.LoopTiming`); for a
  realtime bag also the controllers' answer times (:mod:`delta_analysis.answer_times`:
  ``loop_timing.answer_times``, per joint in periods, drawn in ``timing.png``);
- for a run salvaged from a damaged or short bag (``analyze --salvage``): ``run.incomplete``
  true, ``run.skipped`` (each skipped chunk or stretch: file, chunk, byte offset, log-time range,
  messages per topic, why) and ``run.integrity`` (readable, promised and missing counts); the
  table and report.md say INCOMPLETE and list what was skipped. A bag lacking effort commands
  the graph published (``Run.missing``) is INCOMPLETE too: ``run.missing`` names them.
- for a run with runtime parameter changes (``Run.parameter_changes``): the same tracking,
  effort and estimate numbers per segment between two changes (``segments``: before the first
  change, after it, ...; each from the later of its change and the settling time), so that
  before and after can be compared; the figures mark every change.

The settling window: ``settle_s`` when given; else the run's trajectory entry time (from its
parameters); else 1.0 s. The source is stated per run. Comparison: every metric of every run
divided by the baseline run's (the first, unless named), e.g. LADRC / PID.

Output in ``out_dir``: ``metrics.json`` (the returned dictionary), ``report.md`` and the PNG
figures of :mod:`delta_analysis.figures`. JSON has no inf/NaN: they are written as the
strings "inf"/"nan", as scripts/simulate does.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from delta_analysis import figures as figs
from delta_analysis.answer_times import AnswerTimes, answer_times
from delta_analysis.disturbance import disturbance_metrics, total_disturbance_torque
from delta_analysis.metrics import METRIC_KEYS, RunSeries, forward_many, tracking_metrics
from delta_analysis.robot_figure import robot_figure
from delta_analysis.runs import DEFAULT_SETTLE_S, AnalysisError, ParameterChange, Run
from delta_sim.dynamics import TruthDynamics

__all__ = [
    "TABLE_ROWS",
    "DISTURBANCE_ROWS",
    "TIMING_ROWS",
    "PLANT_LOG_ROWS",
    "COMPARED_KEYS",
    "AnalysedRun",
    "analyse_run",
    "analyze_runs",
    "format_table",
    "format_markdown",
    "jsonable",
]

#: (metric key, label): the rows scripts/simulate prints, in its order.
TABLE_ROWS = (
    ("joint_rms_mrad", "joint error RMS [mrad]"),
    ("joint_max_mrad", "joint error max [mrad]"),
    ("cartesian_rms_mm", "Cartesian error RMS [mm]"),
    ("cartesian_max_mm", "Cartesian error max [mm]"),
    ("torque_rms_nm", "torque RMS [N m]"),
    ("torque_peak_nm", "torque peak [N m]"),
    ("saturation_time_s", "saturation time [s]"),
)
DISTURBANCE_ROWS = (
    ("disturbance_injected_rms_nm", "injected d RMS [N m]"),
    ("disturbance_total_rms_nm", "true total f/b0 RMS [N m]"),
    ("disturbance_estimate_vs_injected_rms_nm", "(a) est - injected RMS [N m]"),
    ("disturbance_estimate_vs_total_rms_nm", "(b) est - true total RMS [N m]"),
    ("disturbance_estimate_vs_total_max_nm", "(b) est - true total max [N m]"),
    ("disturbance_estimate_lag_ms", "estimate lag [ms]"),
    ("disturbance_estimate_vs_total_lagged_rms_nm", "(b) at that lag, RMS [N m]"),
)
TIMING_ROWS = (
    ("effort_messages_per_step", "effort msgs per joint-step"),
    ("steps_without_effort", "joint-steps without effort"),
    ("normal_age_steps", "normal command age [periods]"),
    ("on_time_fraction", "commands of normal age [fraction]"),
    ("late_steps", "late commands (older than normal)"),
    ("late_age_mean_steps", "late command age mean [periods]"),
    ("late_age_max_steps", "late command age max [periods]"),
    ("unmatched_steps", "applied matches no command"),
    ("repeated_states", "repeated state stamps"),
    ("stamp_gaps", "state stamp gaps"),
    ("max_stamp_gap_s", "largest state interval [s]"),
)
PLANT_LOG_ROWS = (
    ("command_age_p50_us", "plant: command age p50 [us]"),
    ("command_age_p99_us", "plant: command age p99 [us]"),
    ("deadline_miss_rate", "plant: deadline-miss rate"),
)
#: Keys divided by the baseline run's in the comparison.
COMPARED_KEYS = METRIC_KEYS + ("disturbance_estimate_vs_total_rms_nm",)
_LABEL_WIDTH = 34


@dataclass(frozen=True)
class AnalysedRun:
    """A run with its metrics and the derived series the figures draw."""

    run: Run
    settle_s: float
    settle_source: str
    metrics: dict[str, Any]
    p: np.ndarray  # FK(q) [m], (n, 3)
    p_ref: np.ndarray  # FK(q_ref) [m], (n, 3)
    total: np.ndarray | None  # f_true / b0 [N m], (n, 3), when an estimate is compared
    answers: AnswerTimes | None = None  # a realtime bag's answer times (timing.png)

    def figure_run(self) -> figs.FigureRun:
        r = self.run
        run = figs.FigureRun(
            r.label,
            r.t,
            r.q,
            r.q_ref,
            self.p,
            self.p_ref,
            r.command,
            r.disturbance,
            r.estimate,
            self.total,
            self.settle_s,
            r.info.torque_limit_nm,
        )
        run.changes = [(c.t_s, c.node, c.values_text()) for c in r.parameter_changes]
        run.segments = self.metrics.get("segments", [])
        run.answer_times = self.answers if self.answers and self.answers.available else None
        return run


def _settle(run: Run, settle_s: float | None) -> tuple[float, str]:
    if settle_s is not None:
        return float(settle_s), "given"
    if run.info.entry_time_s is not None:
        return float(run.info.entry_time_s), run.info.entry_source
    return DEFAULT_SETTLE_S, (
        f"default {DEFAULT_SETTLE_S:g} s: entry time not recoverable ({run.info.entry_source})"
    )


def analyse_run(run: Run, settle_s: float | None = None) -> AnalysedRun:
    """Metrics of one run (module docstring); ``settle_s`` None: entry time, else 1 s.

    A run that ends before its default window starts (a short or interrupted run) is analysed
    over the whole run instead, and ``run.window_shortened`` says so; a window given as
    ``settle_s`` that holds no sample is refused.
    """
    settle, source = _settle(run, settle_s)
    shortened = ""
    if settle >= run.t[-1]:
        if settle_s is not None:
            raise AnalysisError(
                f"run '{run.label}': the metrics window t >= {settle:g} s is empty "
                f"(the run ends at {run.t[-1]:g} s)"
            )
        shortened = (
            f"the run ends at t = {run.t[-1]:.3f} s, before the metrics window t >= "
            f"{settle:g} s ({source}) starts: the metrics cover the whole run from "
            f"t = {run.t[0]:g} s, the trajectory's entry included"
        )
        settle, source = float(run.t[0]), f"shortened: {shortened}"
    info = run.info
    kinematics = info.kinematics
    metrics = tracking_metrics(
        RunSeries(run.t, run.q, run.q_ref, run.command), kinematics, info.torque_limit_nm, settle
    )
    total = None
    if run.has_estimate and info.b0 is not None:
        total = total_disturbance_torque(
            TruthDynamics(info.robot), run.q, run.qd, run.applied, run.disturbance, info.b0
        )
    dist = disturbance_metrics(
        run.t, run.estimate if run.has_estimate else None, run.disturbance, total, settle
    )
    per_joint = dist.pop("per_joint")
    metrics.update(dist)
    metrics["per_joint"].update(per_joint)
    notes = list(run.notes)
    if run.parameter_changes:
        metrics["parameter_changes"] = [c.to_dict() for c in run.parameter_changes]
        metrics["segments"] = _segments(run, settle, kinematics, total)
        model = sorted(
            {n for c in run.parameter_changes for n in c.changes if n in ("b0", "payload_kg")}
        )
        if model and total is not None:
            notes.append(
                f"{', '.join(model)} changed at runtime: the true total disturbance is computed "
                "with the start values throughout"
            )
    answers = None
    if run.timing is not None:
        metrics["loop_timing"] = run.timing.to_dict()
        if run.plant_timing is not None:
            metrics["loop_timing"]["plant_timing"] = dict(run.plant_timing)
    if info.mode == "realtime" and run.publish_times is not None:
        answers = answer_times(run.publish_times, info.control_period_s, run.plant_timing)
        if answers.available:
            metrics.setdefault("loop_timing", {})["answer_times"] = {
                "unit": "control periods",
                "joints": answers.summary(),
            }
        else:
            notes.append(f"no controller answer times (timing.png): {answers.unavailable}")
    metrics["run"] = {
        "label": run.label,
        "record": dict(run.record) if run.record is not None else None,
        "source": info.source,
        "controller": info.controller,
        "mode": info.mode,
        "control_period_s": info.control_period_s,
        "settle_s": settle,
        "settle_source": source,
        "torque_limit_nm": info.torque_limit_nm,
        "torque_limit_source": info.torque_limit_source,
        "b0": None if info.b0 is None else [float(v) for v in info.b0],
        "b0_source": info.b0_source,
        "robot_source": info.robot_source,
        "payload_kg": info.robot.payload_mass_kg,
        "q_source": (
            "measured angle (/joint_states position)" if info.q_is_measured else "true angle"
        ),
        "notes": notes,
        "incomplete": run.incomplete,
        "ended_early": run.ended_early,
        "foreign": run.foreign,
        "missing": run.missing,
        "invalid": run.invalid,
        "non_finite": run.non_finite,
        "verdict": run.verdict,
        "foreign_run_end": list(run.foreign_run_end),
        "window_shortened": shortened,
        "skipped": list(run.integrity.get("skipped", [])) if run.integrity else [],
        "integrity": dict(run.integrity) if run.integrity is not None else None,
    }
    return AnalysedRun(
        run,
        settle,
        source,
        metrics,
        forward_many(kinematics, run.q),
        forward_many(kinematics, run.q_ref),
        total,
        answers,
    )


SEGMENT_KEYS = (
    "joint_rms_mrad",
    "joint_max_mrad",
    "cartesian_rms_mm",
    "torque_rms_nm",
    "disturbance_estimate_vs_total_rms_nm",
    "disturbance_estimate_lag_ms",
)


def _segments(run: Run, settle: float, kinematics, total: np.ndarray | None) -> list[dict]:
    """Metrics between consecutive parameter changes (module docstring): one entry per segment
    with its window [from_s, to_s), the changes it starts with (``changed``; none for the first)
    and the numbers of ``SEGMENT_KEYS``. A segment that ends before the settling time is left
    out."""
    edges = sorted({c.t_s for c in run.parameter_changes if c.t_s < run.t[-1]})
    starts = [(-math.inf, [])] + [
        (t, [c.describe() for c in run.parameter_changes if c.t_s == t]) for t in edges
    ]
    out = []
    for i, (t_change, changed) in enumerate(starts):
        start = max(t_change, settle)
        end = edges[i] if i < len(edges) else math.inf
        window = run.t < end - 1e-12
        if np.count_nonzero(window & (run.t >= start - 1e-12)) < 2:
            continue
        t = run.t[window]
        numbers = tracking_metrics(
            RunSeries(t, run.q[window], run.q_ref[window], run.command[window]),
            kinematics,
            run.info.torque_limit_nm,
            start,
        )
        numbers.update(
            disturbance_metrics(
                t,
                run.estimate[window] if run.has_estimate else None,
                run.disturbance[window],
                total[window] if total is not None else None,
                start,
            )
        )
        out.append(
            {
                "from_s": start,
                "to_s": float(run.t[-1]) if end == math.inf else end,
                "changed": changed,
                **{k: numbers.get(k, math.nan) for k in SEGMENT_KEYS},
            }
        )
    return out


def _unique_labels(runs: Sequence[Run]) -> list[Run]:
    seen: dict[str, int] = {}
    out = []
    for run in runs:
        label = run.label
        if label in seen:
            seen[label] += 1
            run = run.with_label(f"{label}#{seen[label]}")
        else:
            seen[label] = 1
        out.append(run)
    return out


def _ratio(a: Any, b: Any) -> float:
    if not (isinstance(a, (int, float)) and isinstance(b, (int, float))):
        return math.nan
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.nan
    if b == 0.0:
        return math.nan if a == 0.0 else math.inf
    return a / b


def _json_number(value: float) -> float | str:
    return value if math.isfinite(value) else str(value)


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars and arrays made plain, inf/NaN as strings."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return _json_number(float(value))
    if isinstance(value, Path):
        return str(value)
    return value


def analyze_runs(
    runs: Sequence[Run],
    out_dir: str | Path,
    settle_s: float | None = None,
    *,
    baseline: str | None = None,
    figures: bool = True,
    title: str = "Run analysis",
) -> dict[str, Any]:
    """Analyse ``runs``, compare them, write metrics.json, report.md and the figures.

    Parameters
    ----------
    runs : sequence of Run
        From :func:`~delta_analysis.runs.load_bag_run` or
        :func:`~delta_analysis.runs.run_from_closed_loop`; repeated labels get ``#2``...
    out_dir : str or Path
        Output directory (created).
    settle_s : float, optional
        Start of the metrics window [s] for every run; default per run: its trajectory's
        entry time, else 1.0 s.
    baseline : str, optional
        Label of the run the others are divided by (default: the first).
    figures : bool
        Write the PNG figures.
    title : str
        Heading of report.md.

    Returns
    -------
    dict
        ``{"runs": {label: metrics}, "order": [labels], "baseline": label,
        "comparison": {label: {key: ratio to the baseline}}, "figures": {name: path},
        "report": path of report.md, "json": path of metrics.json}``, JSON-ready.
    """
    if not runs:
        raise AnalysisError("analyze_runs: no run given")
    runs = _unique_labels(runs)
    labels = [r.label for r in runs]
    if baseline is None:
        baseline = labels[0]
    elif baseline not in labels:
        raise AnalysisError(f"baseline '{baseline}' is not one of the runs {labels}")
    analysed = [analyse_run(r, settle_s) for r in runs]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = figs.write_figures([a.figure_run() for a in analysed], out) if figures else {}
    if figures:  # the robot itself along the path, drawn from its description
        first = analysed[0]
        written["robot"] = robot_figure(
            first.run.info.robot,
            first.run.t,
            first.run.q,
            [(a.run.label, a.p) for a in analysed],
            first.p_ref,
            out / "robot.png",
        )
    base = next(a for a in analysed if a.run.label == baseline).metrics
    comparison = {
        a.run.label: {k: _ratio(a.metrics.get(k), base.get(k)) for k in COMPARED_KEYS}
        for a in analysed
        if a.run.label != baseline
    }
    result: dict[str, Any] = {
        "title": title,
        "order": labels,
        "baseline": baseline,
        "runs": {a.run.label: a.metrics for a in analysed},
        "comparison": comparison,
        "figures": {name: path.name for name, path in written.items()},
        "report": str(out / "report.md"),
        "json": str(out / "metrics.json"),
    }
    result = jsonable(result)
    (out / "metrics.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    (out / "report.md").write_text(format_markdown(result), encoding="utf-8")
    return result


# --------------------------------------------------------------------------------------
# Text forms
# --------------------------------------------------------------------------------------
def _number(value: Any) -> float:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return math.nan
    return math.nan


def _fmt(value: Any) -> str:
    v = _number(value)
    if math.isnan(v):
        return "-"
    if not math.isfinite(v):
        return str(v)
    if v == int(v) and abs(v) < 1e6 and isinstance(value, int):
        return str(int(v))
    return f"{v:.4g}" if abs(v) < 1e5 else f"{v:.3e}"


def _rows(result: dict[str, Any]) -> list[tuple[str, str, list[Any]]]:
    """(section, label, value per run) of every row that has a value somewhere."""
    order = result["order"]
    runs = result["runs"]
    rows: list[tuple[str, str, list[Any]]] = []
    for key, label in TABLE_ROWS:
        rows.append(("tracking", label, [runs[n].get(key) for n in order]))
    for key, label in DISTURBANCE_ROWS:
        values = [runs[n].get(key) for n in order]
        if any(not math.isnan(_number(v)) for v in values):
            rows.append(("disturbance", label, values))
    if any("loop_timing" in runs[n] for n in order):
        for key, label in TIMING_ROWS:
            rows.append(("timing", label, [runs[n].get("loop_timing", {}).get(key) for n in order]))
    if any("plant_timing" in runs[n].get("loop_timing", {}) for n in order):
        for key, label in PLANT_LOG_ROWS:
            rows.append(
                (
                    "timing",
                    label,
                    [
                        runs[n].get("loop_timing", {}).get("plant_timing", {}).get(key)
                        for n in order
                    ],
                )
            )
    return rows


def _ratio_columns(result: dict[str, Any]) -> list[str]:
    return [n for n in result["order"] if n != result["baseline"]]


_ROW_KEY = {label: key for key, label in TABLE_ROWS + DISTURBANCE_ROWS}


def _ratio_header(result: dict[str, Any], label: str) -> str:
    return "ratio" if len(_ratio_columns(result)) == 1 else f"ratio {label}"


def _incomplete_lines(label: str, run: dict[str, Any]) -> list[str]:
    """What an incomplete run lacks: a headline, each skipped stretch, the missing counts; and
    the plant's verdict on an invalid run."""
    if run.get("invalid") or run.get("non_finite"):
        lines = [f"{label}: INVALID run: {run['invalid']}"] if run.get("invalid") else []
        if run.get("non_finite"):
            lines.append(f"{label}: NON-FINITE commands: {run['non_finite']}")
        return lines + _incomplete_lines(label, {**run, "invalid": "", "non_finite": ""})
    if run.get("foreign"):
        return [
            f"{label}: FOREIGN messages: {run['foreign']}",
            *_incomplete_lines(label, {**run, "foreign": ""}),
        ]
    if run.get("missing"):
        return [
            f"{label}: INCOMPLETE recording: {run['missing']}; the torque metrics cover only "
            "the steps in the bag",
            *_incomplete_lines(label, {**run, "missing": "", "incomplete": _other_gaps(run)}),
        ]
    if run.get("ended_early"):
        return [
            f"{label}: INCOMPLETE run: {run['ended_early']}; the metrics cover only that",
            *_incomplete_lines(label, {**run, "ended_early": "", "incomplete": _salvaged(run)}),
        ]
    if not run.get("incomplete"):
        return []
    integrity = run.get("integrity") or {}
    promised = integrity.get("promised_messages")
    of = f" of the {promised} metadata.yaml promises" if promised is not None else ""
    lines = [
        f"{label}: INCOMPLETE run (salvaged from a damaged or short bag): "
        f"{integrity.get('readable_messages')} messages readable{of}; the metrics cover "
        "only those"
    ]
    lines += [f"{label}:   skipped {region['description']}" for region in run.get("skipped", [])]
    missing = integrity.get("missing") or {}
    if missing:
        lines.append(
            f"{label}:   missing against metadata.yaml: "
            + ", ".join(f"{t} {n}" for t, n in missing.items())
        )
    return lines


def _other_gaps(run: dict[str, Any]) -> bool:
    """Whether a run is incomplete for a reason besides its missing messages."""
    return bool(run.get("ended_early")) or _salvaged(run)


def _salvaged(run: dict[str, Any]) -> bool:
    return bool((run.get("integrity") or {}).get("incomplete"))


def format_table(result: dict[str, Any]) -> str:
    """The terminal table: one column per run, then each run over the baseline."""
    order = result["order"]
    runs = result["runs"]
    lines = []
    for n in order:
        r = runs[n]["run"]
        lines.append(
            f"{n}: {r['source']}; {r['controller']}, {r['mode']}; metrics over "
            f"t >= {r['settle_s']:g} s ({r['settle_source']}); torque limit "
            f"{_fmt(r['torque_limit_nm'])} N m ({r['torque_limit_source']})"
        )
        lines += _incomplete_lines(n, r)
    ratio_cols = _ratio_columns(result)
    if ratio_cols:
        lines.append(f"ratio = run / baseline ({result['baseline']})")
    headers = list(order) + [_ratio_header(result, n) for n in ratio_cols]
    widths = [max(12, len(h) + 2) for h in headers]
    lines += ["", f"{'':{_LABEL_WIDTH}s}" + "".join(f"{h:>{w}s}" for h, w in zip(headers, widths))]
    section = None
    for sec, label, values in _rows(result):
        if sec != section and section is not None:
            lines.append("")
        section = sec
        key = _ROW_KEY.get(label)
        cells = [_fmt(v) for v in values]
        for n in ratio_cols:
            cells.append(_fmt(result["comparison"][n].get(key)) if key in COMPARED_KEYS else "")
        lines.append(
            f"{label:{_LABEL_WIDTH}s}" + "".join(f"{c:>{w}s}" for c, w in zip(cells, widths))
        )
    for n in order:
        lines += _segment_lines(n, runs[n])
    for n in order:
        for note in runs[n]["run"]["notes"]:
            lines.append(f"{n}: {note}")
    return "\n".join(lines)


_SEGMENT_LABELS = {key: label for key, label in TABLE_ROWS + DISTURBANCE_ROWS}


def _change_text(change: dict[str, Any]) -> str:
    """``NODE name = value, ...`` of a change in metrics.json form."""

    def text(value: Any) -> str:
        return f"{value:g}" if isinstance(value, float) else str(value)

    values = ", ".join(f"{k} = {text(v)}" for k, v in change["changes"].items())
    by = change.get("by") or ""
    source = ParameterChange(0.0, 0, change["node"], {}, by).source_text()
    return f"{change['node']} {values}" + (f", {source}" if source else "")


def _segment_header(segment: dict[str, Any]) -> str:
    return f"t in [{segment['from_s']:g}, {segment['to_s']:g}) s"


def _segment_lines(name: str, metrics: dict[str, Any]) -> list[str]:
    """The terminal form of a run's parameter changes and its metrics per segment."""
    segments = metrics.get("segments")
    if not segments:
        return []
    lines = ["", f"{name}: parameter changes (in effect from the step named)"]
    for c in metrics.get("parameter_changes", []):
        lines.append(f"  t = {c['t_s']:.3f} s (step {c['step']}): {_change_text(c)}")
    headers = [_segment_header(g) for g in segments]
    widths = [max(12, len(h) + 2) for h in headers]
    cells = "".join(f"{h:>{w}s}" for h, w in zip(headers, widths))
    lines.append(f"{'  metrics per segment':{_LABEL_WIDTH}s}" + cells)
    for key in SEGMENT_KEYS:
        cells = [_fmt(g.get(key)) for g in segments]
        lines.append(
            f"{'  ' + _SEGMENT_LABELS[key]:{_LABEL_WIDTH}s}"
            + "".join(f"{c:>{w}s}" for c, w in zip(cells, widths))
        )
    return lines


DISTURBANCE_DEFINITIONS = """\
The observer (LADRC's ESO) estimates the TOTAL disturbance f of its model qdd = f + b0 u:
gravity, coupling, friction, the input-gain error and the injected torque together. The
controller publishes z3/b0, an equivalent torque. The true total in the same units is
f_true/b0 = qdd_true/b0 - u, with qdd_true = FD(q, qd, u + d) of the truth model at the
recorded state, the torque u the plant applied over the previous period and the injected d.

- injected d RMS: the size of the injected disturbance torque (/plant/disturbance).
- true total f/b0 RMS: the size of what the observer has to estimate.
- (a) est - injected RMS = RMS(z3/b0 - d). Not an observer error: the estimate also carries
  gravity (~20 N m), coupling and model error, so (a) is large by construction.
- (b) est - true total RMS/max = RMS/max of z3/b0 - f_true/b0: the observer's estimation
  error, the fair measure of how the estimate follows the disturbance (the injected wave
  included).
- estimate lag: the delay L (whole control periods, up to 100 ms) minimising
  RMS(z3/b0(t_k) - f_true/b0(t_k - L)); about 3/w_o for this observer. "(b) at that lag" is
  that minimum: the error left once the delay is taken out.
"""

TIMING_DEFINITIONS = """\
The wall-clock command age (state published -> command applied) is not in a bag (the realtime
plant measures it and logs it). What the bag shows, on the grid of /joint_states stamps:
effort messages per joint and step (1 in a clean lockstep run; the step-0 re-send can add one),
joint-steps with no effort stamped t_k, state stamp gaps (> 1.5 h), and the applied torque
the plant reports in /joint_states at t_k+1 checked against the commands: its age is 0 when it
is sat(u_k), k - j when it is an earlier command sat(u_j); "matches no command" otherwise (e.g.
no command had arrived yet); a step whose command is not in the bag, or not finite, is not
judged. The normal age is the contract's (docs/controller_interface.md): 0 periods in lockstep
(the answer to state k acts over the period after t_k), 1 in realtime (the one-sample delay:
it acts over the next period); "commands of normal age" is the fraction of judged joint-steps
whose applied command was no older than that, "late commands" counts the older ones, with
their ages. A clean run reads 1 and 0 in either mode. Repeated state stamps: the plant's
re-sends of step 0 until every node has matched.
metrics.json also holds, per joint, the receive delay (log time - stamp, on the simulated
clock of a use_sim_time recording, whose log time is the simulated time at the message's
publication): 0 for an answer published before the next step's /clock, one period per step
later. The realtime plant's own measurement (command age percentiles, deadline-miss rate),
announced in /plant/run_end and recorded in the bag, is copied into loop_timing.plant_timing.
In a realtime run each controller's answer time, the publish time of its effort stamped t_k
minus that of the /joint_states stamped t_k (DDS source timestamps, one machine's clock), is
given in periods in loop_timing.answer_times (median, p99, max, answers later than 1 h per
joint) and drawn in timing.png against the period and the plant's command age.
"""


def format_markdown(result: dict[str, Any]) -> str:
    """report.md: runs, the metrics table with ratios, definitions, timing, figures."""
    order = result["order"]
    runs = result["runs"]
    base = result["baseline"]
    ratio_cols = _ratio_columns(result)
    out = [f"# {result.get('title', 'Run analysis')}", ""]
    out += [
        "## Runs",
        "",
        "| run | source | controller | mode | metrics window | torque limit | b0 | robot |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for n in order:
        r = runs[n]["run"]
        b0 = "-" if r["b0"] is None else ", ".join(f"{v:.4g}" for v in r["b0"])
        out.append(
            f"| {n} | {r['source']} | {r['controller']} | {r['mode']} | "
            f"t >= {r['settle_s']:g} s ({r['settle_source']}) | "
            f"{_fmt(r['torque_limit_nm'])} N m ({r['torque_limit_source']}) | "
            f"{b0} ({r['b0_source']}) | {r['robot_source']} |"
        )
    out += [
        "",
        "Joint angles q: " + "; ".join(f"{n}: {runs[n]['run']['q_source']}" for n in order) + ".",
        "",
    ]
    incomplete = [line for n in order for line in _incomplete_lines(n, runs[n]["run"])]
    if incomplete:
        out += ["## Integrity: INCOMPLETE runs", ""]
        out += [f"- {line.replace(':   ', ': ', 1)}" for line in incomplete] + [""]
    out += ["## Metrics", ""]
    head = "| metric | " + " | ".join(order) + "".join(f" | {n} / {base}" for n in ratio_cols)
    out += [head + " |", "|---" * (1 + len(order) + len(ratio_cols)) + "|"]
    for _sec, label, values in _rows(result):
        key = _ROW_KEY.get(label)
        cells = [_fmt(v) for v in values]
        for n in ratio_cols:
            cells.append(_fmt(result["comparison"][n].get(key)) if key in COMPARED_KEYS else "")
        out.append(f"| {label} | " + " | ".join(cells) + " |")
    out += ["", "Per joint (joint1, joint2, joint3):", ""]
    for n in order:
        pj = runs[n]["per_joint"]
        parts = [
            f"{k} [{', '.join(_fmt(v) for v in vals)}]"
            for k, vals in pj.items()
            if any(not math.isnan(_number(v)) for v in vals)
        ]
        out.append(f"- {n}: " + "; ".join(parts))
    out += [
        "",
        "## Definitions",
        "",
        "Tracking: e_q = q_ref - q; e_p = |FK(q_ref) - FK(q)|; "
        "RMS over every sample (and joint) in the window, max = largest magnitude. Torque: "
        "the commanded u_k; saturation time = time with some |u_k,i| at the limit.",
        "",
        "### Disturbance",
        "",
        DISTURBANCE_DEFINITIONS,
    ]
    if any("loop_timing" in runs[n] for n in order):
        out += ["### Loop timing", "", TIMING_DEFINITIONS]
    changed = [n for n in order if runs[n].get("segments")]
    if changed:
        out += ["## Parameter changes", ""]
        for n in changed:
            segments = runs[n]["segments"]
            out += [f"{n}: changes in effect from the step named (a bag's /parameter_applied)", ""]
            out += [
                f"- t = {c['t_s']:.3f} s (step {c['step']}): {_change_text(c)}"
                for c in runs[n]["parameter_changes"]
            ]
            out += ["", "| metric | " + " | ".join(_segment_header(g) for g in segments) + " |"]
            out += ["|---" * (1 + len(segments)) + "|"]
            for key in SEGMENT_KEYS:
                out.append(
                    f"| {_SEGMENT_LABELS[key]} | "
                    + " | ".join(_fmt(g.get(key)) for g in segments)
                    + " |"
                )
            out.append("")
    notes = [(n, note) for n in order for note in runs[n]["run"]["notes"]]
    if notes:
        out += ["## Notes", ""] + [f"- {n}: {note}" for n, note in notes] + [""]
    if result.get("figures"):
        out += ["## Figures", ""]
        captions = {
            "path": "Platform path, reference vs actual (3-D and projections)",
            "joints": "Joint tracking and tracking error",
            "cartesian_error": "Cartesian tracking error",
            "torques": "Commanded joint torques",
            "disturbance": "Injected and total disturbance against the estimate",
            "parameter_changes": "Tracking error and disturbance estimate before and after "
            "the parameter changes",
            "timing": "Realtime: the controllers' answer times against the control period",
        }
        for name, file in result["figures"].items():
            out += [f"![{captions.get(name, name)}]({file})", ""]
    return "\n".join(out) + "\n"
