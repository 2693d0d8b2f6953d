"""Paired benchmark of what seeing the robot costs the lockstep loop: real-time factor and CPU
time of all node processes per step, in one invocation (the variants alternate, so they see the
same machine load), for

- ``notf``: the plant's /tf off (``tf_rate_hz`` 0, as the other benchmarks run);
- ``tf``: the defaults (/robot_description and /tf_static at start, /tf at 50 Hz of simulated
  time);
- ``live``: the defaults and the live view (``--live``: delta_description's Foxglove WebSocket
  server, no client connected: what the graph pays for having it up);
- ``live+client`` (with ``--client``): the same with a WebSocket client subscribed to every
  channel, so that the server encodes and sends.

No recorder in any variant. Figures from bench.graph's measurement (``run_variant``'s method):
the plant's own real-time factor line, CPU of every descendant process from the graph's
connection to the end of the run. The last lines are ``live_rtf_ratio=`` and
``live_cpu_ratio=`` (live / notf, medians of the paired ratios).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

from delta_bringup.graph import run_graph
from delta_bringup.scenario import load_scenario
from delta_studies.bench.graph import FINISHED, children_cpu_s, running_descendants_cpu_s

VARIANTS = ("notf", "tf", "live", "live+client")


def _client(port: int, stop: threading.Event, received: list[int]) -> None:
    """Subscribe to every advertised channel of the live view and count the messages."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    while not stop.is_set():
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            break
        except OSError:
            time.sleep(0.2)
    with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
        subscribed = set()
        while not stop.is_set():
            try:
                frame = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            except ConnectionClosed:  # the run ended: the live view stopped
                return
            if isinstance(frame, str):
                message = json.loads(frame)
                if message.get("op") == "advertise":
                    new = [c["id"] for c in message["channels"] if c["id"] not in subscribed]
                    subscribed.update(new)
                    ws.send(
                        json.dumps(
                            {
                                "op": "subscribe",
                                "subscriptions": [{"id": i, "channelId": i} for i in new],
                            }
                        )
                    )
            else:
                received[0] += 1


def run_one(scenario, name: str, workdir: Path) -> tuple[float, float, int]:
    """(real-time factor, CPU of all node processes per step [us], messages a client got)."""
    live = name.startswith("live")
    cpu_before = children_cpu_s()
    at_start: list[float] = []

    def say(line: str) -> None:
        if "graph connected" in line and not at_start:
            at_start.append(running_descendants_cpu_s())

    stop = threading.Event()
    received = [0]
    client = (
        threading.Thread(target=_client, args=(8765, stop, received), daemon=True)
        if name == "live+client"
        else None
    )
    if client:
        client.start()
    try:
        result = run_graph(
            scenario,
            "ladrc",
            workdir,
            record=False,
            env=dict(os.environ),
            say=say,
            plant_overrides={} if name != "notf" else {"tf_rate_hz": 0.0},
            live=live,
        )
    finally:
        stop.set()
        if client:
            client.join(timeout=5)
    used = children_cpu_s() - cpu_before - (at_start[0] if at_start else 0.0)
    if result.returncode != 0:
        raise SystemExit(f"bench_live: the {name} run failed: {result.failure}")
    match = FINISHED.search((workdir / "logs" / "plant.log").read_text())
    if not match:
        raise SystemExit(f"bench_live: no timing line in the plant log of the {name} run")
    return float(match.group(1)), used / scenario.steps * 1e6, received[0]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/bench_live",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    parser.add_argument("--repeat", type=int, default=1, help="rounds of paired runs")
    parser.add_argument("--client", action="store_true", help="add the live+client variant")
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.duration <= 0:
        parser.error("--repeat must be >= 1 and --duration > 0")
    variants = [v for v in VARIANTS if args.client or v != "live+client"]
    scenario = load_scenario("figure8", duration_s=args.duration)
    rtf: dict[str, list[float]] = {v: [] for v in variants}
    cpu: dict[str, list[float]] = {v: [] for v in variants}
    with tempfile.TemporaryDirectory(prefix="bench_live_") as tmp:
        for round_ in range(args.repeat):
            for name in variants:
                factor, cpu_us, got = run_one(scenario, name, Path(tmp) / f"{name}-{round_}")
                rtf[name].append(factor)
                cpu[name].append(cpu_us)
                print(
                    f"{name:>12}: real-time factor {factor:.2f}; CPU of all processes "
                    f"{cpu_us:.0f} us per step"
                    + (f"; the client received {got} messages" if name == "live+client" else ""),
                    flush=True,
                )
    print(f"medians of {args.repeat} round(s); ratios paired (same round) to notf:")
    for name in variants:
        r = statistics.median(a / b for a, b in zip(rtf[name], rtf["notf"]))
        c = statistics.median(a / b for a, b in zip(cpu[name], cpu["notf"]))
        print(
            f"{name:>12}: real-time factor {statistics.median(rtf[name]):.2f} (x{r:.2f}), "
            f"CPU {statistics.median(cpu[name]):.0f} us per step (x{c:.2f})"
        )
    print(
        f"live_rtf_ratio={statistics.median(a / b for a, b in zip(rtf['live'], rtf['notf'])):.3f}"
    )
    print(
        f"live_cpu_ratio={statistics.median(a / b for a, b in zip(cpu['live'], cpu['notf'])):.3f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
