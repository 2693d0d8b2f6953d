"""Benchmark: a burst of parameter requests against the 1 kHz realtime loop.

Paired runs, in one invocation: figure8 with LADRC in realtime mode at 1 kHz for ``--duration``
seconds (five node processes, no recorder), once with a burst and once without, alternating
``--repeat`` times. The burst: ``--burst`` (500) set requests of one parameter of
/joint1/controller (``torque_limit_nm``, to the value it has: a no-op, as in the issue that
measured it), sent as fast as one rclpy client can send them (~0.15 s), ``--burst-at`` seconds
after the controller's parameter services appeared. The lean loop answers them within its
service budget (``delta_ros.lean_spin``: at most ``SERVICE_BUDGET_S`` per look, at most
``SERVICE_SHARE`` of a busy loop's time), so the loop keeps its period.

Printed per run: the deadline-miss rate and command ages from the plant's timing report, the
verdict (exit code), and for a burst run how many of the requests the controller answered and
over how long (counted from its /parameter_events: one per set) and how many responses came
back to the client.

Two estimates of what the burst costs the run's miss rate, each as a mean over the rounds with
its 95 % confidence interval (Student's t):

- whole run: the burst run's miss rate minus its paired quiet run's. Honest but weak: runs
  without any burst differ from each other by several percentage points (the machine's load
  moves between runs), far more than the burst can add;
- within the run: the plant's timing report has the misses per 0.1 s block; the burst's window
  (from its first request to the target's last answer) is compared with as many blocks just
  before and just after it, in the burst run and, at the same blocks, in its quiet run. The
  difference of the two excesses (burst run minus quiet run) is the burst's extra miss rate
  inside its window, free of the run-to-run drift; times the window's share of the run, it is
  the burst's share of the whole run's miss rate.

Last lines: ``param_burst_miss_rate_delta_pp=VALUE`` (whole run) and
``param_burst_effect_pp=VALUE`` (within the run, scaled to the whole run).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import threading
from collections.abc import Sequence
from pathlib import Path

from scipy import stats as scipy_stats

from delta_bringup.graph import run_graph
from delta_bringup.processes import lease_domain_id
from delta_bringup.scenario import load_scenario
from delta_studies.bench.param_burst_node import send_burst


def realtime_run(duration_s: float, burst: int, burst_at_s: float, workdir: Path) -> dict:
    """One 1 kHz realtime run; with ``burst`` > 0 a burst is sent during it."""
    scenario = load_scenario("figure8", mode="realtime", duration_s=duration_s)
    report = workdir / "timing.json"
    with lease_domain_id() as domain:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        burst_result: dict = {}
        sender = None
        if burst:
            sender = threading.Thread(
                target=lambda: burst_result.update(
                    send_burst(domain, burst, 120.0, burst_at_s, duration_s + 30.0)
                ),
                daemon=True,
            )
            sender.start()
        result = run_graph(
            scenario,
            "ladrc",
            workdir,
            record=False,
            env=env,
            say=lambda _line: None,
            plant_overrides={"timing_report": str(report)},
        )
        if sender is not None:
            sender.join(timeout=60.0)
    stats = json.loads(report.read_text()) if report.is_file() else {}
    stats.update(stats.pop("timeline", {}))  # misses per block, the clock start
    stats["returncode"] = result.returncode
    stats["failure"] = result.failure
    stats["logs"] = result.logs  # the failed nodes' log tails
    stats["burst"] = burst_result
    return stats


def line(label: str, stats: dict) -> str:
    miss = stats.get("deadline_miss_rate")
    text = (
        f"{label}: exit={stats['returncode']} deadline_miss_rate="
        + ("n/a" if miss is None else f"{miss:.4f}")
        + f" command_age_p50_us={stats.get('command_age_p50_us') or 0:.0f}"
        + f" command_age_p99_us={stats.get('command_age_p99_us') or 0:.0f}"
    )
    burst = stats.get("burst")
    if burst:
        text += (
            f" burst: sent in {burst.get('sent_in_s', 0):.3f} s;"
            f" {burst.get('target_answered', 0)}/{burst.get('sent', 0)} answered by the target"
            f" in {burst.get('target_answered_in_s', 0):.2f} s;"
            f" {burst.get('answered', 0)} responses received"
            f" ({burst.get('successful', 0)} successful) in {burst.get('answered_in_s', 0):.2f} s"
        )
    if burst and burst.get("error"):
        text += f" burst not sent: {burst['error']}"
    if stats.get("failure"):
        text += f" failure: {stats['failure']}\n{stats.get('logs', '')}"
    return text


PERIOD_S = 1e-3  # the runs' control period (figure8 at 1 kHz)


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % confidence interval (Student's t; NaN for one)."""
    n = len(values)
    mean = statistics.fmean(values)
    if n < 2:
        return mean, math.nan
    return mean, float(scipy_stats.t.ppf(0.975, n - 1)) * statistics.stdev(values) / math.sqrt(n)


def burst_blocks(burst_stats: dict) -> tuple[int, int] | None:
    """The timeline blocks [first, last) the burst run's burst covered: from its first request
    to the target's last answer, on the plant's clock (both CLOCK_MONOTONIC)."""
    burst = burst_stats.get("burst") or {}
    start = burst_stats.get("clock_start_monotonic_s")
    if not burst.get("sent_at_monotonic_s") or start is None:
        return None
    block_s = burst_stats["block_periods"] * PERIOD_S
    first = math.floor((burst["sent_at_monotonic_s"] - start) / block_s)
    last = math.ceil(
        (burst["sent_at_monotonic_s"] + burst["target_answered_in_s"] - start) / block_s
    )
    return first, max(last, first + 1)


def window_rates(run: dict, first: int, last: int) -> tuple[float, float]:
    """Miss rates (fractions of commands) in blocks [first, last) and in as many blocks just
    before and just after them (the run's first and its last, short, block left out)."""
    misses = run["misses_per_block"]
    per_block = 3 * run["block_periods"]
    width = last - first
    around = [
        b
        for b in [*range(first - width, first), *range(last, last + width)]
        if 1 <= b < len(misses) - 1
    ]
    during = [b for b in range(first, last) if 1 <= b < len(misses) - 1]
    if not during or not around:
        return math.nan, math.nan
    return (
        sum(misses[b] for b in during) / (per_block * len(during)),
        sum(misses[b] for b in around) / (per_block * len(around)),
    )


def main() -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/bench_param_burst",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--duration", type=float, default=8.0, help="seconds per run")
    parser.add_argument("--repeat", type=int, default=6, help="paired rounds (6)")
    parser.add_argument("--burst", type=int, default=500, help="set requests per burst")
    parser.add_argument(
        "--burst-at", type=float, default=2.0, help="seconds after the services appear"
    )
    args = parser.parse_args()
    if args.repeat < 1 or args.duration <= 0 or args.burst < 1:
        parser.error("--repeat and --burst must be >= 1 and --duration > 0")
    whole: list[float] = []  # burst - quiet, whole run [pp]
    inside: list[float] = []  # burst run's excess in its window - quiet run's there [pp]
    share: list[float] = []  # inside, scaled by the window's share of the run [pp]
    quiet_rates: list[float] = []
    with tempfile.TemporaryDirectory(prefix="bench_param_burst_") as tmp:
        for round_ in range(args.repeat):
            runs = {}
            for name, burst in (("burst", args.burst), ("quiet", 0)):
                runs[name] = realtime_run(
                    args.duration, burst, args.burst_at, Path(tmp) / f"{name}{round_}"
                )
                print(
                    line(f"1 kHz realtime, {name:>5}, round {round_ + 1}", runs[name]), flush=True
                )
            rates = [runs[n].get("deadline_miss_rate") for n in ("burst", "quiet")]
            if None in rates:
                print(f"round {round_ + 1}: no timing report from a run; left out", flush=True)
                continue
            whole.append((rates[0] - rates[1]) * 100)
            quiet_rates.append(rates[1])
            blocks = burst_blocks(runs["burst"])
            if blocks is None:
                continue
            during_b, around_b = window_rates(runs["burst"], *blocks)
            during_q, around_q = window_rates(runs["quiet"], *blocks)
            if math.isnan(during_b + around_b + during_q + around_q):
                print(f"round {round_ + 1}: the burst's window is not inside both runs", flush=True)
                continue
            excess = ((during_b - around_b) - (during_q - around_q)) * 100
            inside.append(excess)
            fraction = (blocks[1] - blocks[0]) / max(1, len(runs["burst"]["misses_per_block"]))
            share.append(excess * fraction)
            print(
                f"round {round_ + 1}: burst window blocks {blocks[0]}-{blocks[1]}"
                f" ({runs['burst']['block_periods']} periods each);"
                f" misses in it {100 * during_b:.1f} % vs {100 * around_b:.1f} % around it"
                f" (quiet run, same blocks: {100 * during_q:.1f} % vs {100 * around_q:.1f} %);"
                f" extra inside the window {excess:+.2f} pp, on the whole run"
                f" {excess * fraction:+.2f} pp",
                flush=True,
            )
    if not whole:
        print("bench_param_burst: no timing report from some runs", file=sys.stderr)
        return 1
    spread = (max(quiet_rates) - min(quiet_rates)) * 100
    mean, half = mean_ci(whole)
    print(
        f"whole run, burst - quiet, {len(whole)} pairs: mean {mean:+.2f} pp, 95 % CI "
        f"+-{half:.2f} pp (pairs: {', '.join(f'{d:+.1f}' for d in whole)}); runs without the "
        f"burst spread over {spread:.2f} pp"
    )
    effect = math.nan
    if inside:
        mean_in, half_in = mean_ci(inside)
        effect, half_share = mean_ci(share)
        print(
            f"within the run, {len(inside)} pairs: the burst's extra miss rate inside its window "
            f"{mean_in:+.2f} pp (95 % CI +-{half_in:.2f}); its share of the whole run's miss rate "
            f"{effect:+.2f} pp (95 % CI +-{half_share:.2f})"
        )
    print(f"param_burst_miss_rate_delta_pp={mean:.2f}")
    print(f"param_burst_effect_pp={effect:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
