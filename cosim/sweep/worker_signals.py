"""Stop signals (and shutdown noise) on the Dask workers of the sweep's own LocalCluster (imported only where Dask is).

A worker process shares the terminal's process group, so Ctrl-C reaches it too; Python's own handler would raise
KeyboardInterrupt in its event loop and print a traceback. With :class:`InterruptOnSignal` registered the worker
records the signal instead (:func:`cosim.master.interrupts.install_in_worker`); its running point ends at its next step
without a row (:func:`cosim.sweep.tasks.evaluate_batch`), and the client, which decides when the sweep stops,
forwards its own stop signal to the workers that are its children (:func:`interruptible_pid`).
"""
from __future__ import annotations

import logging
import os

from distributed import WorkerPlugin

HEARTBEAT_FAILED = "Failed to communicate with scheduler during heartbeat"
"""The start of what a worker logs, with a traceback, when a heartbeat finds the scheduler's connection closed."""


def quiet_heartbeat_at_close(record: logging.LogRecord) -> bool:
    """Logging filter of the sweep's own workers: drop :data:`HEARTBEAT_FAILED`. Their scheduler lives in the
    command's process, so a closed connection to it means the cluster is being closed (a heartbeat in flight while
    the cluster shuts down printed a 30-line traceback after a finished sweep, about one run in ten on 2 busy
    cores) or the command is gone; either way nothing is lost that the client does not see."""
    return not record.getMessage().startswith(HEARTBEAT_FAILED)


class InterruptOnSignal(WorkerPlugin):
    """Worker plugin: record SIGINT / SIGTERM in an Interrupt instead of raising them (set up on every worker,
    restarted ones included, in the worker's main thread), and no heartbeat traceback while the cluster closes
    (:func:`quiet_heartbeat_at_close`)."""

    name = "upfc-cosim-interrupt"

    def setup(self, worker) -> None:
        from cosim.master.interrupts import install_in_worker

        install_in_worker()
        worker_log = logging.getLogger("distributed.worker")
        if quiet_heartbeat_at_close not in worker_log.filters:
            worker_log.addFilter(quiet_heartbeat_at_close)


def interruptible_pid() -> int | None:
    """This worker's process id if it records stop signals (see :class:`InterruptOnSignal`), else None."""
    from cosim.master.interrupts import installed

    return os.getpid() if installed() is not None else None
