"""Progress a person can see in a long stage's log: done/total, rate and ETA, at a bounded rate.

One :class:`Progress` per loop (the grasps of an object, the folds of a CV); :meth:`Progress.update`
is cheap to call every iteration and logs at most once per ``every_s`` seconds, plus the last
iteration, so a log file stays short however long the loop runs. Lines go to the caller's logger
(the CLIs send INFO to stderr), e.g. ``cage: banana: 1500/4950 grasps (30%), 12.1 grasps/s,
ETA 4 min 45 s``.
"""

from __future__ import annotations

import logging
import math
import time


def duration(seconds: float) -> str:
    """``seconds`` for a person: ``0.4 s``, ``42 s``, ``4 min 05 s``, ``2 h 03 min``."""
    if not math.isfinite(seconds):
        return "?"
    if seconds < 9.95:
        return f"{max(seconds, 0.0):.1f} s"
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


class Progress:
    """Log ``what: done/total unit (pct), rate unit/s, ETA ...`` at most every ``every_s`` seconds.

    Parameters
    ----------
    log : logging.Logger
    what : str
      The line's prefix (``cage: banana``).
    total : int
      Iterations expected.
    unit : str
      What one iteration is (``grasps``, ``folds``).
    every_s : float
      Least seconds between two lines (0: every update).
    clock : callable
      Seconds as a float (``time.perf_counter``; tests pass their own).
    """

    def __init__(self, log: logging.Logger, what: str, total: int, unit: str = "",
                 every_s: float = 10.0, clock=time.perf_counter):
        self.log, self.what, self.total, self.unit = log, what, int(total), unit
        self.every_s, self.clock = float(every_s), clock
        self.start = self.last = clock()

    def line(self, done: int) -> str:
        """The progress line after ``done`` iterations."""
        elapsed = self.clock() - self.start
        rate = done / elapsed if elapsed > 0 else math.inf
        unit = f" {self.unit}" if self.unit else ""
        pct = f" ({100.0 * done / self.total:.0f}%)" if self.total > 0 else ""
        text = f"{self.what}: {done}/{self.total}{unit}{pct} in {duration(elapsed)}"
        if math.isfinite(rate):
            text += f", {rate:.3g}{unit}/s"
        if done < self.total:
            eta = (self.total - done) / rate if rate > 0 else math.inf
            text += f", ETA {duration(eta)}"
        return text

    def update(self, done: int) -> bool:
        """Log the line when ``every_s`` has passed since the last one, or ``done == total``.

        Returns whether a line was logged.
        """
        now = self.clock()
        if done < self.total and now - self.last < self.every_s:
            return False
        self.last = now
        self.log.info("%s", self.line(done))
        return True
