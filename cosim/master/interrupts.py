"""Ctrl-C and SIGTERM: a request to stop, honoured at the next step boundary, never inside an FMU call.

A pythonfmu FMU runs its Python code in the host's interpreter, so the KeyboardInterrupt that Python's own SIGINT
handler raises lands inside an FMI call, where pythonfmu turns it into an FMI error status: a fake FMU failure.
So the command line makes an :class:`Interrupt` the handler of SIGINT and SIGTERM (:func:`install`). While code
that checks it runs (``with interrupt.deferred():`` -- the master around its FMI calls, the run and sweep loops)
a signal is only recorded; that code then raises :class:`~cosim.master.errors.Interrupted` at its next step boundary,
outside any FMI call. Elsewhere (imports, D-K iteration, building FMUs) the handler raises Interrupted at once,
as Python's own handler would. Only the first signal counts: a second Ctrl-C (an impatient user) while the
command stops is recorded and ignored, so it cannot cut short the clean-up (closing FMUs, writing the sweep's
file, closing a cluster).

Worker processes (the run's process pool, Dask workers) install an Interrupt that never raises
(``Interrupt(raises=False)``): their parent decides when they stop and collects what they finished.
"""
from __future__ import annotations

import os
import signal
import threading
from contextlib import contextmanager

from cosim.master.errors import Interrupted

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupt:
    """The stop request of one process: ``signum`` is the first signal received (None until then).

    An instance is the signal handler itself (see :func:`install`); pass it explicitly to whatever checks it.
    """

    def __init__(self, raises: bool = True):
        self.signum: int | None = None
        self.raises = raises
        self._deferred = 0

    def __call__(self, signum, frame=None) -> None:
        if self.signum is not None:
            return              # already stopping
        self.signum = signum
        if self.raises and not self._deferred:
            raise Interrupted(signum=signum)

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def request(self, signum: int = signal.SIGINT) -> None:
        """Record a stop request without raising (what a deferred signal does)."""
        if self.signum is None:
            self.signum = signum

    @contextmanager
    def deferred(self):
        """Inside: a signal is recorded, not raised; the caller checks :attr:`requested` at its step boundaries."""
        self._deferred += 1
        try:
            yield self
        finally:
            self._deferred -= 1

    def check(self, time: float | None = None) -> None:
        """Raise :class:`Interrupted` (at simulation time ``time``, s) if a stop was requested."""
        if self.signum is not None:
            raise Interrupted(time, self.signum)


def install(interrupt: Interrupt):
    """Make ``interrupt`` the handler of SIGINT and SIGTERM; returns a function that restores the previous ones.

    Only the main thread can install handlers: elsewhere nothing changes. A SIGINT ignored at start (a shell's
    background job) stays ignored.
    """
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = {}
    for sig in SIGNALS:
        old = signal.getsignal(sig)
        if sig == signal.SIGINT and old == signal.SIG_IGN:
            continue
        previous[sig] = old
        signal.signal(sig, interrupt)

    def restore() -> None:
        for sig, old in previous.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)

    return restore


def ignore_signals() -> None:
    """Ignore SIGINT and SIGTERM from now on (a program whose exit code is decided, on its way out)."""
    if threading.current_thread() is threading.main_thread():
        for sig in SIGNALS:
            signal.signal(sig, signal.SIG_IGN)


def installed() -> Interrupt | None:
    """The Interrupt this process's SIGINT (or, where SIGINT is ignored, SIGTERM) handler records into (a
    worker's, installed at its start), or None."""
    for sig in SIGNALS:
        handler = signal.getsignal(sig)
        if isinstance(handler, Interrupt):
            return handler
    return None


def install_in_worker(sigint_ignored: bool = False) -> None:
    """Process-pool initializer and Dask worker set-up: record stop signals, never raise them (the parent stops
    its workers and keeps what they finished). A request a forked worker received before this keeps; a SIGINT
    ignored since the worker started (:func:`ignoring_sigint`) is recorded from now on, unless
    ``sigint_ignored``: the parent itself ignores SIGINT (a shell's background job, which a terminal's Ctrl-C is
    not meant for), and so does the worker."""
    interrupt = Interrupt(raises=False)
    inherited = installed()
    if inherited is not None and inherited.signum is not None:
        interrupt.request(inherited.signum)
    if threading.current_thread() is threading.main_thread():
        for sig in SIGNALS:
            signal.signal(sig, signal.SIG_IGN if sig == signal.SIGINT and sigint_ignored else interrupt)


@contextmanager
def ignoring_sigint():
    """Inside, this process ignores SIGINT, and so do the processes it starts (an ignored signal stays ignored
    across exec, and Python then leaves it so): worker processes started here (a Dask LocalCluster) cannot get a
    KeyboardInterrupt in their start-up code from a terminal's Ctrl-C; :func:`install_in_worker` takes over.
    The price: a Ctrl-C meanwhile is lost (SIGTERM is not), so keep it short: the sweep starts only a fork server
    inside it (:mod:`cosim.sweep.local_cluster`), whose processes then inherit the ignored SIGINT."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous if previous is not None else signal.SIG_DFL)


def forward(signum: int, pids) -> None:
    """Send ``signum`` to every process in ``pids`` that still exists (the children of an interrupted parent)."""
    for pid in pids:
        try:
            os.kill(pid, signum)
        except (ProcessLookupError, PermissionError):
            pass


def describe(exc: Interrupted) -> str:
    """The one line a command prints for ``exc``: 'interrupted at t = ... s' where a simulation time exists."""
    name = {signal.SIGINT: "", signal.SIGTERM: " (SIGTERM)"}.get(exc.signum, "")
    at = f" at t = {exc.time:.6g} s" if exc.time is not None else ""
    return f"interrupted{at}{name}{'; ' + exc.detail if exc.detail else ''}"
