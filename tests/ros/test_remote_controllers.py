"""The controllers on a second (emulated) host: the node graph across a delayed link.

Real processes over real DDS: the plant, the trajectory node and the recorder in one network
namespace, the three controllers in another, the project's delay line in a third between them
(delta_bringup.netns). Shown here:

- lockstep across a 1 ms link (2 ms round trip) equals the offline closed loop to 1e-9 rad,
  every state and every command recorded once;
- DDS really crossed the link: the delay line forwarded at least one RTPS datagram per state
  sent to each controller and per command sent back, and the host-side veths counted them;
- realtime across a 1.5 ms link: every frame held at least the delay each way (the delay
  line's own statistics), and the median command older than the round trip;
- no RTPS packet of this test's domain appears on any interface of the root namespace
  (tcpdump on each of them; a datagram sent on purpose to 127.0.0.1 shows that the capture
  sees what it is looking for);
- the namespaces are gone afterwards, whatever happened.

Needs root; skips with the reason printed when network namespaces are not permitted.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from delta_bag.reader import read_bag
from delta_bringup.compose import run_offline
from delta_bringup.graph import run_graph
from delta_bringup.netns import NetworkConfig, NetworkUnavailable, check_permitted, namespaces
from delta_bringup.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "config" / "scenarios"
pytestmark = pytest.mark.ros


def rtps_port_range(domain: int) -> tuple[int, int]:
    """UDP ports of a ROS_DOMAIN_ID (RTPS 9.6.1.1: PB + DG d, up to the next domain)."""
    base = 7400 + 250 * domain
    return base, base + 249


class RootCapture:
    """tcpdump on every interface of the root namespace that is up, for RTPS datagrams (any RTPS
    on a real interface; on lo, those of our domain's ports: other tests run localhost DDS
    there)."""

    def __init__(self, domain: int, directory: Path) -> None:
        self.domain = domain
        self.directory = directory
        self.captures: dict[str, tuple[subprocess.Popen, Path]] = {}

    def __enter__(self) -> RootCapture:
        low, high = rtps_port_range(self.domain)
        rtps = "udp[8:4] = 0x52545053"
        for interface in sorted(os.listdir("/sys/class/net")):
            flags = int(Path(f"/sys/class/net/{interface}/flags").read_text(), 16)
            if not flags & 0x1:  # IFF_UP: an interface that is down carries nothing
                continue
            expression = rtps if interface != "lo" else f"{rtps} and udp portrange {low}-{high}"
            path = self.directory / f"{interface}.pcap"
            process = subprocess.Popen(
                ["tcpdump", "-i", interface, "-n", "-U", "-w", str(path), expression],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
            self.captures[interface] = (process, path)
        for interface, (process, _) in self.captures.items():
            line = process.stderr.readline()  # "listening on IF ..." once it captures
            assert "listening on" in line, f"tcpdump on {interface}: {line}"
        return self

    def __exit__(self, *exc_info: object) -> None:
        for process, _ in self.captures.values():
            if process.poll() is None:
                os.kill(process.pid, signal.SIGINT)
        for process, _ in self.captures.values():
            try:
                process.wait(10.0)
            except subprocess.TimeoutExpired:
                os.kill(process.pid, signal.SIGKILL)
                process.wait(5.0)

    def counts(self) -> dict[str, int]:
        out = {}
        for interface, (_, path) in self.captures.items():
            read = subprocess.run(
                ["tcpdump", "-n", "-r", str(path)], capture_output=True, text=True
            )
            out[interface] = len([line for line in read.stdout.splitlines() if line.strip()])
        return out


@pytest.fixture
def permitted():
    try:
        check_permitted()
    except NetworkUnavailable as error:
        print(f"skipping: {error}")
        pytest.skip(f"network namespaces not permitted: {error}")
    if shutil.which("tcpdump") is None:
        pytest.skip("tcpdump is not installed")
    yield
    mine = [n for n in namespaces() if n.startswith(f"delta-{os.getpid()}-")]
    assert mine == [], f"namespaces left behind: {mine}"


def test_graph_across_an_emulated_link(permitted, ros_env, tmp_path):
    domain = int(ros_env["ROS_DOMAIN_ID"])
    with RootCapture(domain, tmp_path) as capture:
        # positive control: one RTPS-looking datagram of our domain on the root lo
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.sendto(b"RTPS" + bytes(16), ("127.0.0.1", rtps_port_range(domain)[0] + 1))

        # lockstep across a 1 ms link: equal to the offline loop
        scenario = load_scenario(SCENARIOS / "figure8_remote.yaml", duration_s=2.0)
        assert scenario.network.delay_ms == 1.0
        lines: list[str] = []
        result = run_graph(
            scenario,
            "ladrc",
            tmp_path / "lockstep",
            record=True,
            env=ros_env,
            plant_overrides={"resend_after_s": 10.0},
            say=lines.append,
        )
        assert result.returncode == 0, f"{result.failure}\n{result.logs}"
        bag = read_bag(result.bag_dir)
        steps = scenario.steps + 1
        states = bag["/joint_states"]
        np.testing.assert_array_equal(
            np.asarray(states.fields["stamp_ns"]), np.arange(steps) * 1_000_000
        )
        offline = run_offline(scenario, "ladrc")
        bag_q = np.asarray(states.fields["position"])
        error = float(np.max(np.abs(bag_q - offline.measured)))
        assert error <= 1e-9, f"graph across the link vs offline: {error:.3g} rad"
        assert np.ptp(bag_q[:, 0]) > 0.1, "the robot moved"
        for joint in (1, 2, 3):
            effort = bag[f"/joint{joint}/effort_command"]
            np.testing.assert_array_equal(
                np.asarray(effort.fields["stamp_ns"]), np.arange(steps) * 1_000_000
            )
        # DDS crossed the link: each state to three controllers, each command to the plant and
        # the recorder, every one an RTPS datagram through the delay line (shared memory would
        # have carried them without it)
        network = result.network
        assert network is not None and network["delay_line"] is not None, network
        to_remote, to_local = network["delay_line"]["directions"]
        assert to_remote["rtps_received"] >= 3 * steps, network
        assert to_local["rtps_received"] >= 2 * 3 * steps, network
        assert to_remote["dropped"] == to_local["dropped"] == 0
        assert network["veth"]["remote"]["tx_packets"] >= to_local["rtps_received"]
        assert network["veth"]["local"]["tx_packets"] >= to_remote["rtps_received"]
        plant_log = (tmp_path / "lockstep" / "logs" / "plant.log").read_text()
        finished = [line for line in plant_log.splitlines() if "finished:" in line]
        assert (
            finished
            and "link: joint1_controller, joint2_controller, joint3_controller" in (finished[-1])
        )
        assert "1 ms delay" in finished[-1]

        # realtime across a 1.5 ms link (3 ms round trip).
        # (2 ms each way, with the ~2 samples the loop has without a link, is past LADRC's delay
        # margin of 6 samples: that run diverges, scripts/studies delay.)
        delay_ms = 1.5
        realtime = dataclasses.replace(
            load_scenario(SCENARIOS / "figure8_remote_realtime.yaml", duration_s=2.0),
            network=NetworkConfig(delay_ms=delay_ms),
        )
        report = tmp_path / "timing.json"
        result = run_graph(
            realtime,
            "ladrc",
            tmp_path / "realtime",
            record=False,
            env=ros_env,
            plant_overrides={"timing_report": str(report)},
            say=lambda _: None,
        )
        assert result.returncode == 0, f"{result.failure}\n{result.logs}"
        timing = json.loads(report.read_text())
        # every period's command is counted, but periods 0 and 1 (they apply the answers to
        # state 0, the start's handshake, which arrived before the clock started)
        assert timing["commands"] == 3 * (realtime.steps - 2)
        # Every frame, each way, was held at least the delay (the delay line's own clock)...
        for direction in result.network["delay_line"]["directions"]:
            assert direction["forwarded"] > 0 and direction["dropped"] == 0, direction
            assert direction["hold_min_us"] >= delay_ms * 1e3, direction
        # ...so every command is at least a round trip old: the plant's command age runs from
        # the moment it hands the state a command answers to DDS (delta_protocol.timing).
        assert timing["command_age_min_us"] >= 2 * delay_ms * 1e3, timing
        assert timing["command_age_p50_us"] >= 2 * delay_ms * 1e3, timing
        time.sleep(0.5)  # let the last captured packets reach their files
    counts = capture.counts()
    assert counts.pop("lo") == 1, "the capture on lo saw the control datagram, and nothing else"
    assert all(count == 0 for count in counts.values()), f"RTPS on a real interface: {counts}"
