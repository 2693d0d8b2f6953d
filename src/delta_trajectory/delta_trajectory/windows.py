"""Which /joint_reference windows the trajectory node sends, and when it stops following /clock.

Window j holds steps j W ... (j + 1) W - 1 (W = ``reference_window_steps``). Before the node
follows /clock it sends windows 0 ... ``LEAD`` (fewer if ``windows_ahead`` is smaller). On a
/clock tick of step k (window w = k // W) it keeps ``LEAD`` windows out beyond w, as it must
for the controllers never to wait, and sends one window more than that each tick, until
``windows_ahead`` windows lie beyond w: a short run's whole reference is out within its first
ticks, one window per tick, never in one burst. Once the run's last window is out and a tick
of step 1 or later has come (step 0 is complete: the plant re-sends nothing more), nothing
is left to follow: the node drops its /clock subscription (``done``), and the plant's /clock
has one reader fewer for the rest of the run. A repeated tick (the plant re-publishing an
incomplete step 0) asks for the windows from its own on again (``resend_from``). Pure: no
rclpy, no clock.
"""

from __future__ import annotations

from dataclasses import dataclass

from delta_protocol.pairing import MAX_PENDING_REFERENCES

LEAD = 2
"""Windows always kept out beyond the one holding the plant's step (at most ``windows_ahead``)."""


@dataclass
class WindowSchedule:
    """The windows due (module docstring).

    Parameters
    ----------
    window : int
        Steps per window W, >= 1.
    ahead : int
        ``windows_ahead``: windows sent beyond the plant's at most, >= 1.
    last_step : int or None
        The run's last step (None: no end, the node follows /clock for ever).

    Raises ``ValueError`` when ``ahead`` + 1 windows hold more points than a controller of the
    project buffers ahead (``delta_protocol.pairing.MAX_PENDING_REFERENCES``): it would drop
    the oldest, and a lockstep step would wait for them for ever.
    """

    window: int
    ahead: int
    last_step: int | None
    next_window: int = 0  # the first window not yet sent
    last_tick: int | None = None  # the step of the newest tick

    def __post_init__(self) -> None:
        points = (self.ahead + 1) * self.window
        if points > MAX_PENDING_REFERENCES:
            raise ValueError(
                f"windows_ahead = {self.ahead} windows of reference_window_steps = {self.window}"
                f" put up to {points} points ahead, more than a controller buffers "
                f"({MAX_PENDING_REFERENCES}); lower one of them"
            )

    @property
    def last_window(self) -> int | None:
        """The index of the run's last window (None: no end)."""
        return None if self.last_step is None else self.last_step // self.window

    def steps(self, j: int) -> tuple[int, int]:
        """The first and the last step of window ``j`` (none past the run's last step)."""
        first = j * self.window
        last = first + self.window - 1
        return first, last if self.last_step is None else min(last, self.last_step)

    def at_start(self) -> list[int]:
        """The windows to send before following /clock."""
        return self._send_until(min(self.ahead, LEAD))

    def tick(self, step: int) -> tuple[int | None, list[int]]:
        """A /clock tick of ``step``: ``(resend_from, new)``, the window from which the windows
        already sent go out again (a repeated tick; else None) and the windows to send now."""
        w = step // self.window
        if self.last_tick is not None and step <= self.last_tick:
            return w, []
        self.last_tick = step
        must = w + min(self.ahead, LEAD)
        grow = min(w + self.ahead, self.next_window)
        return None, self._send_until(max(must, grow))

    @property
    def done(self) -> bool:
        """Whether every window of the run is out and step 0 is complete: /clock has nothing
        more to say to the node."""
        last = self.last_window
        return (
            last is not None
            and self.next_window > last
            and self.last_tick is not None
            and self.last_tick >= 1
        )

    def _send_until(self, until: int) -> list[int]:
        last = self.last_window
        if last is not None:
            until = min(until, last)
        new = list(range(self.next_window, until + 1))
        self.next_window = max(self.next_window, until + 1)
        return new
