"""Stop signals on the Dask workers of the sweep's own LocalCluster (imported only where Dask is).

A worker process shares the terminal's process group, so Ctrl-C reaches it too; Python's own handler would raise
KeyboardInterrupt in its event loop and print a traceback. With :class:`InterruptOnSignal` registered the worker
records the signal instead (:func:`cosim.master.interrupts.install_in_worker`); its running point ends at its next step
without a row (:func:`cosim.sweep.tasks.evaluate_batch`), and the client, which decides when the sweep stops,
forwards its own stop signal to the workers that are its children (:func:`interruptible_pid`).
"""
from __future__ import annotations

import os

from distributed import WorkerPlugin


class InterruptOnSignal(WorkerPlugin):
    """Worker plugin: record SIGINT / SIGTERM in an Interrupt instead of raising them (set up on every worker,
    restarted ones included, in the worker's main thread)."""

    name = "upfc-cosim-interrupt"

    def setup(self, worker) -> None:
        from cosim.master.interrupts import install_in_worker

        install_in_worker()


def interruptible_pid() -> int | None:
    """This worker's process id if it records stop signals (see :class:`InterruptOnSignal`), else None."""
    from cosim.master.interrupts import installed

    return os.getpid() if installed() is not None else None
