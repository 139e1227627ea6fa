"""Jobs of a command on worker processes, one process per core at most: ``run``'s sets and ``report``'s runs.

Each worker process is a :class:`~concurrent.futures.ProcessPoolExecutor` of one process of its own, so a process
that dies (killed, or an FMU crashing the interpreter) loses the job it was running and nothing else: that job's
outcome is :class:`WorkerLost`, a one-line message, never a traceback. Workers record SIGINT and SIGTERM and never
raise them (:func:`cosim.master.interrupts.install_in_worker`; a worker ignores SIGINT where the command does, a
shell's background job); when the command itself gets a stop request, :func:`run_jobs` forwards it to every worker,
which stops its job at the next step boundary, and starts no further job. The platform's default start method is
used (fork on Linux up to Python 3.13, spawn on Windows and macOS): the jobs' functions and arguments are plain
picklable values, so every method works; none is forced.
"""
from __future__ import annotations

import ctypes
import os
import signal
import sys
from dataclasses import dataclass
from typing import Callable, Iterator, Sequence


@dataclass(frozen=True)
class Job:
    """``fn(*args)`` in a worker process; ``key`` names it in :func:`run_jobs`' answers."""

    key: object
    fn: Callable
    args: tuple = ()


@dataclass(frozen=True)
class WorkerLost:
    """The outcome of a job whose process ended under it: ``message`` says how, in one line."""

    message: str


def worker_count(jobs: int) -> int:
    """Processes worth starting for ``jobs`` independent CPU-bound jobs: at most one per core."""
    return max(1, min(jobs, os.cpu_count() or 1))


def run_jobs(jobs: Sequence[Job], workers: int, interrupt=None, process_per_job: bool = False,
             started: Callable[[], None] | None = None, process: str = "worker process",
             ) -> Iterator[tuple[object, object]]:
    """Run ``jobs`` in order on ``workers`` processes; yields ``(key, outcome)`` as each job ends, the outcome
    being what its function returned or a :class:`WorkerLost`.

    ``process_per_job``: a fresh process for every job (each set of ``run`` in a process of its own); otherwise a
    worker runs job after job and keeps what it loaded (FMUs, imports). ``interrupt``
    (:class:`cosim.master.interrupts.Interrupt`, the command's): once it is requested no job starts, the signal is
    forwarded to the workers, and the jobs still running are awaited (each stops at its next step boundary and
    returns whatever it returns then). ``process`` is what a :class:`WorkerLost` message calls the process.
    ``started()`` is called once, when the first job has been handed out (the
    caller can then use its own idle time). Closing the generator early cancels what has not started and waits
    for the processes."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from multiprocessing import active_children, get_context

    from cosim.master.interrupts import Interrupt, forward

    interrupt = interrupt or Interrupt(raises=False)
    sigint_ignored = signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    queue, running, idle, told = list(jobs), {}, [], False

    def pool():
        if idle:
            return idle.pop()
        return ProcessPoolExecutor(max_workers=1, mp_context=get_context(), initializer=_worker_start,
                                   initargs=(sigint_ignored, os.getpid()))

    with interrupt.deferred():
        try:
            while queue or running:
                while queue and len(running) < workers and not interrupt.requested:
                    job = queue.pop(0)
                    executor = pool()
                    running[executor.submit(job.fn, *job.args)] = (job.key, executor)
                    if started is not None:
                        started, call = None, started
                        call()
                if interrupt.requested:
                    queue = []
                    if not running:
                        break
                    if not told:   # the workers stop at their next step
                        forward(interrupt.signum, [p.pid for p in active_children()])
                        told = True
                finished = wait(list(running), timeout=0.1, return_when=FIRST_COMPLETED)[0]
                for future in finished:
                    key, executor = running.pop(future)
                    try:
                        outcome = future.result()
                    except Exception as exc:  # the process died under the job: one line, not a traceback
                        outcome = WorkerLost(f"its {process} ended abnormally ({type(exc).__name__}: {exc})")
                        executor.shutdown(wait=True)
                    else:
                        if process_per_job:
                            executor.shutdown(wait=True)
                        else:
                            idle.append(executor)
                    yield key, outcome
        finally:   # the caller stopped early (an error) or a stop request ended the loop: stop what still runs
            if running:
                forward(interrupt.signum or signal.SIGTERM, [p.pid for p in active_children()])
            for _, executor in running.values():
                executor.shutdown(wait=True, cancel_futures=True)
            for executor in idle:
                executor.shutdown(wait=True)


def _worker_start(sigint_ignored: bool, parent: int) -> None:
    """A worker's initializer: stop signals recorded, not raised (:func:`cosim.master.interrupts.install_in_worker`),
    and the worker ends with the command's process (:func:`_die_with_parent`)."""
    from cosim.master.interrupts import install_in_worker

    install_in_worker(sigint_ignored)
    _die_with_parent(parent)


def _die_with_parent(parent: int) -> None:
    """Linux: the kernel kills this worker (SIGKILL) when the process that started it ends, also by ``kill -9``,
    which leaves the command no chance to stop its workers (they were left idle for good, ignoring SIGTERM: they
    only record it). The pools are started by the thread that runs the jobs, which lives until they are done.
    Elsewhere nothing: the pools' own shut-down covers every orderly end."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:      # the command ended before the request took effect
        os._exit(1)


PR_SET_PDEATHSIG = 1
"""Linux prctl(2) option: the signal this process gets when its parent ends."""


def stopped_alone(signum: int, at: str = "", process: str = "worker process") -> str:
    """The message of a job whose process was stopped by a signal the command did not get (``at``: where)."""
    return (f"its {process} was stopped by {signal.Signals(signum).name}{at} (a signal to that process alone, "
            "not to this command)")
