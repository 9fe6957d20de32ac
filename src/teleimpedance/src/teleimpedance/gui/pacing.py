"""When the next screen is due: at most a given rate on average, tolerant of frame jitter."""

from __future__ import annotations


class FramePacer:
    """Lets frames through at ``max_rate`` on average.

    Camera frames arrive at about the screen's own rate, each a few ms early or late. A plain
    "at least one period since the last screen" test drops every frame that comes a little
    early, and a 30 Hz camera then gives an 18 Hz screen. Here a screen is due on a fixed
    schedule, one period apart, and a frame up to ``slack`` periods before its due time
    counts; a frame long after it restarts the schedule there (no burst to catch up).

    Args:
        max_rate: screens per second at most, on average [Hz] (> 0).
        slack: how early a frame may come, as a fraction of the period (0 <= slack < 1).
    """

    def __init__(self, max_rate: float, slack: float = 0.25) -> None:
        if not max_rate > 0:
            raise ValueError(f"max_rate must be > 0 Hz, got {max_rate}")
        if not 0.0 <= slack < 1.0:
            raise ValueError(f"slack must be in [0, 1), got {slack}")
        self.period = 1.0 / max_rate
        self.slack = slack * self.period
        self._due: float | None = None
        self._last: float | None = None

    def due(self, now: float) -> bool:
        """Whether a frame arriving at ``now`` [s] makes a screen (and if so, counts it)."""
        if self._last is not None and now < self._last:
            self._due = None  # time went back (a bag replayed in a loop): start again
        if self._due is not None and now < self._due - self.slack:
            return False
        start = now if self._due is None else max(self._due, now - self.slack)
        self._due = start + self.period
        self._last = now
        return True
