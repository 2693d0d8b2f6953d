"""PNG figures of analysed runs, in the style of the paper's figures (matplotlib, Agg canvas).

One file per figure, every run of the comparison overlaid (run i in colour Ci, the reference
black dashed); every axis labelled with its unit, every figure titled, with a legend:

    path.png               platform path, reference (wide grey) against actual: 3-D view and
                           the x-y, y-z and x-z projections [mm] (paper Figs. 7 and 13); the
                           actual path is drawn with its deviation from the reference magnified
                           by a round factor (named in the legend), since sub-millimetre errors
                           on a 400 mm path would otherwise hide under the reference
    joints.png             per joint: angle, reference against actual [deg], and the tracking
                           error q_ref - q [mrad] against time (paper Figs. 10 and 12)
    cartesian_error.png    e = FK(q_ref) - FK(q): x, y, z components and |e| [mm] against time
    torques.png            per joint: commanded torque u_k [N m] against time
    disturbance.png        per joint: injected d, true total disturbance f_true/b0 and the
                           observer's estimate z3/b0 [N m], and the estimation error
                           z3/b0 - f_true/b0 (only when some run has an estimate or a disturbance)
    parameter_changes.png  for the first run with runtime parameter changes: per joint the
                           tracking error [mrad], joint 1's estimate z3/b0 against the true
                           total f_true/b0, and the estimation error per joint [N m], each with
                           its RMS per segment between changes written on the plot
    timing.png             realtime runs only: per joint, the controller's answer time (effort
                           publish time - state publish time of the same stamp, in control
                           periods h) over the run and as a histogram, against the period (the
                           budget within which an answer acts in the next period) and the
                           plant's command age p50/p99 (delta_analysis.answer_times)

Topics sampled every n-th step (eso_state, /plant/disturbance) sit on the per-step time grid
with NaN between their samples; they are drawn through their own samples (``_samples``), not
as the gappy grid, on which a line would have nothing to join.

The settling window's start is marked by a dotted vertical line on the time plots, every
runtime parameter change by a dash-dotted one. Figures are
drawn on ``matplotlib.figure.Figure`` objects (no pyplot state), so this works headless.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from delta_analysis.answer_times import AnswerTimes
from delta_sim.plant_setup import JOINTS

__all__ = ["FIGURE_NAMES", "REALTIME_FIGURE_NAMES", "write_figures"]

FIGURE_NAMES = ("path", "joints", "cartesian_error", "torques", "disturbance", "parameter_changes")
REALTIME_FIGURE_NAMES = ("timing",)
"""Figures drawn only for realtime runs whose bag holds publish times."""
CHANGE_STYLE = {"color": "0.25", "linestyle": "-.", "linewidth": 1.0}
DPI = 110
STYLE = {
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 9,
    "figure.titlesize": 13,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.2,
}
REF_STYLE = {"color": "k", "linestyle": "--", "linewidth": 1.0}


class FigureRun:
    """What a figure needs of one analysed run (kept small so tests can build one)."""

    def __init__(
        self,
        label: str,
        t: np.ndarray,
        q: np.ndarray,
        q_ref: np.ndarray,
        p: np.ndarray,
        p_ref: np.ndarray,
        command: np.ndarray,
        disturbance: np.ndarray,
        estimate: np.ndarray,
        total: np.ndarray | None,
        settle_s: float,
        torque_limit_nm: float,
    ) -> None:
        self.label, self.t, self.q, self.q_ref = label, t, q, q_ref
        self.p, self.p_ref, self.command = p, p_ref, command
        self.disturbance, self.estimate, self.total = disturbance, estimate, total
        self.settle_s, self.torque_limit_nm = settle_s, torque_limit_nm
        self.changes: list[tuple[float, str, str]] = []  # (t [s], node, "name = value, ...")
        self.segments: list[dict] = []  # report's metrics per segment between changes
        self.answer_times: AnswerTimes | None = None  # realtime bag: answer times (timing.png)

    @property
    def has_estimate(self) -> bool:
        return bool(np.any(np.isfinite(self.estimate)))

    @property
    def has_disturbance(self) -> bool:
        d = self.disturbance
        return bool(np.any(np.isfinite(d) & (d != 0.0)))


def _colour(i: int) -> str:
    return f"C{i % 10}"


def _mark_settle(ax, runs: Sequence[FigureRun]) -> None:
    """The start of the metrics window (dotted) and every parameter change (dash-dotted)."""
    for s in sorted({r.settle_s for r in runs}):
        ax.axvline(s, color="0.5", linestyle=":", linewidth=1.0)
    for t in sorted({c[0] for r in runs for c in r.changes}):
        ax.axvline(t, label="parameter change", **CHANGE_STYLE)


def _same_reference(runs: Sequence[FigureRun]) -> bool:
    first = runs[0]
    for r in runs[1:]:
        if r.q_ref.shape != first.q_ref.shape or not np.allclose(
            r.q_ref, first.q_ref, rtol=0.0, atol=1e-9, equal_nan=True
        ):
            return False
    return True


def _samples(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The finite samples of ``y`` against ``t``: a topic sampled every n-th step is NaN between
    its samples on the step grid, and a line through that grid draws nothing."""
    keep = np.isfinite(y)
    return t[keep], y[keep]


PATH_REF_STYLE = {"color": "0.6", "linewidth": 3.5, "alpha": 0.7, "solid_capstyle": "round"}


def _deviation_gain(runs: Sequence[FigureRun]) -> float:
    """A round factor (1, 2, 5, 10, 20, ...) that makes the largest deviation of an actual path
    from its reference about 4 % of the path's extent; 1 when it is already that large."""
    extent = max(float(np.nanmax(np.ptp(r.p_ref, axis=0))) for r in runs)
    worst = max(float(np.nanmax(np.linalg.norm(r.p - r.p_ref, axis=1))) for r in runs)
    if not np.isfinite(worst) or worst <= 0.0 or worst >= 0.04 * extent:
        return 1.0
    raw = 0.04 * extent / worst
    decade = 10.0 ** np.floor(np.log10(raw))
    return float(max(m * decade for m in (1.0, 2.0, 5.0) if m * decade <= raw))


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    return path


def _suptitle(fig: Figure, text: str, runs: Sequence[FigureRun]) -> None:
    fig.suptitle(text + "  -  " + " vs ".join(r.label for r in runs))


def _figure_legend(fig: Figure, axes: Sequence) -> int:
    """One legend below the plots with every distinct line label of ``axes``; rows used."""
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    ncol = min(4, max(1, len(labels)))
    fig.legend(handles, labels, loc="lower center", ncol=ncol, frameon=False)
    return -(-len(labels) // ncol)


def _layout(fig: Figure, legend_rows: int, wspace: float = 0.25, hspace: float = 0.2) -> None:
    """Fixed margins (faster than tight_layout and the same for every run)."""
    height = fig.get_figheight()
    bottom = (0.55 + 0.25 * legend_rows) / height
    fig.subplots_adjust(
        left=0.08, right=0.98, top=1.0 - 0.75 / height, bottom=bottom, wspace=wspace, hspace=hspace
    )


def _window_ylim(ax, t: Sequence[np.ndarray], y: Sequence[np.ndarray], settle_s: float) -> None:
    """Scale the y axis to the data after the settling window (the start-up transient of an
    observer would otherwise flatten the rest); the clipped part is noted on the plot."""
    inside = [yy[tt >= settle_s] for tt, yy in zip(t, y)]
    inside = np.concatenate([v[np.isfinite(v)] for v in inside]) if inside else np.zeros(0)
    everything = np.concatenate([v[np.isfinite(v)] for v in y]) if y else np.zeros(0)
    if inside.size == 0 or everything.size == 0:
        return
    lo, hi = float(inside.min()), float(inside.max())
    pad = 0.15 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.1
    lo, hi = lo - pad, hi + pad
    if everything.min() < lo or everything.max() > hi:
        ax.set_ylim(lo, hi)
        ax.text(
            0.01,
            0.97,
            "before the window: clipped",
            transform=ax.transAxes,
            ha="left",
            va="top",
            fontsize=8,
            color="0.4",
        )


def path_figure(runs: Sequence[FigureRun], path: Path) -> Path:
    """3-D path with its three projections (file ``path.png``)."""
    fig = Figure(figsize=(11.5, 9.5))
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    views = [
        (fig.add_subplot(2, 2, 2), 0, 1, "x-y (top view)"),
        (fig.add_subplot(2, 2, 3), 1, 2, "y-z"),
        (fig.add_subplot(2, 2, 4), 0, 2, "x-z"),
    ]
    refs = [runs[0]] if _same_reference(runs) else list(runs)
    axis = "xyz"
    gain = _deviation_gain(runs)
    for j, r in enumerate(refs):
        ref = r.p_ref * 1e3
        label = "reference" if len(refs) == 1 else f"reference ({r.label})"
        style = dict(PATH_REF_STYLE) if len(refs) == 1 else {**PATH_REF_STYLE, "color": _colour(j)}
        ax3.plot(ref[:, 0], ref[:, 1], ref[:, 2], label=label, **style)
        for ax, a, b, _ in views:
            ax.plot(ref[:, a], ref[:, b], label=label, **style)
    for i, r in enumerate(runs):
        p = (r.p_ref + gain * (r.p - r.p_ref)) * 1e3
        label = f"actual ({r.label})" + (f", deviation x{gain:g}" if gain != 1.0 else "")
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=_colour(i), linewidth=1.0, label=label)
        for ax, a, b, _ in views:
            ax.plot(p[:, a], p[:, b], color=_colour(i), linewidth=1.0, label=label)
    ax3.set_xlabel("x [mm]")
    ax3.set_ylabel("y [mm]")
    ax3.set_zlabel("z [mm]")
    ax3.set_title("3-D path")
    for ax, a, b, title in views:
        ax.set_xlabel(f"{axis[a]} [mm]")
        ax.set_ylabel(f"{axis[b]} [mm]")
        ax.set_title(f"projection {title}")
        ax.set_aspect("equal", adjustable="datalim")
    rows = _figure_legend(fig, [views[0][0]])
    title = "Platform path, reference vs actual"
    if gain != 1.0:
        title += f" (actual: its deviation from the reference magnified x{gain:g})"
    _suptitle(fig, title, runs)
    _layout(fig, rows, wspace=0.3, hspace=0.3)
    return _save(fig, path)


def joints_figure(runs: Sequence[FigureRun], path: Path) -> Path:
    """Per joint: angle tracking [deg] and tracking error [mrad] (file ``joints.png``)."""
    fig = Figure(figsize=(12, 9))
    axes = fig.subplots(3, 2, sharex=True)
    refs = [runs[0]] if _same_reference(runs) else list(runs)
    for j in range(3):
        ax_q, ax_e = axes[j]
        for k, r in enumerate(refs):
            style = REF_STYLE if len(refs) == 1 else {**REF_STYLE, "color": _colour(k)}
            ax_q.plot(
                r.t,
                np.degrees(r.q_ref[:, j]),
                zorder=3,
                label="reference" if len(refs) == 1 else f"reference ({r.label})",
                **style,
            )
        for i, r in enumerate(runs):
            ax_q.plot(r.t, np.degrees(r.q[:, j]), color=_colour(i), label=f"actual ({r.label})")
            ax_e.plot(r.t, (r.q_ref[:, j] - r.q[:, j]) * 1e3, color=_colour(i), label=r.label)
        ax_q.set_ylabel(f"{JOINTS[j]} angle [deg]")
        ax_e.set_ylabel(f"{JOINTS[j]} error [mrad]")
        _mark_settle(ax_q, runs)
        _mark_settle(ax_e, runs)
    axes[0][0].set_title("joint angle, reference vs actual")
    axes[0][1].set_title("tracking error q_ref - q (dotted: start of the metrics window)")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    rows = _figure_legend(fig, [axes[0][0]])
    _suptitle(fig, "Joint tracking", runs)
    _layout(fig, rows)
    return _save(fig, path)


def cartesian_error_figure(runs: Sequence[FigureRun], path: Path) -> Path:
    """Components and norm of the Cartesian error [mm] (file ``cartesian_error.png``)."""
    fig = Figure(figsize=(11, 9))
    axes = fig.subplots(4, 1, sharex=True)
    for i, r in enumerate(runs):
        e = (r.p_ref - r.p) * 1e3
        for c in range(3):
            axes[c].plot(r.t, e[:, c], color=_colour(i), label=r.label)
        axes[3].plot(r.t, np.linalg.norm(e, axis=1), color=_colour(i), label=r.label)
    for c, name in enumerate(("e_x", "e_y", "e_z", "|e|")):
        axes[c].set_ylabel(f"{name} [mm]")
        _mark_settle(axes[c], runs)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title("e = FK(q_ref) - FK(q); dotted line: start of the metrics window")
    rows = _figure_legend(fig, [axes[0]])
    _suptitle(fig, "Cartesian tracking error", runs)
    _layout(fig, rows)
    return _save(fig, path)


def torques_figure(runs: Sequence[FigureRun], path: Path) -> Path:
    """Commanded torque per joint [N m] (file ``torques.png``)."""
    fig = Figure(figsize=(11, 8))
    axes = fig.subplots(3, 1, sharex=True)
    for j in range(3):
        ax = axes[j]
        peak = 0.0
        for i, r in enumerate(runs):
            ax.plot(r.t, r.command[:, j], color=_colour(i), label=r.label)
            finite = r.command[:, j][np.isfinite(r.command[:, j])]
            peak = max(peak, float(np.max(np.abs(finite))) if finite.size else 0.0)
        limit = min(r.torque_limit_nm for r in runs)
        if peak > 0.7 * limit:
            for sign in (1, -1):
                ax.axhline(
                    sign * limit,
                    color="r",
                    linestyle="--",
                    linewidth=0.8,
                    label="torque limit" if sign > 0 else None,
                )
        ax.set_ylabel(f"{JOINTS[j]} torque [N m]")
        _mark_settle(ax, runs)
    axes[0].set_title("commanded torque u_k; dotted line: start of the metrics window")
    axes[-1].set_xlabel("time [s]")
    rows = _figure_legend(fig, list(axes))
    _suptitle(fig, "Joint torques", runs)
    _layout(fig, rows)
    return _save(fig, path)


def disturbance_figure(runs: Sequence[FigureRun], path: Path) -> Path:
    """Injected disturbance, true total disturbance, estimate, and error (``disturbance.png``)."""
    fig = Figure(figsize=(12.5, 9.5))
    axes = fig.subplots(3, 2, sharex=True)
    with_d = [r for r in runs if r.has_disturbance]
    settle = min(r.settle_s for r in runs)
    for j in range(3):
        ax_s, ax_e = axes[j]
        if with_d:
            r = with_d[0]
            ax_s.plot(
                *_samples(r.t, r.disturbance[:, j]), color="k", linewidth=1.4, label="injected d"
            )
        ts, es = [], []
        for i, r in enumerate(runs):
            if not r.has_estimate:
                continue
            if r.total is not None:
                ax_s.plot(
                    *_samples(r.t, r.total[:, j]),
                    color=_colour(i),
                    linestyle="--",
                    linewidth=1.0,
                    label=f"true total f/b0 ({r.label})",
                )
                t_err, err = _samples(r.t, r.estimate[:, j] - r.total[:, j])
                ax_e.plot(t_err, err, color=_colour(i), label=f"estimate error ({r.label})")
                es.append(err)
                ts.append(t_err)
            ax_s.plot(
                *_samples(r.t, r.estimate[:, j]),
                color=_colour(i),
                alpha=0.85,
                label=f"estimate z3/b0 ({r.label})",
            )
        if ts:
            _window_ylim(ax_e, ts, es, settle)
        ax_s.set_ylabel(f"{JOINTS[j]} torque [N m]")
        ax_e.set_ylabel(f"{JOINTS[j]} error [N m]")
        _mark_settle(ax_s, runs)
        _mark_settle(ax_e, runs)
        if not ax_e.get_legend_handles_labels()[0]:
            ax_e.text(
                0.5, 0.5, "no observer estimate", ha="center", va="center", transform=ax_e.transAxes
            )
    axes[0][0].set_title("injected, true total and estimated disturbance")
    axes[0][1].set_title("estimation error z3/b0 - f_true/b0 (colour: run)")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    rows = _figure_legend(fig, [axes[0][0]])
    fig.suptitle(disturbance_title(runs))
    _layout(fig, rows)
    return _save(fig, path)


def disturbance_title(runs: Sequence[FigureRun]) -> str:
    """The title of ``disturbance.png``: the runs whose estimate it draws, and the runs it
    leaves out for want of an observer (PID), by name."""
    drawn = [r.label for r in runs if r.has_estimate]
    without = [r.label for r in runs if not r.has_estimate]
    if drawn:
        text = "Disturbance and the observer's estimate  -  " + ", ".join(drawn)
    else:
        text = "Injected disturbance"
    if without:
        text += f" ({', '.join(without)}: no observer, no estimate drawn)"
    return text


def _segment_rms(ax, run: FigureRun, key: str, unit: str) -> None:
    """Write each segment's RMS of ``key`` on ``ax``, above the segment."""
    for segment in run.segments:
        value = segment.get(key)
        if not isinstance(value, (int, float)) or not np.isfinite(value):
            continue
        middle = 0.5 * (segment["from_s"] + segment["to_s"])
        ax.text(
            middle,
            0.97,
            f"RMS {value:.3g} {unit}",
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="top",
            fontsize=9,
            bbox={"facecolor": "white", "edgecolor": "0.7", "alpha": 0.8},
        )


def _changes_title(changes: Sequence[tuple[float, str, str]], most: int = 3) -> str:
    """``t = 3 s: name = v on /a, /b; ...``: the changes grouped by time and values."""
    groups: dict[tuple[float, str], list[str]] = {}
    for t, node, values in changes:
        groups.setdefault((t, values), []).append(node)
    parts = [
        f"t = {t:g} s: {values} on {', '.join(nodes)}" for (t, values), nodes in groups.items()
    ]
    return "; ".join(parts[:most]) + (" ..." if len(parts) > most else "")


def parameter_changes_figure(run: FigureRun, path: Path) -> Path:
    """Tracking error and disturbance estimate around the changes (``parameter_changes.png``)."""
    fig = Figure(figsize=(12, 9.5))
    axes = fig.subplots(3, 1, sharex=True)
    show = run.t >= min(run.settle_s, min(c[0] for c in run.changes))
    t = run.t[show]
    for j in range(3):
        axes[0].plot(
            t, (run.q_ref[show, j] - run.q[show, j]) * 1e3, color=_colour(j), label=JOINTS[j]
        )
    axes[0].set_ylabel("tracking error q_ref - q [mrad]")
    _segment_rms(axes[0], run, "joint_rms_mrad", "mrad")
    if run.has_estimate:
        axes[1].plot(
            *_samples(t, run.estimate[show, 0]), color="C0", label="estimate z3/b0 (joint1)"
        )
        if run.total is not None:
            axes[1].plot(
                *_samples(t, run.total[show, 0]),
                color="k",
                linestyle="--",
                label="true total f/b0 (joint1)",
            )
            for j in range(3):
                axes[2].plot(
                    *_samples(t, run.estimate[show, j] - run.total[show, j]),
                    color=_colour(j),
                    label=JOINTS[j],
                )
            _segment_rms(axes[2], run, "disturbance_estimate_vs_total_rms_nm", "N m")
    axes[1].set_ylabel("joint1 disturbance [N m]")
    axes[2].set_ylabel("estimation error [N m]")
    if not axes[2].get_legend_handles_labels()[0]:
        axes[2].text(0.5, 0.5, "no estimate to compare", ha="center", transform=axes[2].transAxes)
    for ax in axes:
        _mark_settle(ax, [run])
    axes[0].set_title(_changes_title(run.changes), fontsize=9)
    axes[-1].set_xlabel("time [s]")
    rows = _figure_legend(fig, list(axes))
    fig.suptitle(f"Before and after the parameter changes  -  {run.label}")
    _layout(fig, rows)
    return _save(fig, path)


PERIOD_STYLE = {"color": "C3", "linestyle": "-", "linewidth": 1.4}
PERIOD_LABEL = "1 period h: the budget to act in the next period"
PLANT_AGE_STYLES = {
    "p50": {"linestyle": "--", "linewidth": 1.1},
    "p99": {"linestyle": ":", "linewidth": 1.4},
}


def _timed(runs: Sequence[FigureRun]) -> list[tuple[int, FigureRun]]:
    """(index, run) of the runs with answer times: a run keeps its colour C<index>."""
    return [(i, r) for i, r in enumerate(runs) if r.answer_times and r.answer_times.available]


def _answer_ylim(runs: Sequence[FigureRun]) -> tuple[float, float, float, int]:
    """(bottom and top of the answer-time axis [periods], largest answer, answers above the
    top): room for the period line, the plant's p99 and the answers up to their 99.9th
    percentile, with the numbers' box above them (a rare far outlier would otherwise flatten
    the rest); below 0 only if some answer is (the two publishers' clocks disagree)."""
    values = np.concatenate(
        [r.answer_times.periods[np.isfinite(r.answer_times.periods)] for r in runs]
    )
    marks = [1.0, float(np.percentile(values, 99.9))]
    marks += [r.answer_times.plant_age_p99_periods for r in runs]
    top = max(m for m in marks if np.isfinite(m)) / (0.85 if len(runs) == 1 else 0.75)
    biggest = float(values.max())
    if biggest <= top * 1.5:
        top = max(top, biggest * 1.05)
    bottom = min(0.0, 1.05 * float(values.min()))
    return bottom, top, biggest, int(np.count_nonzero(values > top))


def _answer_text(runs: Sequence[FigureRun], j: int, several: bool) -> str:
    lines = []
    for r in runs:
        s = r.answer_times.summary()[r.answer_times.joints[j]]
        lines.append(
            (f"{r.label}: " if several else "")
            + f"median {s['median']:.3g} h, p99 {s['p99']:.3g} h, max {s['max']:.3g} h; "
            + f"later than 1 h: {s['over_period']} of {s['answers']}"
            + f" ({100.0 * s['over_period_fraction']:.2g} %)"
        )
    return "\n".join(lines)


def timing_title(runs: Sequence[FigureRun]) -> str:
    """The title of ``timing.png``: what is drawn, the period, and the plant's miss rate."""
    runs = [r for _, r in _timed(runs)]
    periods = sorted({r.answer_times.period_s for r in runs})
    h = " / ".join(f"{p * 1e3:g} ms" for p in periods)
    text = f"Realtime: controller answer time vs. the control period h = {h}"
    text += "  -  " + ", ".join(r.label for r in runs)
    misses = [
        f"{r.label} {100.0 * r.answer_times.deadline_miss_rate:.3g} %"
        if len(runs) > 1
        else f"{100.0 * r.answer_times.deadline_miss_rate:.3g} %"
        for r in runs
        if np.isfinite(r.answer_times.deadline_miss_rate)
    ]
    if misses:
        text += "\nthe plant's deadline misses (commands applied late): " + ", ".join(misses)
    return text


def timing_figure(runs: Sequence[FigureRun], path: Path) -> Path:
    """Per joint: answer time [periods] over the run and its histogram (``timing.png``), of
    the runs with answer times (each in its colour among ``runs``)."""
    timed = _timed(runs)
    fig = Figure(figsize=(12.5, 10))
    grid = fig.add_gridspec(3, 2, width_ratios=(3.2, 1.0))
    bottom, top, biggest, above = _answer_ylim([r for _, r in timed])
    several = len(timed) > 1
    bins = np.linspace(bottom, top, 121)
    periods = {r.answer_times.period_s for _, r in timed}
    axes = []
    for j in range(3):
        ax_t = fig.add_subplot(grid[j, 0], sharex=axes[0][0] if axes else None)
        ax_h = fig.add_subplot(grid[j, 1], sharey=ax_t)
        axes.append((ax_t, ax_h))
        explained = False
        for i, r in timed:
            a = r.answer_times
            keep = np.isfinite(a.periods[:, j])
            t, y = a.t[keep], a.periods[keep, j]
            ax_t.plot(
                t,
                y,
                linestyle="none",
                marker=".",
                markersize=1.5,
                alpha=0.5,
                color=_colour(i),
                label=f"answer time, one dot per step ({r.label})",
            )
            ax_h.hist(
                np.minimum(y, top),
                bins=bins,
                orientation="horizontal",
                histtype="stepfilled" if not several else "step",
                alpha=0.6 if not several else 1.0,
                color=_colour(i),
                log=True,
            )
            for key, value in (
                ("p50", a.plant_age_p50_periods),
                ("p99", a.plant_age_p99_periods),
            ):
                if np.isfinite(value):
                    style = {**PLANT_AGE_STYLES[key], "color": _colour(i) if several else "0.3"}
                    label = f"plant's command age {key} = {value:.3g} h" + (
                        f" ({r.label})" if several else ""
                    )
                    if key == "p50" and not explained:
                        label += " (state sent -> the period start applying its answer)"
                        explained = True
                    ax_t.axhline(value, label=label, **style)
                    ax_h.axhline(value, **style)
        ax_t.axhline(1.0, label=PERIOD_LABEL, **PERIOD_STYLE)
        ax_h.axhline(1.0, **PERIOD_STYLE)
        ax_t.set_ylim(bottom, top)
        ax_t.set_ylabel(f"{JOINTS[j]} answer time [periods h]")
        ax_t.text(
            0.01,
            0.97,
            _answer_text([r for _, r in timed], j, several),
            transform=ax_t.transAxes,
            ha="left",
            va="top",
            fontsize=8.5,
            bbox={"facecolor": "white", "edgecolor": "0.7", "alpha": 0.85},
        )
        if above:
            ax_t.text(
                0.99,
                0.97,
                f"{above} answer(s) above the axis, up to {biggest:.3g} h",
                transform=ax_t.transAxes,
                ha="right",
                va="top",
                fontsize=8,
                color="0.4",
            )
        ax_h.tick_params(labelleft=False)
        if len(periods) == 1:
            h_ms = next(iter(periods)) * 1e3
            ms = ax_h.secondary_yaxis(
                "right", functions=(lambda v, h=h_ms: v * h, lambda v, h=h_ms: v / h)
            )
            ms.set_ylabel("answer time [ms]")
    for ax_t, _ in axes[:-1]:
        ax_t.tick_params(labelbottom=False)
    axes[0][0].set_title(
        "answer time = effort publish time - /joint_states publish time, same stamp t_k",
        fontsize=10,
    )
    axes[0][1].set_title("distribution", fontsize=10)
    axes[-1][0].set_xlabel("time t_k of the state answered [s]")
    axes[-1][1].set_xlabel("steps (log scale)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, frameon=False)
    rows = -(-len(labels) // 2)
    fig.suptitle(timing_title(runs))
    height = fig.get_figheight()
    fig.subplots_adjust(
        left=0.07,
        right=0.93,
        top=1.0 - 1.0 / height,
        bottom=(0.75 + 0.25 * rows) / height,
        wspace=0.05,
        hspace=0.15,
    )
    for handle in fig.legends[0].legend_handles:  # the dots of the legend big enough to see
        if getattr(handle, "get_marker", lambda: None)() == ".":
            handle.set_markersize(8)
            handle.set_alpha(1.0)
    return _save(fig, path)


def write_figures(runs: Sequence[FigureRun], out_dir: str | Path) -> dict[str, Path]:
    """Write every figure that applies to ``runs`` into ``out_dir``; name -> file.

    ``disturbance.png`` is skipped when no run has an observer estimate or a non-zero
    injected disturbance, ``parameter_changes.png`` when no run has parameter changes,
    ``timing.png`` when no run has answer times (realtime bags only: lockstep and offline
    runs have none).
    """
    if not runs:
        return {}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    with matplotlib.rc_context(STYLE):
        written["path"] = path_figure(runs, out / "path.png")
        written["joints"] = joints_figure(runs, out / "joints.png")
        written["cartesian_error"] = cartesian_error_figure(runs, out / "cartesian_error.png")
        written["torques"] = torques_figure(runs, out / "torques.png")
        if any(r.has_estimate or r.has_disturbance for r in runs):
            written["disturbance"] = disturbance_figure(runs, out / "disturbance.png")
        changed = [r for r in runs if r.changes]
        if changed:
            written["parameter_changes"] = parameter_changes_figure(
                changed[0], out / "parameter_changes.png"
            )
        if _timed(runs):
            written["timing"] = timing_figure(runs, out / "timing.png")
    return written
