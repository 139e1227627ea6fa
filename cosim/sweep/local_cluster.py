"""The sweep's own Dask LocalCluster (imported only where Dask is): Ctrl-C during its start-up, and no $TMPDIR litter.

Ctrl-C. A terminal sends SIGINT to the whole process group, the command and its worker processes alike. A worker
must not act on it before :class:`~cosim.sweep.worker_signals.InterruptOnSignal` records it (Python's handler would
raise KeyboardInterrupt in its start-up code and print a traceback), while the command must: a Ctrl-C during the
seconds the cluster takes to start has to stop the sweep. A signal's disposition is one per process and a child
inherits "ignored" only at its fork, so the workers are forked by a fork server (multiprocessing's ``forkserver``
start method, through Dask's ``distributed.worker.multiprocessing-method``) that is started while this process
ignores SIGINT -- for the milliseconds of one fork and exec, the only time a Ctrl-C is lost. The server and every
worker it forks (a restarted one too) ignore SIGINT until :func:`cosim.master.interrupts.install_in_worker`
records it; this process keeps its handler. The start-up runs with the command's Interrupt deferred: a signal is
recorded, and once the cluster is up (a cluster cut short mid-start could not be closed cleanly) it is closed and
:class:`~cosim.master.errors.Interrupted` raised. Where there is no fork server (Windows), SIGINT is ignored for the
whole start-up, as before: a Ctrl-C then is lost (SIGTERM is not).

Port 8787. The cluster shows no dashboard, and its scheduler's HTTP server takes a free local port
(:data:`HTTP_ADDRESS`), so another cluster on the machine costs no warning.

$TMPDIR. Dask's scheduler and workers keep a ``dask-scratch-space`` folder under ``$TMPDIR`` and leave it there; this
cluster gives them a folder of its own there (``upfc-cosim-dask-*``), removed when the cluster is closed.
"""
from __future__ import annotations

import logging
import multiprocessing
import shutil
import tempfile
import threading
import weakref
from contextlib import ExitStack, nullcontext

import dask
from distributed import LocalCluster

from cosim.master.errors import Interrupted
from cosim.master.interrupts import ignoring_sigint

METHOD_KEY = "distributed.worker.multiprocessing-method"

HTTP_ADDRESS = "127.0.0.1:0"
"""Where the scheduler's HTTP server listens: any free local port. No dashboard is shown, but Dask's scheduler
starts its HTTP server (health, metrics) anyway, on 8787 by default, and warned in four lines ("Port 8787 is
already in use") whenever another cluster ran on the machine."""


class SweepCluster(LocalCluster):
    """A LocalCluster whose scratch folder (``scratch``) is removed, and Dask's start method restored, on close."""

    scratch: str = ""
    _restore = None

    def close(self, *args, **kwargs):
        try:
            return super().close(*args, **kwargs)
        finally:
            shutil.rmtree(self.scratch, ignore_errors=True)
            if self._restore is not None:
                restore, self._restore = self._restore, None
                restore()


def _forkserver_ignoring_sigint() -> bool:
    """Make Dask start workers through a fork server that ignores SIGINT; False where there is none."""
    if "forkserver" not in multiprocessing.get_all_start_methods() \
            or threading.current_thread() is not threading.main_thread():
        return False
    from multiprocessing import forkserver

    from distributed.utils import get_mp_context

    get_mp_context()        # Dask sets the server's preload (distributed, numpy, ...) before it starts
    with ignoring_sigint():  # inherited by the server, and by every process it forks
        try:
            forkserver.ensure_running()
        except OSError:     # its socket under a long $TMPDIR exceeds AF_UNIX's ~107 bytes: a short folder instead
            if not _short_socket_folder():
                return False
            try:
                forkserver.ensure_running()
            except OSError:
                return False
    return True


def _short_socket_folder() -> bool:
    """Point multiprocessing's temporary folder (where the fork server's socket goes) at a new folder in /tmp,
    removed when the process exits, as multiprocessing does with its own; False where /tmp cannot be used."""
    from multiprocessing import process, util

    try:
        short = tempfile.mkdtemp(prefix="pymp-", dir="/tmp")
    except OSError:
        return False
    process.current_process()._config["tempdir"] = short
    util.Finalize(None, shutil.rmtree, args=(short, True), exitpriority=-100)
    return True


def start(n_workers: int, interrupt=None):
    """(client, cluster): a LocalCluster of ``n_workers`` single-threaded worker processes that record stop signals
    (see the module docstring) and a client of it; ``interrupt`` (:class:`~cosim.master.interrupts.Interrupt`) is
    deferred while they start and checked once they are up."""
    from distributed import Client

    from cosim.sweep.worker_signals import InterruptOnSignal

    scratch = tempfile.mkdtemp(prefix="upfc-cosim-dask-")
    method = dask.config.set({METHOD_KEY: "forkserver"})      # kept while the cluster lives: restarts too
    client = cluster = None
    try:
        with ExitStack() as during:
            during.enter_context(dask.config.set({"temporary-directory": scratch}))
            if not _forkserver_ignoring_sigint():
                method.__exit__(None, None, None)
                method = None
                during.enter_context(ignoring_sigint())
            during.enter_context(interrupt.deferred() if interrupt is not None else nullcontext())
            cluster = SweepCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR,
                                   scheduler_kwargs={"dashboard_address": HTTP_ADDRESS})
            cluster.scratch = scratch
            cluster._restore = None if method is None else (lambda: method.__exit__(None, None, None))
            weakref.finalize(cluster, shutil.rmtree, scratch, True)
            client = Client(cluster, set_as_default=False)
            client.register_plugin(InterruptOnSignal())
        if interrupt is not None:
            try:
                interrupt.check()
            except Interrupted as exc:
                exc.detail = "while the local Dask cluster started, before any run"
                raise
        return client, cluster
    except BaseException:   # a stop request, or a failure to start: close what there is
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        else:
            shutil.rmtree(scratch, ignore_errors=True)
            if method is not None:
                method.__exit__(None, None, None)
        raise
