"""Running a sweep: the tasks not yet in the results file, in this process or on a Dask cluster, rows streamed.

``run_sweep(tasks, settings, out)`` opens (or resumes) the results file, skips the keys already finished, and
computes the rest:

* ``serial=True``: one after another in this process (the reference the parallel runs are tested against);
* default: on a ``dask.distributed.LocalCluster`` of worker processes, one single-threaded worker per core;
* ``scheduler="tcp://host:8786"``: on a running Dask cluster (its workers need upfc-cosim installed, the same
  version as here; the FMUs travel with the work, see :mod:`cosim.sweep.cosim_engine`);
* ``client=``: on a ``distributed.Client`` the caller already holds (tests, notebooks).

Every row is written the moment it arrives. A worker that dies takes only its current task with it; Dask reruns
that task elsewhere (a LocalCluster restarts the dead worker). A task that kills its worker again and again
(Dask's ``allowed-failures``) becomes a ``lost`` row, which a rerun retries.
"""
from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

from cosim.master.errors import CosimError
from cosim.sweep.grid import Point
from cosim.sweep.progress import Progress
from cosim.sweep.store import ResultStore
from cosim.sweep.tasks import STATUS_FAILED, STATUS_LOST, Settings, Task, default_batch, evaluate, evaluate_batch, \
    lost_row

CONNECT_TIMEOUT = 5.0
"""Seconds to reach a named scheduler and to see its first worker before giving up with an error."""


@dataclass
class SweepOutcome:
    """What a run did: rows computed now, rows skipped as already finished, failures, lost tasks, seconds."""

    path: Path
    rows: list[dict]
    computed: int = 0
    skipped: int = 0
    failed: int = 0
    lost: int = 0
    elapsed_s: float = 0.0
    workers: int = 0
    where: str = "serial"
    failures: list[dict] = field(default_factory=list)


def plan_tasks(points: Sequence[Point], sets: Sequence[str], scenarios: Sequence[str]) -> list[Task]:
    """Every (point, set, scenario), points outermost so early rows cover whole points; duplicates dropped."""
    tasks, seen = [], set()
    for point in points:
        for scenario in scenarios:
            for set_label in sets:
                task = Task(point, set_label, scenario)
                if task.key not in seen:
                    seen.add(task.key)
                    tasks.append(task)
    return tasks


def default_workers() -> int:
    """Worker processes for the local cluster: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def run_sweep(tasks: Iterable[Task], settings: Settings, out: str | Path, *, serial: bool = False,
              scheduler: str | None = None, workers: int | None = None, client=None, bundle=None,
              progress: bool = True, on_row: Callable[[dict], None] | None = None,
              flush_every: float = 5.0, batch: int | None = None) -> SweepOutcome:
    """Compute the rows of ``tasks`` missing from ``out`` and append them; see the module docstring.

    ``batch``: rows per Dask task (default :func:`~cosim.sweep.tasks.default_batch`: 1, or 8 for the linear
    monolithic engine's short rows); a worker lost mid-batch costs the batch's unfinished rows a recomputation.
    """
    tasks = list(tasks)
    start = time.perf_counter()
    with ResultStore(out, settings.as_dict(), flush_every=flush_every) as store:
        done = store.done
        todo = [t for t in tasks if t.key not in done]
        outcome = SweepOutcome(Path(out), [], skipped=len(tasks) - len(todo))
        bar = Progress(len(todo), enabled=progress)

        def record(row: dict) -> None:
            store.write(row)
            outcome.computed += 1
            if row["status"] == STATUS_FAILED:
                outcome.failed += 1
                outcome.failures.append(row)
            elif row["status"] == STATUS_LOST:
                outcome.lost += 1
                outcome.failures.append(row)
            bar.update(failed=row["status"] != "ok")
            if on_row is not None:
                on_row(row)

        try:
            if todo:
                if serial:
                    outcome.workers, outcome.where = 1, "serial"
                    for task in todo:
                        record(evaluate(task, settings, bundle))
                else:
                    _run_dask(todo, settings, bundle, record, outcome, scheduler, workers, client,
                              max(1, int(batch or default_batch(settings))))
        finally:
            bar.close()
        wanted = {t.key for t in tasks}
        outcome.rows = [r for k, r in store.rows.items() if k in wanted]
    outcome.elapsed_s = time.perf_counter() - start
    return outcome


# ---------------------------------------------------------------------------------------------------------------
# Dask
# ---------------------------------------------------------------------------------------------------------------

def _quiet_dask() -> None:
    for name in ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.worker"):
        logging.getLogger(name).setLevel(logging.ERROR)


def connect(scheduler: str | None = None, workers: int | None = None):
    """(client, cluster-or-None): a client of the named scheduler, or of a new LocalCluster of ``workers``
    single-threaded processes. An unreachable scheduler is a one-line error after :data:`CONNECT_TIMEOUT` s."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise CosimError("sweeps on Dask need dask[distributed]: pip install 'upfc-cosim[sweep]'"
                         " (or run with --serial)") from None
    _quiet_dask()
    if scheduler:
        if "://" not in scheduler and ":" not in scheduler:
            raise CosimError(f"--scheduler {scheduler!r}: expected an address such as tcp://host:8786")
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise CosimError(f"cannot reach the Dask scheduler at {scheduler} within {CONNECT_TIMEOUT:g} s "
                             f"({type(exc).__name__}); is it running?") from None
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT)
        except (TimeoutError, OSError):
            client.close()
            raise CosimError(f"the Dask scheduler at {scheduler} has no workers (waited {CONNECT_TIMEOUT:g} s)") \
                from None
        return client, None
    n = workers or default_workers()
    if n < 1:
        raise CosimError(f"--workers {n}: expected at least 1 (or --serial)")
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=logging.ERROR)
    return Client(cluster, set_as_default=False), cluster


def probe_workers(client) -> dict:
    """Check that every worker can import this version of upfc-cosim; returns {worker address: version}."""
    from cosim.sweep.tasks import worker_version

    try:
        versions = client.run(worker_version)
    except Exception as exc:
        raise CosimError(f"the Dask workers cannot run upfc-cosim ({type(exc).__name__}: {exc}); install "
                         f"upfc-cosim[sweep] on every worker machine") from None
    here = worker_version()
    wrong = {addr: v for addr, v in versions.items() if v != here}
    if wrong:
        addr, v = next(iter(wrong.items()))
        raise CosimError(f"worker {addr} runs upfc-cosim {v}, this client {here}: install the same version on "
                         f"every worker")
    return versions


def _run_dask(todo, settings, bundle, record, outcome, scheduler, workers, client, batch) -> None:
    from distributed import as_completed

    own_client = client is None
    cluster = None
    if own_client:
        client, cluster = connect(scheduler, workers)
    try:
        probe_workers(client)
        outcome.workers = len(client.scheduler_info().get("workers", {}))
        outcome.where = scheduler or ("local cluster" if cluster is not None else "client")
        shipped = client.scatter(bundle, broadcast=True, hash=False) if bundle is not None else None
        futures = {}
        for i in range(0, len(todo), batch):
            chunk = todo[i:i + batch]
            if batch == 1:
                fut = client.submit(evaluate, chunk[0], settings, shipped, pure=False)
            else:
                fut = client.submit(evaluate_batch, chunk, settings, shipped, pure=False)
            futures[fut] = chunk
        try:
            for fut in as_completed(list(futures), loop=client.loop):
                chunk = futures.pop(fut)
                try:
                    rows = fut.result()
                    rows = [rows] if batch == 1 else rows
                except Exception as exc:        # KilledWorker, a lost scheduler: the point itself is not to blame
                    reason = f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:500]
                    rows = [lost_row(task, reason) for task in chunk]
                for row in rows:
                    record(row)
        finally:
            for fut in futures:
                fut.cancel()
    finally:
        if own_client:
            client.close()
            if cluster is not None:
                cluster.close()
