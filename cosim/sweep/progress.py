"""A dependency-free progress bar on stderr: done/total, failures, rate and time left.

On a terminal it redraws one line; elsewhere (a log, CI) it prints a line at most every ``log_every`` seconds.
"""
from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, total: int, label: str = "sweep", stream=None, width: int = 28, log_every: float = 10.0,
                 enabled: bool = True):
        self.total, self.label, self.width = total, label, width
        self.stream = stream or sys.stderr
        self.enabled = enabled and total > 0
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.log_every = log_every
        self.done = self.failed = 0
        self.start = time.monotonic()
        self._last = 0.0
        self._shown = False

    def update(self, failed: bool = False) -> None:
        self.done += 1
        self.failed += bool(failed)
        now = time.monotonic()
        if self.enabled and (self.tty and now - self._last >= 0.1 or now - self._last >= self.log_every
                             or self.done == self.total):
            self._draw(now)

    def line(self, now: float | None = None) -> str:
        now = time.monotonic() if now is None else now
        elapsed = now - self.start
        frac = self.done / self.total if self.total else 1.0
        filled = int(round(frac * self.width))
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        eta = f"{left:5.0f} s left" if left == left else "   ? s left"
        fail = f", {self.failed} failed" if self.failed else ""
        return (f"{self.label} [{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total}{fail} "
                f"{rate:.2f} rows/s, {eta}")

    def _draw(self, now: float) -> None:
        self._last = now
        if self.tty:
            self.stream.write("\r" + self.line(now))
        else:
            self.stream.write(self.line(now) + "\n")
        self._shown = True
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self._shown and self.tty:
            self.stream.write("\n")
            self.stream.flush()
