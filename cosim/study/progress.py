"""A small progress line on stderr for long jobs (no dependency).

On a terminal one line is rewritten in place: ``[ 3/27]  7 %  pe2-step@heavy, pi  (12.4 s elapsed, ~1 min left)``.
On anything else (CI logs, files) each item is printed on its own line once, when it starts, so a log shows what
ran and where it stopped. Usage::

    progress = Progress(len(jobs), "report")
    for job in jobs:
        with progress.item(job.label):
            run(job)
    progress.close()
"""
from __future__ import annotations

import contextlib
import sys
import time
from typing import Callable, TextIO


def format_duration(seconds: float) -> str:
    """``0.4 s``, ``12.4 s``, ``3 min 05 s``, ``1 h 02 min``."""
    if seconds < 60:
        return f"{seconds:.1f} s"
    minutes, secs = divmod(int(round(seconds)), 60)
    if minutes < 60:
        return f"{minutes} min {secs:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


class Progress:
    """Counts ``total`` items, shows the current one with elapsed time and an estimate of what is left."""

    def __init__(
        self,
        total: int,
        label: str = "",
        stream: TextIO | None = None,
        tty: bool | None = None,
        clock: Callable[[], float] = time.perf_counter,
        enabled: bool = True,
    ):
        self.total = max(int(total), 0)
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)()) if tty is None else tty
        self.clock = clock
        self.enabled = enabled
        self.done = 0
        self.started = clock()
        self._width = 0

    @property
    def elapsed(self) -> float:
        """Seconds since the progress began."""
        return self.clock() - self.started

    def remaining(self) -> float | None:
        """Estimated seconds left: the mean time per finished item times the items left (None before the first)."""
        if self.done == 0:
            return None
        return self.elapsed / self.done * max(self.total - self.done, 0)

    def _write(self, text: str, final: bool) -> None:
        if not self.enabled:
            return
        if self.tty:
            pad = " " * max(self._width - len(text), 0)
            self.stream.write("\r" + text + pad + ("\n" if final else ""))
            self._width = 0 if final else len(text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def begin(self, what: str) -> None:
        """Announce the item that starts now."""
        n = len(str(self.total))
        percent = 100 * self.done // self.total if self.total else 100
        prefix = f"{self.label}: " if self.label else ""
        line = f"{prefix}[{self.done + 1:>{n}}/{self.total}] {percent:3d} %  {what}"
        if self.tty:
            left = self.remaining()
            eta = f", ~{format_duration(left)} left" if left is not None else ""
            line += f"  ({format_duration(self.elapsed)} elapsed{eta})"
        self._write(line, final=False)

    def end(self) -> None:
        """Count the current item as finished."""
        self.done += 1

    @contextlib.contextmanager
    def item(self, what: str):
        """``begin(what)`` on entry and ``end()`` on a normal exit."""
        self.begin(what)
        yield
        self.end()

    def note(self, message: str) -> None:
        """Print a message on its own line without breaking the progress line."""
        self._write(message, final=True)

    def close(self) -> None:
        """Finish with one summary line: items done and total time."""
        prefix = f"{self.label}: " if self.label else ""
        self._write(f"{prefix}done, {self.done}/{self.total} in {format_duration(self.elapsed)}", final=True)
