"""The controller's side of a step: one state and one reference per stamp, one update each.

A joint controller answers step k once it holds both the plant's state stamped t_k and the
reference point for t_k (a reference message carries one point, or a window of points ahead,
each at header stamp + time_from_start). Either may arrive first; whichever completes the pair
releases the update. The update's time step is the stamp difference to the last step answered:
h in lockstep, a multiple of h when a realtime plant skipped periods. A state stamped as the
last step answered is a re-send (step 0 while endpoints match): the same answer goes out again.
States older than that are dropped, as are reference points of steps already answered.
Unmatched entries are bounded (the other stream may be absent). Pure: no rclpy, no clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field

MAX_PENDING_STATES = 1000
"""States kept waiting for their reference before the oldest is dropped."""
MAX_PENDING_REFERENCES = 200_000
"""Reference points kept ahead (200 s at 1 kHz) before the oldest is dropped."""
STALE_SWEEP_STEPS = 256
"""Every this many updates, drop buffered inputs older than the step answered."""


@dataclass(frozen=True)
class Update:
    """One step to answer: the core controller's inputs for stamp ``stamp_ns``."""

    stamp_ns: int  # the step's stamp t_k [ns]
    step: int  # k = t_k / h
    y: float  # measured joint angle [rad]
    r: float  # reference angle [rad]
    rd: float  # reference velocity [rad/s]
    rdd: float  # reference acceleration [rad/s^2]
    dt: float  # time since the last step answered [s] (h for the first)
    first: bool  # the first step of the run: reset the controller with ``y`` before it


@dataclass
class StepPairing:
    """Pairs states and reference points by stamp (module docstring).

    Parameters
    ----------
    period_s : float
        Control period h [s], > 0: the time step of a step that follows the last one.
    period_ns : int
        The same in ns, ``round(h * 1e9)``.
    """

    period_s: float
    period_ns: int
    states: dict[int, float] = field(default_factory=dict)  # stamp -> y, awaiting a reference
    references: dict[int, tuple[float, float, float]] = field(default_factory=dict)
    last_stamp_ns: int | None = None  # the last step answered
    updates: int = 0
    dropped: str = ""  # the stream whose unmatched entries were last dropped, until read

    def state(self, stamp_ns: int, y: float) -> Update | None | bool:
        """A state stamped ``stamp_ns``: its update once its reference is held, ``True`` for a
        re-send of the last step answered (answer it again), ``None`` otherwise."""
        last = self.last_stamp_ns
        if last is not None and stamp_ns <= last:
            return stamp_ns == last
        self.states[stamp_ns] = y
        update = self._pair(stamp_ns)
        self._bound(self.states, MAX_PENDING_STATES, "reference")
        return update

    def reference(
        self, start_ns: int, points: list[tuple[int, float, float, float]]
    ) -> list[Update]:
        """Reference ``points`` ``(time_from_start_ns, r, rd, rdd)`` of a message stamped
        ``start_ns``: the updates they release, in order."""
        updates = []
        for offset_ns, r, rd, rdd in points:
            stamp_ns = start_ns + offset_ns
            if self.last_stamp_ns is not None and stamp_ns <= self.last_stamp_ns:
                continue
            self.references[stamp_ns] = (r, rd, rdd)
            if stamp_ns in self.states:
                update = self._pair(stamp_ns)
                if update is not None:
                    updates.append(update)
        self._bound(self.references, MAX_PENDING_REFERENCES, "state")
        return updates

    def waiting_for_reference(self, stamp_ns: int) -> bool:
        """Whether the state stamped ``stamp_ns`` waits for its reference."""
        return stamp_ns in self.states and stamp_ns not in self.references

    def reference_ahead_ns(self) -> int | None:
        """The latest reference point buffered [ns], or None."""
        return max(self.references, default=None)

    def _pair(self, stamp_ns: int) -> Update | None:
        if stamp_ns not in self.states or stamp_ns not in self.references:
            return None
        y = self.states.pop(stamp_ns)
        r, rd, rdd = self.references.pop(stamp_ns)
        last = self.last_stamp_ns
        dt = self.period_s
        if last is not None and stamp_ns - last != self.period_ns:
            dt = (stamp_ns - last) * 1e-9
        self.last_stamp_ns = stamp_ns
        self.updates += 1
        self._sweep(stamp_ns)
        return Update(stamp_ns, stamp_ns // self.period_ns, y, r, rd, rdd, dt, last is None)

    def _sweep(self, stamp_ns: int) -> None:
        """Drop what a realtime plant's skipped periods left behind."""
        sweep = self.updates % STALE_SWEEP_STEPS == 0
        if sweep or self.states:
            for old in [s for s in self.states if s < stamp_ns]:
                del self.states[old]
        if sweep:
            for old in [s for s in self.references if s < stamp_ns]:
                del self.references[old]

    def _bound(self, pending: dict, most: int, other: str) -> None:
        if len(pending) > most:
            for old in sorted(pending)[: len(pending) - most]:
                del pending[old]
            self.dropped = other
