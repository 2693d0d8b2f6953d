"""Reference messages held as they arrived, decoded only when a state comes near them.

A trajectory node may send its windows far ahead (the project's sends the first ten seconds of
a run in its first half second). A controller that decoded each window on arrival put every
point of it into its buffer at once; under realtime scheduling with locked memory that cost
the composed controllers about a millisecond per window (the decode, and a page fault for each
new page the points took), and the state that arrived meanwhile missed its period
(docs/performance.md, "Locked memory and reference windows"). So a controller
``hold``s each message with its header stamp and decodes it later:

- ``due(stamp_ns)`` (``has_due`` to ask): after answering the state stamped ``stamp_ns``, the
  messages stamped at or before ``stamp_ns + ahead_ns``, in arrival order: the windows the
  next states will need, decoded in the time after the answers have gone out;
- ``next()``: the oldest message, for a state that waits for its reference (a message stamped
  later may still hold it: a point is at header stamp + time_from_start), until it is paired or
  nothing is held.

At most ``most`` messages are held; holding one more drops the oldest (``hold`` returns False).
Pure: no rclpy, no clock.
"""

from __future__ import annotations

from collections import deque

MAX_HELD = 5000
"""Reference messages held undecoded before the oldest is dropped (500 s of 100-step windows)."""


class HeldReferences:
    """Undecoded reference messages in arrival order (module docstring)."""

    def __init__(self, ahead_ns: int, most: int = MAX_HELD) -> None:
        if ahead_ns < 0 or most < 1:
            raise ValueError(f"ahead_ns {ahead_ns} must be >= 0 and most {most} >= 1")
        self.ahead_ns = ahead_ns
        self.most = most
        self._held: deque[tuple[int, bytes]] = deque()

    def __len__(self) -> int:
        return len(self._held)

    def hold(self, stamp_ns: int, data: bytes) -> bool:
        """Keep ``data`` (header stamp ``stamp_ns``); False when the oldest was dropped for it."""
        self._held.append((stamp_ns, data))
        if len(self._held) > self.most:
            self._held.popleft()
            return False
        return True

    def has_due(self, stamp_ns: int) -> bool:
        """Whether ``due(stamp_ns)`` would take a message."""
        return bool(self._held) and self._held[0][0] <= stamp_ns + self.ahead_ns

    def due(self, stamp_ns: int) -> list[bytes]:
        """Take the leading messages stamped at or before ``stamp_ns + ahead_ns``."""
        held, until = self._held, stamp_ns + self.ahead_ns
        out = []
        while held and held[0][0] <= until:
            out.append(held.popleft()[1])
        return out

    def next(self) -> bytes | None:
        """Take the oldest message, or None."""
        return self._held.popleft()[1] if self._held else None
