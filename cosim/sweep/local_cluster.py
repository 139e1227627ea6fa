"""The sweep's own Dask LocalCluster (imported only where Dask is): workers that record stop signals, no $TMPDIR litter.

Ctrl-C. A terminal sends SIGINT to the whole process group, the command and its worker processes alike. A worker
must not act on it before :class:`~cosim.sweep.worker_signals.InterruptOnSignal` records it (Python's handler would
raise KeyboardInterrupt in its start-up code and print a traceback), so the cluster starts while this process ignores
SIGINT, which its worker processes inherit (:func:`cosim.master.interrupts.ignoring_sigint`).

$TMPDIR. Dask's scheduler and workers keep a ``dask-scratch-space`` folder under ``$TMPDIR`` and leave it there; this
cluster gives them a folder of its own there (``upfc-cosim-dask-*``), removed when the cluster is closed.
"""
from __future__ import annotations

import logging
import shutil
import tempfile
import weakref

import dask
from distributed import LocalCluster

from cosim.master.interrupts import ignoring_sigint


class SweepCluster(LocalCluster):
    """A LocalCluster whose scratch folder (``scratch``) is removed on close."""

    scratch: str = ""

    def close(self, *args, **kwargs):
        try:
            return super().close(*args, **kwargs)
        finally:
            shutil.rmtree(self.scratch, ignore_errors=True)


def start(n_workers: int):
    """(client, cluster): a LocalCluster of ``n_workers`` single-threaded worker processes that record stop signals
    (see the module docstring) and a client of it."""
    from distributed import Client

    from cosim.sweep.worker_signals import InterruptOnSignal

    scratch = tempfile.mkdtemp(prefix="upfc-cosim-dask-")
    client = cluster = None
    try:
        with dask.config.set({"temporary-directory": scratch}), ignoring_sigint():
            cluster = SweepCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
            cluster.scratch = scratch
            weakref.finalize(cluster, shutil.rmtree, scratch, True)
            client = Client(cluster, set_as_default=False)
            client.register_plugin(InterruptOnSignal())
        return client, cluster
    except BaseException:   # a SIGTERM while the cluster started: close what there is
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        else:
            shutil.rmtree(scratch, ignore_errors=True)
        raise
