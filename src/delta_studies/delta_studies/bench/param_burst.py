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
back to the client. Last lines: the paired differences and the spread of the runs without the
burst (what a difference must exceed to mean anything), the median miss rates with and without
the burst and their difference in percentage points, ``param_burst_miss_rate_delta_pp=VALUE``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import threading
from pathlib import Path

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
    stats["returncode"] = result.returncode
    stats["failure"] = result.failure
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
        text += f" failure: {stats['failure']}"
    return text


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--duration", type=float, default=8.0, help="seconds per run")
    parser.add_argument("--repeat", type=int, default=2, help="paired rounds")
    parser.add_argument("--burst", type=int, default=500, help="set requests per burst")
    parser.add_argument(
        "--burst-at", type=float, default=2.0, help="seconds after the services appear"
    )
    args = parser.parse_args()
    if args.repeat < 1 or args.duration <= 0 or args.burst < 1:
        parser.error("--repeat and --burst must be >= 1 and --duration > 0")
    rates: dict[str, list[float]] = {"burst": [], "quiet": []}
    with tempfile.TemporaryDirectory(prefix="bench_param_burst_") as tmp:
        for round_ in range(args.repeat):
            for name, burst in (("burst", args.burst), ("quiet", 0)):
                stats = realtime_run(
                    args.duration, burst, args.burst_at, Path(tmp) / f"{name}{round_}"
                )
                print(line(f"1 kHz realtime, {name:>5}, round {round_ + 1}", stats), flush=True)
                if stats.get("deadline_miss_rate") is not None:
                    rates[name].append(stats["deadline_miss_rate"])
    if not rates["burst"] or not rates["quiet"]:
        print("bench_param_burst: no timing report from some runs", file=sys.stderr)
        return 1
    burst, quiet = statistics.median(rates["burst"]), statistics.median(rates["quiet"])
    pairs = [(b - q) * 100 for b, q in zip(rates["burst"], rates["quiet"])]
    spread = (max(rates["quiet"]) - min(rates["quiet"])) * 100
    print(
        "paired differences [pp]: "
        + ", ".join(f"{d:+.2f}" for d in pairs)
        + f"; runs without the burst spread over {spread:.2f} pp"
    )
    print(f"median deadline_miss_rate: with burst {burst:.4f}, without {quiet:.4f}")
    print(f"param_burst_miss_rate_delta_pp={(burst - quiet) * 100:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
