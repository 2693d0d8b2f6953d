"""Two emulated hosts on one machine: Linux network namespaces joined by a delayed link.

Topology of one run (every name carries the bring-up's pid and a counter, so parallel runs and
tests never collide, and a run killed outright can be swept later, ``sweep_stale``)::

    delta-PID-N-local              delta-PID-N-link                  delta-PID-N-remote
    plant, trajectory, recorder    (no address, no route)            the controllers
    lo, veth A0 10.77.0.1/24 <---> veth A1 ==delay line== veth B1 <---> veth B0 10.77.0.2/24, lo

The delay line (``delta_bringup.delay_line``: raw packet sockets on A1 and B1) holds every frame
for its drawn delay, in each direction: the one-way delay is ``delay_ms``, a round trip twice
that. Where the kernel has sch_netem, ``tc netem`` on A1 and B1 would do the same job; it is
probed once per link and used if present (this machine's kernel has none, so the delay line is
what runs here; the netem path is not exercised by the tests).

No namespace has a route off the machine: the two host namespaces hold only ``lo`` and their
end of a veth pair whose other end is in the link namespace, which has no address at all; no
interface of the root namespace is involved. Every node process runs with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (the project's rule) and ``ROS_STATIC_PEERS`` = the
other host's address, the documented way to let discovery reach a named peer and nothing else.
Shared memory could bypass the link (/dev/shm is common to the namespaces). With LOCALHOST,
rmw_fastrtps (Jazzy) replaces Fast DDS's built-in transports by its own pair, shared memory and
UDPv4, so neither ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` nor an XML profile can take shared memory
out (tried: both are overridden); what shows that DDS crosses the link instead is the count:
the delay line counts the RTPS datagrams it forwards, and a lockstep run needs at least one per
effort command and per state sent to a controller (tests/ros/test_remote_controllers.py). The
frames that cross are read and re-sent raw, so the delay line clears their UDP checksums (a
veth leaves them to offload; see ``delta_bringup.delay_line``).

Needs root (CAP_SYS_ADMIN for namespaces, CAP_NET_RAW for the delay line) and ``ip``; without
them ``EmulatedLink`` refuses with one line saying what is missing (``NetworkUnavailable``).
No rclpy here.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from contextlib import suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from delta_bringup.errors import BringupError, ConfigError
from delta_ros import environment
from delta_ros.param_spec import brief_repr

LOCAL_ADDRESS = "10.77.0.1"
REMOTE_ADDRESS = "10.77.0.2"
PREFIX = "delta-"
_COUNTER = itertools.count()
_NAME = re.compile(r"^delta-(\d+)-(\d+)-(local|link|remote)$")
DEFAULT_REMOTE = ("joint1_controller", "joint2_controller", "joint3_controller")


class NetworkUnavailable(BringupError):
    """This machine does not allow the emulated network (the message says what is missing)."""


@dataclass(frozen=True)
class NetworkConfig:
    """The scenario's ``network:`` mapping: where the link is and what it does to frames."""

    delay_ms: float = 0.0  # ms, [0, 1000]; one-way delay added to every frame
    jitter_ms: float = 0.0  # ms, [0, 1000]; standard deviation of the delay (normal, cut at 0)
    loss_percent: float = 0.0  # %, [0, 100); frames dropped at random
    seed: int = 1  # seed of the delay and loss draws
    remote: tuple[str, ...] = DEFAULT_REMOTE  # process names placed on the second host

    def __post_init__(self) -> None:
        for name, high in (("delay_ms", 1000.0), ("jitter_ms", 1000.0), ("loss_percent", 100.0)):
            value = getattr(self, name)
            ok = not isinstance(value, bool) and isinstance(value, (int, float))
            ok = ok and 0.0 <= value <= high and (name != "loss_percent" or value < high)
            if not ok:
                bracket = ")" if name == "loss_percent" else "]"
                raise ConfigError(
                    f"network.{name} must be a number in [0, {high:g}{bracket}, "
                    f"got {brief_repr(value)}"
                )
            object.__setattr__(self, name, float(value))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"network.seed must be an integer >= 0, got {brief_repr(self.seed)}")
        remote = self.remote
        if not isinstance(remote, (list, tuple)) or not all(
            isinstance(n, str) and n for n in remote
        ):
            raise ConfigError(
                f"network.remote must be a list of node process names, got {brief_repr(remote)}"
            )
        object.__setattr__(self, "remote", tuple(remote))

    def describe(self) -> str:
        return (
            f"{self.delay_ms:g} ms delay, {self.jitter_ms:g} ms jitter, "
            f"{self.loss_percent:g} % loss each way"
        )


def network_from_dict(data: Any) -> NetworkConfig | None:
    """A scenario's ``network:`` (None or absent: every node on this host, no link)."""
    if data is None or isinstance(data, NetworkConfig):
        return data
    if not isinstance(data, Mapping):
        raise ConfigError(f"scenario.network must be a mapping, got {brief_repr(data)}")
    known = set(NetworkConfig.__dataclass_fields__)
    unknown = sorted(brief_repr(k) for k in data if k not in known)[:5]
    if unknown:
        raise ConfigError(f"scenario.network: unknown key(s) {unknown}; known: {sorted(known)}")
    return NetworkConfig(**dict(data))


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run(["ip", *args], capture_output=True, text=True)
    if check and result.returncode != 0:
        raise NetworkUnavailable(f"`ip {' '.join(args)}` failed: {result.stderr.strip()}")
    return result


def namespaces() -> list[str]:
    """Names of the network namespaces of this machine (``ip netns list``)."""
    result = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
    return [line.split()[0] for line in result.stdout.splitlines() if line.strip()]


def sweep_stale() -> list[str]:
    """Delete the namespaces of links whose bring-up process no longer exists (killed outright,
    so its own clean-up never ran). Returns their names."""
    swept = []
    for name in namespaces():
        match = _NAME.match(name)
        if match and not Path(f"/proc/{match.group(1)}").exists():
            _ip("netns", "delete", name, check=False)
            swept.append(name)
    return swept


def check_permitted() -> None:
    """Raise NetworkUnavailable, one line, if this machine cannot build the emulated link."""
    if shutil.which("ip") is None:
        raise NetworkUnavailable("the emulated network needs the `ip` tool (iproute2)")
    if os.geteuid() != 0:
        raise NetworkUnavailable(
            "the emulated network needs root (network namespaces: CAP_SYS_ADMIN; the delay "
            "line's raw sockets: CAP_NET_RAW); run as root or without `network:`"
        )
    probe = f"{PREFIX}{os.getpid()}-probe"
    result = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if result.returncode != 0:
        raise NetworkUnavailable(
            "network namespaces are not permitted here: `ip netns add` said: "
            + (result.stderr.strip() or f"exit {result.returncode}")
        )
    _ip("netns", "delete", probe, check=False)


@dataclass
class EmulatedLink:
    """The namespaces, veths and delay line of one run; a context manager that removes them all.

    ``prefix(name)`` is the argv prefix that runs a process on its host; ``env(name)`` the
    environment it needs there (discovery confined to the peer, UDPv4 only).
    """

    config: NetworkConfig
    run_dir: Path
    names: dict[str, str] = field(default_factory=dict)
    method: str = ""  # "delay line" or "tc netem"
    delay_line: subprocess.Popen | None = None
    stats_path: Path | None = None
    _created: list[str] = field(default_factory=list)

    def __enter__(self) -> EmulatedLink:
        check_permitted()
        sweep_stale()
        tag = f"{os.getpid()}-{next(_COUNTER)}"
        self.names = {role: f"{PREFIX}{tag}-{role}" for role in ("local", "link", "remote")}
        # interface names: at most 15 characters, unique on the machine while the run lives
        short = f"dl{os.getpid() % 100000:05d}{next(_COUNTER) % 100:02d}"
        self.ifaces = {k: f"{short}{k}" for k in ("a0", "a1", "b0", "b1")}
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _build(self) -> None:
        n, i = self.names, self.ifaces
        for role in ("local", "link", "remote"):
            _ip("netns", "add", n[role])
            self._created.append(n[role])
            _ip("-n", n[role], "link", "set", "lo", "up")
        for side, host, address in (("a", "local", LOCAL_ADDRESS), ("b", "remote", REMOTE_ADDRESS)):
            inner, outer = i[f"{side}0"], i[f"{side}1"]
            # created inside the link namespace, one end moved to the host: never in the root one
            _ip("-n", n["link"], "link", "add", inner, "type", "veth", "peer", "name", outer)
            _ip("-n", n["link"], "link", "set", inner, "netns", n[host])
            _ip("-n", n[host], "addr", "add", f"{address}/24", "dev", inner)
            _ip("-n", n[host], "link", "set", inner, "up")
            _ip("-n", n["link"], "link", "set", outer, "up")
        self.method = "tc netem" if self._netem() else "delay line"
        if self.method == "delay line":
            self._start_delay_line()
        self._wait_reachable()

    def _netem(self) -> bool:
        """Put netem on both middle ends and redirect between them, if the kernel allows it."""
        i, ns = self.ifaces, self.names["link"]
        c = self.config
        netem = ["delay", f"{c.delay_ms}ms", f"{c.jitter_ms}ms", "loss", f"{c.loss_percent}%"]
        tc = ["ip", "netns", "exec", ns, "tc"]
        first = subprocess.run(
            [*tc, "qdisc", "add", "dev", i["a1"], "root", "netem", *netem],
            capture_output=True,
            text=True,
        )
        if first.returncode != 0:
            return False
        commands = [["qdisc", "add", "dev", i["b1"], "root", "netem", *netem]]
        for src, dst in (("a1", "b1"), ("b1", "a1")):
            commands += [
                ["qdisc", "add", "dev", i[src], "ingress"],
                ["filter", "add", "dev", i[src], "parent", "ffff:", "matchall", "action",
                 "mirred", "egress", "redirect", "dev", i[dst]],
            ]  # fmt: skip
        for command in commands:
            result = subprocess.run([*tc, *command], capture_output=True, text=True)
            if result.returncode != 0:
                raise NetworkUnavailable(f"tc {' '.join(command)} failed: {result.stderr.strip()}")
        return True

    def _start_delay_line(self) -> None:
        c, i = self.config, self.ifaces
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.stats_path = self.run_dir / "delay_line.json"
        log = (self.run_dir / "delay_line.log").open("wb")
        argv = [
            "ip", "netns", "exec", self.names["link"], sys.executable, "-m",
            "delta_bringup.delay_line", "--a", i["a1"], "--b", i["b1"],
            "--delay-ms", repr(c.delay_ms), "--jitter-ms", repr(c.jitter_ms),
            "--loss-percent", repr(c.loss_percent), "--seed", str(c.seed),
            "--stats", str(self.stats_path),
        ]  # fmt: skip
        try:
            self.delay_line = subprocess.Popen(
                argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
            )
        finally:
            log.close()
        deadline = time.monotonic() + 10.0
        log_path = self.run_dir / "delay_line.log"
        while "forwarding" not in log_path.read_text(errors="replace"):
            if self.delay_line.poll() is not None or time.monotonic() > deadline:
                raise NetworkUnavailable(
                    "the delay line did not start: " + log_path.read_text(errors="replace")[-300:]
                )
            time.sleep(0.02)

    def _wait_reachable(self) -> None:
        """One ping across the link (ARP and all), so that DDS starts on a working link."""
        if shutil.which("ping") is None:
            return
        for _ in range(20):
            result = subprocess.run(
                ["ip", "netns", "exec", self.names["local"], "ping", "-c", "1", "-W", "1",
                 REMOTE_ADDRESS],
                capture_output=True,
            )  # fmt: skip
            if result.returncode == 0:
                return
        raise NetworkUnavailable(f"the emulated link {self.describe()} does not pass packets")

    def host_of(self, process_name: str) -> str:
        return "remote" if process_name in self.config.remote else "local"

    def prefix(self, process_name: str) -> list[str]:
        """argv prefix running ``process_name`` in its host's namespace (``ip netns exec``
        executes the command in place: the process keeps its pid, so signals reach it)."""
        return ["ip", "netns", "exec", self.names[self.host_of(process_name)]]

    def env(self, process_name: str) -> dict[str, str]:
        peer = LOCAL_ADDRESS if self.host_of(process_name) == "remote" else REMOTE_ADDRESS
        return {
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            "ROS_STATIC_PEERS": peer,
            environment.LINK: self.describe(),
        }

    def describe(self) -> str:
        remote = ", ".join(self.config.remote)
        return f"{remote} on a second host across {self.config.describe()} ({self.method})"

    def counters(self) -> dict[str, dict[str, int]]:
        """Packet counters of the two host-side veths, read in their namespaces."""
        out = {}
        for side, host in (("a0", "local"), ("b0", "remote")):
            result = _ip("-n", self.names[host], "-s", "-j", "link", "show", self.ifaces[side])
            stats = json.loads(result.stdout)[0]["stats64"]
            out[host] = {
                "tx_packets": stats["tx"]["packets"],
                "rx_packets": stats["rx"]["packets"],
            }
        return out

    def stats(self) -> dict | None:
        """The delay line's statistics (after close), or None."""
        if self.stats_path is None or not self.stats_path.is_file():
            return None
        return json.loads(self.stats_path.read_text())

    def close(self) -> None:
        """Stop the delay line (its pid only), then delete the namespaces (their veths go with
        them). Safe to call twice."""
        if self.delay_line is not None and self.delay_line.poll() is None:
            with suppress(ProcessLookupError):
                os.kill(self.delay_line.pid, signal.SIGINT)
            try:
                self.delay_line.wait(5.0)
            except subprocess.TimeoutExpired:
                with suppress(ProcessLookupError):
                    os.kill(self.delay_line.pid, signal.SIGKILL)
                self.delay_line.wait(5.0)
        while self._created:
            _ip("netns", "delete", self._created.pop(), check=False)


def link_environment(
    link: EmulatedLink | None, process_name: str, base: Mapping[str, str]
) -> tuple[list[str], dict[str, str]]:
    """(argv prefix, environment) of a node process: unchanged without a link."""
    if link is None:
        return [], dict(base)
    return link.prefix(process_name), {**base, **link.env(process_name)}


def remote_names(config: NetworkConfig | None, known: Sequence[str]) -> None:
    """Refuse a ``network.remote`` that names no process of the graph."""
    if config is None:
        return
    unknown = [n for n in config.remote if n not in known]
    if unknown:
        raise ConfigError(
            f"network.remote: {brief_repr(unknown)} are not processes of the graph: {known}"
        )
