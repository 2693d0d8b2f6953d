"""scripts/studies: the offline studies beyond the paper, on the offline closed loop.

Three studies, each its own module (cases, run, report): the bandwidth sweep
(``delta_studies.sweep``), Monte Carlo robustness (``delta_studies.robustness``) and the
stability prediction against simulation (``delta_studies.stability``), all made of the cases of
``delta_studies.cases``; ``scripts/studies frontier`` (``delta_studies.frontier``) and
``scripts/studies delay`` (``delta_studies.delay_study``) have their own options. The figures are
drawn by ``delta_analysis.study_figures`` from the studies' results.

Where the simulations run: ``scripts/studies`` hands the cases to the Dask engine
(``delta_studies.engine.map_batches``: many cases per task, a local cluster of one worker per
core by default, ``--scheduler ADDRESS`` for an existing cluster) or, with ``--serial``, runs
them in this process; every case is deterministic on its own, so the numbers are the same either
way. Each study prints its throughput: simulated seconds per wall second per core.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from delta_analysis.study_figures import (
    plot_monte_carlo,
    plot_stability,
    plot_sweep,
    plot_sweep_lines,
)
from delta_bringup.compose import (
    node_parameters,
)
from delta_bringup.errors import USER_ERRORS
from delta_bringup.scenario import load_scenario
from delta_studies.cases import DEFAULT_SCENARIO, load_summary, number
from delta_studies.engine import BatchMap, add_cluster_arguments, make_client
from delta_studies.robustness import MonteCarloConfig, monte_carlo, monte_carlo_table
from delta_studies.stability import StabilityConfig, stability_study, stability_table
from delta_studies.sweep import SweepConfig, bandwidth_sweep, sweep_table

STUDIES = ("sweep", "montecarlo", "stability")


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
    (out_dir / "summary.json").write_text(json.dumps(number(results), indent=1) + "\n")
    paths["summary_json"] = str(out_dir / "summary.json")
    return paths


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
    if args_in[:1] == ["frontier"]:  # its own options: delta_studies.frontier
        from delta_studies.frontier import main as frontier_main

        return frontier_main(args_in[1:])
    if args_in[:1] == ["delay"]:  # its own options: delta_studies.delay_study (needs root)
        from delta_studies.delay_study import main as delay_main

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
