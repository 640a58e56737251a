"""Progress of a run, for the person waiting on it: simulated time, real-time factor and the time left.

An observer of :class:`harness.env.FleetEnv`. On a terminal it redraws one line (at most every ``refresh``
seconds of wall time) and clears it at the end; anywhere else (a log file, CI) it prints one line every
``interval`` seconds of wall time, so that a long run shows it is alive without flooding the log.
"""

from __future__ import annotations

import sys
import time


class Progress:
    """``t = 40.0 / 120 s (33 %)  4.1x real time  ETA 19 s``, written to ``stream`` (default: standard error)."""

    timing_key = "progress"

    def __init__(self, duration: float, *, stream=None, interval: float = 10.0, refresh: float = 0.25,
                 clock=time.monotonic):
        self.duration = float(duration)
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.every = refresh if self.tty else interval
        self.clock = clock
        self._start = None
        self._last = None
        self._shown = False

    def line(self, t: float, elapsed: float) -> str:
        """The progress line at simulated time ``t`` after ``elapsed`` seconds of wall time."""
        share = t / self.duration if self.duration > 0 else 1.0
        text = f"t = {t:.1f} / {self.duration:g} s ({100 * share:.0f} %)"
        if elapsed > 0 and t > 0:
            factor = t / elapsed
            eta = (self.duration - t) / factor
            text += f"  {factor:.1f}x real time  ETA {_duration(eta)}"
        return text

    def on_step(self, step) -> None:
        now = self.clock()
        if self._start is None:
            self._start = self._last = now
            return
        if now - self._last < self.every and not step.final:
            return
        self._last = now
        text = self.line(step.t, now - self._start)
        if self.tty:
            self.stream.write("\r\033[K" + text)
            self._shown = True
            if step.final:
                self.clear()
        elif not step.final:  # the run's own summary follows the final step
            self.stream.write(text + "\n")
        self.stream.flush()

    def on_fault(self, fault) -> None:
        self.clear()

    def clear(self) -> None:
        """Remove the terminal line (so the run's own output starts on a clean line)."""
        if self.tty and self._shown:
            self.stream.write("\r\033[K")
            self.stream.flush()
            self._shown = False


def _duration(seconds: float) -> str:
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{seconds // 60:.0f} min {seconds % 60:02.0f} s"
    return f"{seconds // 3600:.0f} h {seconds % 3600 // 60:02.0f} min"
