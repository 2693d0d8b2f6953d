"""DDS stays on this machine: no RTPS packet from the graph on any non-loopback interface.

A tcpdump capture on every non-loopback interface that is up watches for RTPS traffic (the UDP
payload starts with the magic b'RTPS') and for the DDS multicast group 239.255.0.1 while the full
bring-up runs. So that the test can fail, the test first sends one RTPS-looking datagram of its
own out of such an interface and requires the capture to see it. Skipped, saying why, only where
no capture is possible (no tcpdump, no permission, no non-loopback interface). Once for one
graph, once for two graphs running at once on the Dask engine.
"""

from __future__ import annotations

import contextlib
import shutil
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from delta_bringup.graph import run_graph
from delta_bringup.scenario import load_scenario
from delta_studies.engine import RunTask, make_client, run_tasks

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.ros
RTPS_FILTER = "udp and (dst net 239.255.0.0/16 or udp[8:4] = 0x52545053)"


def external_interfaces() -> list[str]:
    names = []
    for path in Path("/sys/class/net").iterdir():
        if path.name == "lo":
            continue
        if (path / "operstate").read_text().strip() in ("up", "unknown") and (
            path / "address"
        ).exists():
            names.append(path.name)
    return sorted(names)


@contextlib.contextmanager
def no_dds_off_the_machine(tmp_path: Path) -> Iterator[None]:
    """Capture on every non-loopback interface around the block; fail if any RTPS packet other
    than the canary sent here was seen (skip where no capture is possible)."""
    if shutil.which("tcpdump") is None:
        pytest.skip("tcpdump is not installed (.ci/run installs it from Debian's packages)")
    interfaces = external_interfaces()
    if not interfaces:
        pytest.skip("no non-loopback interface is up: nothing could leave the machine")
    captures = []
    for name in interfaces:
        pcap = tmp_path / f"{name}.pcap"
        process = subprocess.Popen(
            ["tcpdump", "-i", name, "-nn", "-U", "-w", str(pcap), RTPS_FILTER],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        captures.append((name, pcap, process))
    try:
        time.sleep(1.5)
        for name, _, process in captures:
            if process.poll() is not None:
                pytest.skip(
                    f"tcpdump cannot capture on {name}: {process.stderr.read().decode()[:200]}"
                )
        # A canary the capture must see: one RTPS-looking datagram to the DDS multicast group.
        canary = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        canary.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
        try:
            canary.sendto(b"RTPS\x02\x03canary-from-test", ("239.255.0.1", 7400))
        except OSError as error:
            pytest.skip(f"no multicast route off this machine ({error}): nothing could leave it")
        finally:
            canary.close()
        yield
        time.sleep(1.0)
    finally:
        for _, _, process in captures:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
                process.wait(timeout=10)
    packets = {}
    for name, pcap, _ in captures:
        listing = subprocess.run(
            ["tcpdump", "-nn", "-r", str(pcap)], capture_output=True, text=True
        ).stdout.splitlines()
        packets[name] = listing
    seen = [line for lines in packets.values() for line in lines]
    canaries = [line for line in seen if "239.255.0.1.7400" in line and "length 22" in line]
    assert canaries, f"the capture did not see the test's own canary packet: {packets}"
    leaked = [line for line in seen if line not in canaries]
    assert not leaked, f"DDS packets on non-loopback interfaces: {leaked[:5]}"


def test_no_dds_packet_leaves_the_machine(ros_env, tmp_path):
    with no_dds_off_the_machine(tmp_path):
        scenario = load_scenario(REPO / "config" / "scenarios" / "figure8.yaml", duration_s=1.0)
        result = run_graph(
            scenario, "ladrc", tmp_path / "run", record=False, env=ros_env, say=lambda _: None
        )
        assert result.returncode == 0, f"{result.failure}\n{result.logs}"


def test_no_dds_packet_leaves_the_machine_from_graphs_running_at_once(tmp_path):
    """Two engine runs at once, on a local cluster of two workers: each graph on its own leased
    ROS_DOMAIN_ID, recorded, and still nothing of DDS on a non-loopback interface."""
    scenario = load_scenario(REPO / "config" / "scenarios" / "figure8.yaml", duration_s=1.0)
    tasks = [
        RunTask(key=(c,), scenario=scenario, controller=c, run_dir=str(tmp_path / c))
        for c in ("pid", "ladrc")
    ]
    with no_dds_off_the_machine(tmp_path), make_client(workers=2, say=lambda _: None) as client:
        client.wait_for_workers(2, timeout=60)
        results = run_tasks(client, tasks, on_result=lambda _: None, say=lambda _: None)
    assert all(r.ok for r in results), [(r.failure, r.logs) for r in results]
    assert len({r.domain_id for r in results}) == 2, "each graph on a domain of its own"
    assert len({r.worker for r in results}) == 2, "the two graphs ran on two workers at once"
