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
(Dask's ``allowed-failures``) becomes a ``lost`` row, which a rerun retries; so does an ``error`` row, an internal
error of upfc-cosim rather than the point's verdict (:data:`~cosim.sweep.tasks.STATUS_ERROR`). Settings that no
point could run (an unknown scenario, more than :data:`~cosim.sweep.steps.MAX_STEPS` steps per run) are a
one-line :class:`~cosim.master.errors.CosimError` before the results file is opened.

Ctrl-C / SIGTERM (``interrupt``, a :class:`cosim.master.interrupts.Interrupt`): the serial loop stops the point at its
next step; on Dask the client cancels what is left and tells its local workers (signal forwarded) to stop
their points. Either way no row is stored for an unfinished point, every finished row is kept, and
:class:`~cosim.master.errors.Interrupted` is raised; a rerun resumes.
"""
from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

from cosim.master.errors import CosimError, Interrupted
from cosim.master.interrupts import Interrupt, forward
from cosim.sweep.grid import Point, check_plan_size
from cosim.sweep.progress import Progress
from cosim.sweep.store import ResultStore
from cosim.sweep.tasks import STATUS_ERROR, STATUS_FAILED, STATUS_LOST, Settings, Task, default_batch, evaluate, \
    evaluate_batch, lost_row, scenario_case

CONNECT_TIMEOUT = 5.0
"""Seconds to reach a named scheduler and to see its first worker before giving up with an error."""


@dataclass
class SweepOutcome:
    """What a run did: rows computed now, rows skipped as already finished, failures, lost tasks, internal
    errors, seconds."""

    path: Path
    rows: list[dict]
    computed: int = 0
    skipped: int = 0
    failed: int = 0
    lost: int = 0
    errors: int = 0
    elapsed_s: float = 0.0
    workers: int = 0
    where: str = "serial"
    failures: list[dict] = field(default_factory=list)


def plan_tasks(points: Sequence[Point], sets: Sequence[str], scenarios: Sequence[str]) -> list[Task]:
    """Every (point, set, scenario), points outermost so early rows cover whole points; duplicates dropped. More
    than :data:`~cosim.sweep.grid.MAX_RUNS` runs are a one-line error, before any is planned."""
    check_plan_size(len(points), len(sets), len(scenarios))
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


WORKERS_PER_CORE = 4
"""Most local worker processes per core (:func:`default_workers`). A worker is a process of its own (about 75 MB
with the native FMUs loaded, more with the Python kind) and the points are CPU-bound, so workers beyond the cores
only share them; 1000 workers on 2 cores brought the machine to a load of 80 and Dask to hundreds of tracebacks."""


def check_workers(workers: int | None) -> None:
    """Raise a one-line :class:`CosimError` unless ``workers`` is None (one per core) or 1 to
    :data:`WORKERS_PER_CORE` x the cores (``--workers``)."""
    if workers is None:
        return
    cores = default_workers()
    if workers < 1:
        raise CosimError(f"--workers {workers}: expected at least 1 (or --serial)")
    if workers > WORKERS_PER_CORE * cores:
        raise CosimError(f"--workers {workers}: expected at most {WORKERS_PER_CORE * cores} ({WORKERS_PER_CORE} per "
                         f"core, {cores} cores here): a worker is a process of its own and the points are CPU-bound, "
                         f"so more only share the cores")


def run_sweep(tasks: Iterable[Task], settings: Settings, out: str | Path, *, serial: bool = False,
              scheduler: str | None = None, workers: int | None = None, client=None, bundle=None,
              progress: bool = True, on_row: Callable[[dict], None] | None = None,
              flush_every: float = 5.0, batch: int | None = None, interrupt: Interrupt | None = None) -> SweepOutcome:
    """Compute the rows of ``tasks`` missing from ``out`` and append them; see the module docstring.

    ``batch``: rows per Dask task (default :func:`~cosim.sweep.tasks.default_batch`: 1, or 8 for the linear
    monolithic engine's short rows); a worker lost mid-batch costs the batch's unfinished rows a recomputation.
    """
    tasks = list(tasks)
    for label in dict.fromkeys(t.scenario for t in tasks):
        scenario_case(label, settings)      # settings no point could run: one error now, not a row per point
    interrupt = interrupt if interrupt is not None else Interrupt(raises=False)   # never requested
    start = time.perf_counter()
    with interrupt.deferred(), ResultStore(out, settings.as_dict(), flush_every=flush_every) as store:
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
            elif row["status"] == STATUS_ERROR:
                outcome.errors += 1
                outcome.failures.append(row)
            bar.update(failed=row["status"] != "ok")
            if on_row is not None:
                on_row(row)

        try:
            if todo:
                if serial:
                    outcome.workers, outcome.where = 1, "serial"
                    for task in todo:
                        interrupt.check()
                        record(evaluate(task, settings, bundle, interrupt))
                else:
                    _run_dask(todo, settings, bundle, record, outcome, scheduler, workers, client,
                              max(1, int(batch or default_batch(settings))), interrupt)
                interrupt.check()
        except Interrupted as exc:
            exc.detail = (f"{outcome.computed} new rows kept in {out}, unfinished runs not stored: rerun the same "
                          f"command to resume")
            raise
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


def connect(scheduler: str | None = None, workers: int | None = None, interrupt: Interrupt | None = None):
    """(client, cluster-or-None): a client of the named scheduler, or of a new LocalCluster of ``workers``
    single-threaded processes (:func:`cosim.sweep.local_cluster.start`: a stop request while it starts is
    honoured once it is up, nothing is left in ``$TMPDIR``). An unreachable scheduler is a one-line error after
    :data:`CONNECT_TIMEOUT` s."""
    try:
        from distributed import Client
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
    check_workers(workers)
    n = workers or default_workers()
    from cosim.sweep import local_cluster

    return local_cluster.start(n, interrupt)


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


def _run_dask(todo, settings, bundle, record, outcome, scheduler, workers, client, batch, interrupt) -> None:
    from distributed import as_completed

    own_client = client is None
    cluster = None
    if own_client:
        client, cluster = connect(scheduler, workers, interrupt)
    try:
        probe_workers(client)
        outcome.workers = len(client.scheduler_info().get("workers", {}))
        outcome.where = scheduler or ("local cluster" if cluster is not None else "client")
        shipped = client.scatter(bundle, broadcast=True, hash=False) if bundle is not None else None
        futures = {}
        for i in range(0, len(todo), batch):
            chunk = todo[i:i + batch]
            futures[client.submit(evaluate_batch, chunk, settings, shipped, pure=False)] = chunk
        try:
            arrivals = as_completed(list(futures), loop=client.loop)
            while futures:
                finished = arrivals.next_batch(block=False)
                if not finished:
                    time.sleep(0.05)   # poll, so that a stop request is seen within 0.05 s
                if interrupt.requested:
                    _stop_local_workers(client, interrupt.signum)
                    interrupt.check()
                for fut in finished:
                    chunk = futures.pop(fut)
                    try:
                        rows = fut.result()
                    except Exception as exc:    # KilledWorker, a lost scheduler: the point itself is not to blame
                        reason = f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:500]
                        rows = [lost_row(task, reason) for task in chunk]
                    if len(rows) < len(chunk):  # its worker was stopped by a signal of its own: retried by a rerun
                        interrupt.check()       # ... unless this sweep is stopping too: then no row at all
                        rows += [lost_row(task, "its worker was stopped by a signal") for task in chunk[len(rows):]]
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


def _stop_local_workers(client, signum: int) -> None:
    """Forward a stop signal to the workers that are children of this process and record it (their running
    points then end at their next step); workers elsewhere only lose their cancelled tasks."""
    import multiprocessing

    children = {p.pid for p in multiprocessing.active_children()}
    if not children:
        return
    from cosim.sweep.worker_signals import interruptible_pid

    try:
        pids = client.run(interruptible_pid, wait=True)
    except Exception:  # noqa: BLE001 - stopping anyway; the cluster's close ends them
        return
    forward(signum, [pid for pid in pids.values() if pid in children])
