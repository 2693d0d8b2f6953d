"""The evaluation bench's figures (scripts/evaluate): each function draws what the scorecard
holds (JSON-ready mappings and a few time series) on a bare Figure and saves it as PNG.

- ``plot_errors``: Cartesian RMS and maximum error per test, the controllers side by side
  (grouped bars), with each test's tracking bound; a failed run marked with its verdict;
- ``plot_worst``: the joint errors over time of one test, one panel per joint;
- ``plot_torque``: peak and RMS torque per test against the torque limit;
- ``plot_frontier_placement``: the offline error vs noise-torque frontiers of LADRC and PID
  with each controller's point measured through the node graph.

Style: delta_analysis.plotting (log axes labelled 0.5, 1, 2; 110 dpi).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from delta_analysis.plotting import fmt, plain_ticks, save, subplots

OURS_STYLE = {"ladrc": ("tab:blue", "o", "LADRC"), "pid": ("tab:orange", "s", "PID")}
USER_STYLE = ("tab:green", "D")

LOG_FLOOR = 1e-3
"""Lowest value a log axis of these figures shows [the axis unit: mm]."""


def style(label: str) -> tuple[str, str, str]:
    """(colour, marker, legend name) of a controller label: ours in the studies' colours, any
    other in green."""
    if label in OURS_STYLE:
        return OURS_STYLE[label]
    return (*USER_STYLE, label)


def _value(entry: Mapping[str, Any] | None, key: str) -> float:
    metrics = (entry or {}).get("metrics") or {}
    value = metrics.get(key)
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        return math.nan
    return float(value)


def _bars(
    ax: Any,
    tests: Sequence[str],
    labels: Sequence[str],
    results: Mapping[str, Mapping[str, Any]],
    key: str,
    log: bool,
) -> np.ndarray:
    """Grouped bars of ``key`` per test; a missing value (failed run) marked with its verdict.
    Returns the x centres of the groups."""
    x = np.arange(len(tests), dtype=float)
    width = 0.8 / max(1, len(labels))
    values = [_value(results[t].get(label), key) for t in tests for label in labels]
    finite = [v for v in values if math.isfinite(v) and v > 0]
    # a log axis starts at LOG_FLOOR at the lowest: an error of 1e-10 mm (a held pose with a
    # perfect sensor) would stretch it over 11 decades, too many for any tick to be drawn
    floor = max(min(finite) / 3.0 if finite else 0.1, LOG_FLOOR) if log else 0.0
    for j, label in enumerate(labels):
        color, _, name = style(label)
        offset = (j - (len(labels) - 1) / 2) * width
        heights = [_value(results[t].get(label), key) for t in tests]
        drawn = [h if math.isfinite(h) else np.nan for h in heights]
        ax.bar(x + offset, drawn, width, color=color, label=name, alpha=0.85)
        for i, (t, h) in enumerate(zip(tests, heights)):
            if math.isfinite(h):
                continue
            verdict = (results[t].get(label) or {}).get("verdict", "not run")
            ax.text(  # x in data, y in axes coordinates: at the foot whatever the scale
                x[i] + offset,
                0.02,
                verdict,
                transform=ax.get_xaxis_transform(),
                rotation=90,
                ha="center",
                va="bottom",
                fontsize=7,
                color=color,
            )
    ax.set_xticks(x)
    ax.set_xticklabels(tests, rotation=30, ha="right", fontsize=8)
    if log:
        ax.set_yscale("log")
        if finite:
            ax.set_ylim(floor, max(finite) * 3.0)
    return x


def plot_errors(
    tests: Sequence[str],
    labels: Sequence[str],
    results: Mapping[str, Mapping[str, Any]],
    bounds: Mapping[str, tuple[float, float]],
    path: Path,
    title: str,
) -> Path:
    """Cartesian RMS (top) and maximum (bottom) error per test, the controllers side by side.

    ``results[test][label]``: an outcome (``verdict``, ``metrics``); ``bounds[test]``: its
    (RMS, max) tracking bound [mm], drawn as a black tick over the group.
    """
    fig, axes = subplots(2, 1, figsize=(12, 8), constrained_layout=True)
    for ax, key, index, what in (
        (axes[0], "cartesian_rms_mm", 0, "Cartesian RMS error [mm] (under 0.001: not drawn)"),
        (axes[1], "cartesian_max_mm", 1, "Cartesian max error [mm] (under 0.001: not drawn)"),
    ):
        x = _bars(ax, tests, labels, results, key, log=True)
        for i, t in enumerate(tests):
            bound = bounds[t][index]
            ax.plot([x[i] - 0.45, x[i] + 0.45], [bound, bound], color="k", lw=1.5)
        ax.plot([], [], color="k", lw=1.5, label="bound (the task's tolerance)")
        low, high = ax.get_ylim()
        top = max(bounds[t][index] for t in tests) * 1.6
        ax.set_ylim(low, max(high, top))
        ax.set_ylabel(what)
        ax.grid(True, axis="y", which="both", alpha=0.3)
        plain_ticks(ax, "y")
        ax.legend(fontsize=8, ncol=len(labels) + 1, loc="upper left")
    axes[0].set_title(title)
    return save(fig, path)


def plot_worst(
    test: str,
    series: Mapping[str, Mapping[str, np.ndarray] | None],
    path: Path,
    window_s: float | None = None,
    every: int = 5,
) -> Path:
    """The joint errors q_ref - q [mrad] of ``test`` over time, a panel per joint, one line per
    controller (``series[label]``: ``t``, ``q``, ``q_ref``; every ``every``-th sample)."""
    fig, axes = subplots(3, 1, figsize=(11, 8), sharex=True, constrained_layout=True)
    drawn = 0
    for label, s in series.items():
        if s is None or len(s["t"]) < 2:
            continue
        color, _, name = style(label)
        t = np.asarray(s["t"])[::every]
        e = (np.asarray(s["q_ref"]) - np.asarray(s["q"]))[::every] * 1e3
        ended = f" (ended at {t[-1]:.2f} s)" if not s.get("completed", True) else ""
        for j, ax in enumerate(axes):
            ax.plot(t, e[:, j], color=color, lw=1.0, label=f"{name}{ended}" if j == 0 else None)
        drawn += 1
    for j, ax in enumerate(axes):
        ax.set_ylabel(f"joint {j + 1} error [mrad]")
        ax.grid(True, alpha=0.3)
        if window_s is not None:
            ax.axvline(window_s, color="k", lw=0.8, ls=":")
    if window_s is not None:
        axes[0].plot([], [], color="k", lw=0.8, ls=":", label="metrics window starts")
    if drawn == 0:
        axes[1].text(0.5, 0.5, "no recorded series", transform=axes[1].transAxes, ha="center")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(f"joint errors over time: {test}")
    return save(fig, path)


def plot_torque(
    tests: Sequence[str],
    labels: Sequence[str],
    results: Mapping[str, Mapping[str, Any]],
    limit_nm: float,
    path: Path,
    title: str,
) -> Path:
    """Peak |u| (top) and RMS u (bottom) per test against the torque limit, the controllers
    side by side; the time at the limit in the legend of each controller."""
    fig, axes = subplots(2, 1, figsize=(12, 7.5), constrained_layout=True)
    for ax, key, what in (
        (axes[0], "torque_peak_nm", "peak |commanded torque| [N m]"),
        (axes[1], "torque_rms_nm", "RMS commanded torque [N m]"),
    ):
        _bars(ax, tests, labels, results, key, log=False)
        ax.axhline(limit_nm, color="tab:red", lw=1.5, label=f"torque limit {limit_nm:g} N m")
        ax.set_ylim(0, limit_nm * 1.15)
        ax.set_ylabel(what)
        ax.grid(True, axis="y", alpha=0.3)
    sat = {
        label: sum(
            _value(results[t].get(label), "saturation_time_s")
            for t in tests
            if math.isfinite(_value(results[t].get(label), "saturation_time_s"))
        )
        for label in labels
    }
    handles, names = axes[0].get_legend_handles_labels()
    names = [
        next(
            (f"{n}: {fmt(sat[lab])} s at the limit in all" for lab in labels if style(lab)[2] == n),
            n,
        )
        for n in names
    ]
    axes[0].legend(handles, names, fontsize=8, ncol=2, loc="upper left")
    axes[0].set_title(title)
    return save(fig, path)


def plot_frontier_placement(
    frontier: Mapping[str, Any],
    points: Mapping[str, Mapping[str, float] | None],
    path: Path,
) -> Path:
    """The offline clouds and frontiers of LADRC and PID (``frontier["rows"]``,
    ``frontier["fronts"]``, in noise torque against measured-angle Cartesian RMS) and each
    controller's point through the node graph (``points[label]``)."""
    fig, ax = subplots(1, 1, figsize=(9.5, 6.5), constrained_layout=True)
    shipped = frontier.get("shipped", {})
    for family, front in frontier.get("fronts", {}).items():
        color, marker, name = style(family)
        own = [r for r in frontier["rows"] if r["family"] == family and r["stable"]]
        ax.scatter(
            [r["noise_torque_nm"] for r in own],
            [r["error_measured_mm"] for r in own],
            s=14,
            color=color,
            marker=marker,
            alpha=0.3,
            label=f"{name} tunings offline ({len(own)} stable)",
        )
        ax.plot(
            [r["noise_torque_nm"] for r in front],
            [r["error_measured_mm"] for r in front],
            "-",
            color=color,
            lw=2,
            label=f"{name} frontier",
        )
        for r in own:
            tuning = f"{r['family']} w_c {r['w_c_rad_s']:g}"
            if shipped.get(family, "").startswith(tuning + " ") and math.isclose(
                r["ratio"], float(shipped[family].rsplit(" ", 1)[-1])
            ):
                ax.plot(
                    r["noise_torque_nm"],
                    r["error_measured_mm"],
                    "*",
                    ms=16,
                    mfc="none",
                    mec=color,
                    mew=1.5,
                    label=f"{name} shipped, offline",
                )
    for label, point in points.items():
        if not point:
            continue
        color, marker, name = style(label)
        ax.plot(
            point["noise_torque_nm"],
            point["error_measured_mm"],
            marker,
            ms=11,
            color=color,
            mec="k",
            label=f"{name} through the node graph",
        )
    missing = [style(label)[2] for label, point in points.items() if not point]
    if missing:
        ax.text(
            0.98,
            0.02,
            "no point (a noise or hold test failed): " + ", ".join(missing),
            transform=ax.transAxes,
            ha="right",
            va="bottom",
            fontsize=8,
        )
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="noise torque: rms(u - u with a perfect sensor), pose held [N m]",
        ylabel="Cartesian RMS error of the measured angles, disturbed figure-8 [mm]",
        title="error vs noise torque: where each controller sits",
    )
    ax.grid(True, which="both", alpha=0.3)
    plain_ticks(ax)
    ax.legend(fontsize=8, loc="best")
    return save(fig, path)
