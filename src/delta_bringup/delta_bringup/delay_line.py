"""A network delay line of the project's own: Ethernet frames between two interfaces, each held
for its drawn delay, some dropped.

It runs in the middle network namespace of an emulated link (``delta_bringup.netns``), with one
end of each veth pair: every frame received on one interface is sent out of the other at

    release = arrival + max(0, delay + jitter * N(0, 1))       (normal, truncated at 0)

unless dropped, with probability loss, by a seeded generator (``random.Random(seed)``; the two
directions draw from one stream in arrival order). Frames wait in one heap ordered by release
time, so with jitter they can leave in another order than they came (DDS tolerates reordering);
with no jitter every frame is held exactly ``delay`` and the order is kept. It stands in for
``tc qdisc ... netem delay D J loss L`` where the kernel has no sch_netem.

Frames are read from AF_PACKET sockets (the whole frame, 65 kB buffers, so a frame coalesced by
an offload would not be cut; our veths carry UDP only, which is not coalesced) and their own
outgoing copies are ignored; the UDP checksum of each datagram is cleared
(``clear_udp_checksum``). On SIGINT or SIGTERM it writes its statistics as JSON
(``--stats FILE``): per direction the frames received, forwarded, dropped and the RTPS (DDS)
datagrams among them, and how closely the holds matched the draws (the hold measured from the
return of the receive to the return of the send, minus the drawn delay).

    python -m delta_bringup.delay_line --a IF_A --b IF_B --delay-ms 1 [--jitter-ms 0.2]
                                       [--loss-percent 0.5] [--seed 1] [--stats FILE]

Standard library only; needs CAP_NET_RAW (root) in its namespace.
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import json
import math
import os
import random
import select
import signal
import socket
import sys
import time
from dataclasses import dataclass, field

ETH_P_ALL = 0x0003
PACKET_IGNORE_OUTGOING = 23  # linux/if_packet.h (Linux >= 4.20)
FRAME_BUFFER = 65536 + 256  # bytes: more than any frame a veth passes, offloads included
RTPS_MAGIC = b"RTPS"
PR_SET_TIMERSLACK = 29  # linux/prctl.h


@dataclass
class DelayModel:
    """Drawn hold time of one frame; loss. Times in seconds."""

    delay_s: float  # s, >= 0; mean one-way delay added
    jitter_s: float = 0.0  # s, >= 0; standard deviation of the normal draw (truncated at 0)
    loss: float = 0.0  # -, [0, 1); probability that a frame is dropped
    seed: int = 0  # seed of the generator of delays and losses
    rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name, low, high in (("delay_s", 0.0, 10.0), ("jitter_s", 0.0, 10.0), ("loss", 0, 1)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
            if not low <= value <= high or (name == "loss" and value >= 1.0):
                raise ValueError(
                    f"{name} must be in [{low}, {high}{')' if name == 'loss' else ']'}"
                )
        self.rng = random.Random(self.seed)

    def draw(self) -> float | None:
        """Hold time of the next frame (s), or None if it is dropped."""
        if self.loss > 0.0 and self.rng.random() < self.loss:
            return None
        if self.jitter_s == 0.0:
            return self.delay_s
        return max(0.0, self.rng.gauss(self.delay_s, self.jitter_s))


def is_rtps(frame: bytes) -> bool:
    """An IPv4 UDP datagram whose payload starts with the RTPS magic (a DDS message)."""
    if len(frame) < 14 + 20 + 8 + 4 or frame[12:14] != b"\x08\x00" or frame[23] != 17:
        return False
    ihl = (frame[14] & 0x0F) * 4
    offset = int.from_bytes(frame[20:22], "big") & 0x1FFF
    start = 14 + ihl + 8
    return offset == 0 and frame[start : start + 4] == RTPS_MAGIC


def clear_udp_checksum(frame: bytes) -> bytes:
    """The frame with the UDP checksum of an IPv4 datagram's first fragment set to 0 ("none",
    RFC 768). A veth leaves the checksum of what it sends to offload (CHECKSUM_PARTIAL): the
    copy a packet socket reads carries an unfinished sum, which the receiving host would drop."""
    if len(frame) < 14 + 20 + 8 or frame[12:14] != b"\x08\x00" or frame[23] != 17:
        return frame
    if int.from_bytes(frame[20:22], "big") & 0x1FFF:
        return frame  # a later fragment: no UDP header
    at = 14 + (frame[14] & 0x0F) * 4 + 6
    return frame[:at] + b"\x00\x00" + frame[at + 2 :]


@dataclass
class Direction:
    name: str
    received: int = 0
    forwarded: int = 0
    dropped: int = 0
    rtps: int = 0
    hold_errors_s: list[float] = field(default_factory=list)
    holds_s: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, float | int | str]:
        def pct(values: list[float], q: float) -> float | None:
            if not values:
                return None
            ordered = sorted(values)
            return ordered[min(len(ordered) - 1, int(q / 100.0 * len(ordered)))] * 1e6

        n = len(self.holds_s)
        mean = sum(self.holds_s) / n if n else math.nan
        std = math.sqrt(sum((h - mean) ** 2 for h in self.holds_s) / n) if n > 1 else math.nan
        return {
            "direction": self.name,
            "received": self.received,
            "forwarded": self.forwarded,
            "dropped": self.dropped,
            "rtps_received": self.rtps,
            "hold_min_us": min(self.holds_s) * 1e6 if n else None,
            "hold_mean_us": mean * 1e6 if n else None,
            "hold_std_us": std * 1e6 if n > 1 else None,
            "hold_error_p50_us": pct(self.hold_errors_s, 50),
            "hold_error_p99_us": pct(self.hold_errors_s, 99),
            "hold_error_max_us": pct(self.hold_errors_s, 100),
        }


def open_port(interface: str) -> socket.socket:
    sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
    # older kernels lack the option: outgoing copies are then skipped by their packet type
    with contextlib.suppress(OSError):
        sock.setsockopt(socket.SOL_SOCKET, PACKET_IGNORE_OUTGOING, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    sock.bind((interface, ETH_P_ALL))
    sock.setblocking(False)
    return sock


class DelayLine:
    """Forwards frames between two packet sockets through one release-time heap."""

    def __init__(self, a: str, b: str, model: DelayModel, keep: int = 200_000) -> None:
        self.ports = {a: open_port(a), b: open_port(b)}
        self.peer = {a: b, b: a}
        self.model = model
        self.directions = {a: Direction(f"{a}->{b}"), b: Direction(f"{b}->{a}")}
        self.heap: list[tuple[int, int, str, int, bytes]] = []
        self.sequence = 0
        self.keep = keep  # hold samples kept per direction (the statistics of a long run)
        self.stopping = False

    def receive(self, interface: str) -> None:
        sock = self.ports[interface]
        direction = self.directions[interface]
        for _ in range(64):  # drain what is queued, a bounded batch per wake
            try:
                frame, address = sock.recvfrom(FRAME_BUFFER)
            except BlockingIOError:
                return
            now = time.monotonic_ns()
            if address[2] == socket.PACKET_OUTGOING:
                continue
            direction.received += 1
            if is_rtps(frame):
                direction.rtps += 1
            hold = self.model.draw()
            if hold is None:
                direction.dropped += 1
                continue
            self.sequence += 1
            heapq.heappush(
                self.heap,
                (now + int(hold * 1e9), self.sequence, interface, now, clear_udp_checksum(frame)),
            )
            self._drawn[self.sequence] = hold

    def release_due(self) -> None:
        now = time.monotonic_ns()
        while self.heap and self.heap[0][0] <= now:
            _, sequence, interface, arrived, frame = heapq.heappop(self.heap)
            out = self.ports[self.peer[interface]]
            try:
                out.send(frame)
            except OSError:  # the peer's end is gone or its queue is full: a lost frame
                self.directions[interface].dropped += 1
                self._drawn.pop(sequence, None)
                continue
            sent = time.monotonic_ns()
            direction = self.directions[interface]
            direction.forwarded += 1
            drawn = self._drawn.pop(sequence)
            if len(direction.holds_s) < self.keep:
                held = (sent - arrived) * 1e-9
                direction.holds_s.append(held)
                direction.hold_errors_s.append(held - drawn)
            now = sent

    def run(self) -> None:
        self._drawn: dict[int, float] = {}
        names = {sock: name for name, sock in self.ports.items()}
        while not self.stopping:
            wait_s = 0.1
            if self.heap:
                # no spinning to the release: frames come every ~0.1 ms, a spin would never end
                wait_s = max(0.0, (self.heap[0][0] - time.monotonic_ns()) * 1e-9)
            try:  # select's timeout has microsecond resolution (poll's: milliseconds)
                ready, _, _ = select.select(list(names), [], [], wait_s)
            except InterruptedError:
                ready = []
            for sock in ready:
                self.receive(names[sock])
            self.release_due()

    def summary(self) -> dict:
        return {
            "delay_ms": self.model.delay_s * 1e3,
            "jitter_ms": self.model.jitter_s * 1e3,
            "loss_percent": self.model.loss * 100.0,
            "distribution": "normal, truncated at 0",
            "directions": [d.summary() for d in self.directions.values()],
            "in_flight_at_stop": len(self.heap),
        }


def tighten_timer_slack() -> None:
    """Ask for 1 us of timer slack (the default 50 us would blur every hold by that much)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_TIMERSLACK, 1000, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m delta_bringup.delay_line", description=__doc__)
    parser.add_argument("--a", required=True, help="first interface")
    parser.add_argument("--b", required=True, help="second interface")
    parser.add_argument("--delay-ms", type=float, default=0.0)
    parser.add_argument("--jitter-ms", type=float, default=0.0)
    parser.add_argument("--loss-percent", type=float, default=0.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--stats", help="write the statistics here as JSON at the end")
    args = parser.parse_args(argv)
    try:
        model = DelayModel(
            args.delay_ms * 1e-3, args.jitter_ms * 1e-3, args.loss_percent / 100.0, args.seed
        )
        line = DelayLine(args.a, args.b, model)
    except (ValueError, OSError) as error:
        print(f"delay_line: refused: {error}", file=sys.stderr)
        return 2

    def stop(signum, frame) -> None:
        line.stopping = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    tighten_timer_slack()
    # The line stands in for the kernel's netem, which runs in softirq context ahead of every
    # process: a low real-time priority keeps the nodes it carries from delaying it (best effort).
    with contextlib.suppress(OSError, AttributeError):
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    print(f"delay_line: forwarding {args.a} <-> {args.b}", flush=True)
    line.run()
    summary = line.summary()
    print("delay_line: " + json.dumps(summary), flush=True)
    if args.stats:
        with open(args.stats, "w") as stream:
            json.dump(summary, stream, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
