"""The one progress bar: a line on stderr, redrawn in place, shown on a terminal unless forced.

A run draws simulated time against its stop time; a study draws runs done against runs in
all (studies/execute.py).  What follows the bar is the caller's `text(value, wall s)`.
"""
import sys
import time


class ProgressBar:
    """Progress from `start` to `stop` (any unit), redrawn at most every `interval` s."""

    def __init__(self, start, stop, text, stream=None, enabled=None, width=30, interval=0.1):
        self.stream = stream or sys.stderr
        if enabled is None:
            enabled = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.enabled = enabled
        self.start, self.stop, self.text = start, stop, text
        self.width, self.interval = width, interval
        self.t0 = time.perf_counter()
        self._last = 0.0

    def update(self, value, force=False):
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < self.interval:
            return
        self._last = now
        span = max(self.stop - self.start, 1e-300)
        frac = min(max((value - self.start) / span, 0.0), 1.0)
        fill = int(frac * self.width)
        self.stream.write(f"\r[{'#' * fill}{'.' * (self.width - fill)}] {frac * 100:5.1f}%  "
                          f"{self.text(value, now - self.t0)} ")
        self.stream.flush()

    def close(self, value=None):
        if self.enabled:
            if value is not None:
                self.update(value, force=True)
            self.stream.write("\n")
            self.stream.flush()


def simulated_time(start):
    """The text of a run's bar: simulated time and its speed against real time."""
    def text(t, wall):
        rate = (t - start) / wall if wall > 0 else 0.0
        return f"t={t:.3f} s  {rate:.1f}x real time"
    return text
