"""The studies' figures (delta_studies): each function draws what a study returned (a
JSON-ready mapping) on a bare Figure and saves it as PNG. No study runs here.

- ``plot_sweep``, ``plot_sweep_lines``: the LADRC bandwidth sweep (delta_studies.sweep);
- ``plot_monte_carlo``: the Monte Carlo robustness study (delta_studies.robustness);
- ``plot_stability``: stability prediction against simulation (delta_studies.stability);
- ``plot_frontier``: the error vs noise-torque frontiers (delta_studies.frontier);
- ``plot_delay``: the delay study (delta_studies.delay_study).

Style: delta_analysis.plotting (log axes labelled 0.5, 1, 2; 110 dpi).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.patches import Rectangle

from delta_analysis.plotting import fmt, null_format, plain_format, plain_ticks, save, subplots


def plot_sweep(sweep: dict[str, Any], path: Path) -> Path:
    """Three heat maps (w_c across, w_o/w_c down): error, torque RMS, noise torque."""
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
    fig, axes = subplots(1, 3, figsize=(16, 5.2), constrained_layout=True)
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
        bar = fig.colorbar(im, ax=ax, shrink=0.85, label=label, format=plain_format())
        bar.ax.yaxis.set_minor_formatter(null_format())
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
                    Rectangle(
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
    return save(fig, path)


def plot_sweep_lines(sweep: dict[str, Any], path: Path) -> Path:
    """Error and noise torque against w_c, one line per ratio (noisy and noise-free error)."""
    rows = sweep["rows"]
    ratios = sorted({r["ratio"] for r in rows})
    fig, axes = subplots(1, 2, figsize=(13, 4.8), constrained_layout=True)
    colors = matplotlib.colormaps["viridis"](np.linspace(0, 0.9, len(ratios)))
    series = (  # axis, value, line style, opacity, what the line is
        (axes[0], "cartesian_rms_mm", "o-", 1.0, "with noise"),
        (axes[0], "cartesian_rms_clean_mm", "s--", 0.6, "noise-free"),
        (axes[1], "noise_torque_rms_nm", "o-", 1.0, "simulated"),
        (axes[1], "noise_torque_linear_nm", "x:", 1.0, "linear prediction"),
    )
    for color, q in zip(colors, ratios):
        sel = sorted((r for r in rows if r["ratio"] == q), key=lambda r: r["w_c_rad_s"])
        wc = [r["w_c_rad_s"] for r in sel]
        for ax, key, style, alpha, what in series:
            label = f"w_o/w_c = {q:g}, {what}"
            ax.plot(wc, [r[key] for r in sel], style, color=color, alpha=alpha, label=label)
    shipped = dict(ms=18, mfc="none", mec="red", mew=2, label="shipped")
    for r in rows:
        if r["shipped"]:
            axes[0].plot(r["w_c_rad_s"], r["cartesian_rms_mm"], "*", **shipped)
            axes[1].plot(r["w_c_rad_s"], r["noise_torque_rms_nm"], "*", **shipped)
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
        plain_ticks(ax, "y")
        ax.set_xticks(wcs, [f"{w:g}" for w in wcs])
        ax.xaxis.set_minor_formatter(null_format())
    return save(fig, path)


def plot_monte_carlo(mc: dict[str, Any], path: Path) -> Path:
    """ECDF of the Cartesian RMS error per controller, and the error against the b0 scale."""
    cfg = mc["config"]
    fig, axes = subplots(1, 2, figsize=(13, 4.8), constrained_layout=True)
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
        plain_ticks(ax)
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
    return save(fig, path)


def plot_stability(st: dict[str, Any], path: Path) -> Path:
    """Per design: the predicted stable band of g = k0/b0, and per case its g intervals (thick:
    per joint 1/M_ii, thin: modal), coloured by what the simulation did."""
    rows = st["rows"]
    designs = list(dict.fromkeys((r["w_c_rad_s"], r["w_o_rad_s"]) for r in rows))
    ncols = 2 if len(designs) > 1 else 1
    nrows = int(math.ceil(len(designs) / ncols))
    per = max(sum(1 for r in rows if (r["w_c_rad_s"], r["w_o_rad_s"]) == d) for d in designs)
    fig, axes = subplots(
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
        plain_ticks(ax, "x")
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
    return save(fig, path)


# --------------------------------------------------------------------------- frontier

FRONTIER_STYLE = {
    "ladrc": ("tab:blue", "o"),
    "pid": ("tab:orange", "s"),
    "pid_plain": ("tab:gray", "^"),
}


_MODEL_DASHES = {"nominal": "-", "payload+100%": "--", "b0-50%": ":"}
"""Line style of each model error's frontiers and ratios (others: "-.")."""


def _frontier_clouds(
    ax: Any,
    results: dict[str, Any],
    family_labels: Mapping[str, str],
    row_labels: Sequence[str],
) -> None:
    """Every tuning, each family's frontier, the shipped tunings and the graph-checked ones."""
    label_of = {id(row): label for row, label in zip(results["rows"], row_labels)}
    shipped = {f: p["tuning"] for f, p in results["shipped"].items()}
    checked = {c["tuning"] for c in results["graph_checks"]}
    for family, front in results["fronts"].items():
        color, marker = FRONTIER_STYLE[family]
        own = [r for r in results["rows"] if r["family"] == family]
        ok = [r for r in own if r["stable"]]
        ax.scatter(
            [r["noise_torque_nm"] for r in ok],
            [r["error_mm"] for r in ok],
            s=14,
            color=color,
            marker=marker,
            alpha=0.3,
            label=f"{family_labels[family]}: {len(ok)} stable of {len(own)} tunings",
        )
        ax.plot(
            [r["noise_torque_nm"] for r in front],
            [r["error_mm"] for r in front],
            "-",
            color=color,
            marker=marker,
            lw=2,
            ms=5,
            label=f"{family_labels[family]} frontier ({len(front)} points)",
        )
        for r in own:
            label = label_of[id(r)]
            if label == shipped.get(family):
                ax.plot(
                    r["noise_torque_nm"],
                    r["error_mm"],
                    "*",
                    ms=19,
                    mfc="none",
                    mec=color,
                    mew=2,
                    label=f"shipped {family} (w_c {r['w_c_rad_s']:g})",
                )
            if label in checked:
                ax.plot(r["noise_torque_nm"], r["error_mm"], "o", ms=11, mfc="none", mec="k")
    if checked:
        ax.plot([], [], "o", ms=11, mfc="none", mec="k", label="re-run through the node graph")
    cfg = results["config"]
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="noise torque T_n: rms(u - u_perfect sensor), reference held [N m]",
        ylabel="Cartesian RMS error, disturbed figure-8 [mm]",
        title=f"every tuning, sensor {cfg['noise_std_rad'] * 1e6:g} urad + "
        f"{cfg['quantization_rad'] * 1e6:.3g} urad steps (seed {cfg['sensor_seed']})",
    )
    ax.legend(fontsize=7.5, loc="lower left")


def _model_error_fronts(
    ax: Any, models: Sequence[tuple[str, Any]], family_labels: Mapping[str, str]
) -> None:
    """The LADRC and feedforward-PID frontiers, nominal and under each model error."""
    for model, block in models:
        for family, front in block["fronts"].items():
            if family == "pid_plain":
                continue
            color, marker = FRONTIER_STYLE[family]
            ax.plot(
                [r["noise_torque_nm"] for r in front],
                [r["error_mm"] for r in front],
                _MODEL_DASHES.get(model, "-."),
                color=color,
                marker=marker,
                ms=4,
                label=f"{family_labels[family]}, {model}",
            )
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="noise torque T_n [N m]",
        ylabel="Cartesian RMS error [mm]",
        title="frontiers under the model errors (frontier tunings re-run)",
    )
    ax.legend(fontsize=7.5, loc="lower left")


def _equal_noise_ratios(
    ax: Any, models: Sequence[tuple[str, Any]], family_labels: Mapping[str, str]
) -> None:
    """LADRC's error over each PID's at equal noise torque, nominal and per model error."""
    for model, block in models:
        for pair, c in block["comparisons"].items():
            n = c["equal_noise"]
            if n["range"] is None:
                continue
            color = "tab:orange" if pair == "ladrc/pid" else "tab:gray"
            ax.plot(
                n["x"],
                n["ratio"],
                _MODEL_DASHES.get(model, "-."),
                color=color,
                lw=2,
                label=f"LADRC / {family_labels[pair.split('/')[1]]}, {model}: median "
                f"{fmt(n['median'], 2)}",
            )
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="noise torque T_n [N m]",
        ylabel="error ratio at equal noise torque [-]",
        title="LADRC / PID error at equal noise torque (log-log interpolation)",
    )
    ax.legend(fontsize=7.5)


def _decade_ticks(axes: Any) -> None:
    """Grid and plain tick labels; one label per decade on an axis spanning more than three."""
    from matplotlib.ticker import LogLocator

    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        plain_ticks(ax)
        for axis, (lo, hi) in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            if hi / lo > 1e3:  # 1-2-5 labels would collide over more than three decades
                axis.set_major_locator(LogLocator(base=10.0, subs=(1.0,)))


def plot_frontier(
    results: dict[str, Any],
    path: Path,
    family_labels: Mapping[str, str],
    row_labels: Sequence[str],
) -> Path:
    """Clouds and frontiers; the frontiers under the model errors; the ratio along them.

    ``results``: what ``delta_studies.frontier.frontier_study`` returns; ``family_labels``: a
    legend label per controller family; ``row_labels``: the tuning label of each of
    ``results["rows"]`` (the names ``shipped`` and ``graph_checks`` use).
    """
    models = [("nominal", results), *results["model_errors"].items()]
    fig, axes = subplots(1, 3, figsize=(19, 6.0), constrained_layout=True)
    _frontier_clouds(axes[0], results, family_labels, row_labels)
    _model_error_fronts(axes[1], models, family_labels)
    _equal_noise_ratios(axes[2], models, family_labels)
    _decade_ticks(axes)
    cfg = results["config"]
    fig.suptitle(
        f"Error vs noise torque on {Path(cfg['scenario_path']).stem}: Pareto frontiers of "
        "LADRC (w_c x w_o/w_c) and matched PID (w_c x derivative filter), offline, seeded",
        fontsize=12,
    )
    return save(fig, path)


# --------------------------------------------------------------------------- delay study


def plot_delay(summary: dict[str, Any], path: Path) -> Path:
    """Error against the command delay (offline model and realtime graph), and the command age
    across the emulated link (``delta_studies.delay_study``'s summary)."""
    fig, (ax, ax_age) = subplots(1, 2, figsize=(11, 4.2))
    colours = {"ladrc": "tab:blue", "pid": "tab:orange"}
    for c in summary["controllers"]:
        model = [m for m in summary["model"] if m["controller"] == c]
        stable = [m for m in model if not m["diverged"]]
        ax.semilogy(
            [m["delay_samples"] for m in stable], [m["cartesian_rms_mm"] for m in stable],
            "-o", color=colours.get(c), ms=3, label=f"{c}: offline model, n-sample delay",
        )  # fmt: skip
        for m in model:
            if m["diverged"]:
                ax.plot(
                    m["delay_samples"], ax.get_ylim()[1] if stable else 1, "x", color=colours.get(c)
                )
        graph = [g for g in summary["graph"] if g["controller"] == c and "cartesian_rms_mm" in g]
        ax.semilogy(
            [g["effective_delay_samples"] for g in graph], [g["cartesian_rms_mm"] for g in graph],
            "s", color=colours.get(c), mfc="none", ms=8, label=f"{c}: realtime graph (at n50)",
        )  # fmt: skip
        if c in summary["margins"]:  # a user's controller has no model, so no margin
            ax.axvline(summary["margins"][c] + 0.5, color=colours.get(c), ls="--", lw=1)
            ax.text(
                summary["margins"][c] + 0.55, ax.get_ylim()[0] * 1.5, f"{c} delay margin",
                rotation=90, color=colours.get(c), fontsize=8,
            )  # fmt: skip
        timed = [
            g for g in summary["graph"] if g["controller"] == c and g.get("command_age_p50_us")
        ]
        ax_age.plot(
            [g["delay_ms"] for g in timed], [g["command_age_p50_us"] / 1e3 for g in timed],
            "-o", color=colours.get(c), label=f"{c}: command age p50",
        )  # fmt: skip
        ax_age.plot(
            [g["delay_ms"] for g in timed], [g["command_age_p99_us"] / 1e3 for g in timed],
            ":", color=colours.get(c), label=f"{c}: p99",
        )  # fmt: skip
    delays = sorted({g["delay_ms"] for g in summary["graph"]})
    ax_age.plot(delays, [2 * d for d in delays], "k--", lw=1, label="round trip 2 d")
    ax.set_xlabel("command delay n [samples of 1 ms]")
    ax.set_ylabel("Cartesian RMS error, t >= 1 s [mm]")
    ax.set_title("figure-8: error vs delay (x: diverged)")
    ax.legend(fontsize=7)
    ax_age.set_xlabel("one-way link delay d [ms]")
    ax_age.set_ylabel("command age [ms]")
    ax_age.set_title("realtime across the link")
    ax_age.legend(fontsize=7)
    fig.tight_layout()
    return save(fig, path)
