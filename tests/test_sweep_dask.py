"""Sweeps on a dask.distributed LocalCluster: same rows as serial, a killed worker loses nothing, bad schedulers."""
from __future__ import annotations

import os
import signal
import socket
import time

import pytest

from cosim.master.errors import CosimError
from cosim.study.metrics import SUMMARY_KEYS
from cosim.sweep import Point, Settings, grid_points, plan_tasks, read_results, run_sweep
from cosim.sweep.runner import connect

distributed = pytest.importorskip("distributed")

LINEAR = Settings(engine="monolithic", model="linear", step=1e-3, stop=6.0)
COMPARED = ("point_id", "P", "Q", "Vt", "scale_M", "scale_x_tl", "set", "scenario", *SUMMARY_KEYS, "status", "error")


def _warm(settings):
    """Import the engine on a worker (the first import of python-control takes seconds) and say who we are."""
    from cosim.sweep.engines import get_evaluator

    get_evaluator(settings).slots("pi")
    return os.getpid()


@pytest.fixture(scope="module")
def client():
    c, cluster = connect(workers=2)
    c.run(_warm, LINEAR)
    yield c
    c.close()
    cluster.close()


def _mixed_tasks():
    pts = grid_points(2, 2) + [Point(0.9, 0.2, scales={"M": 1.1, "x_tl": 0.95}), Point(6.0, 3.0)]   # last: fails
    return plan_tasks(pts, ["pi", "published"], ["pe2-step"])


def test_cluster_rows_equal_serial_rows_bit_for_bit(tmp_path, client):
    tasks = _mixed_tasks()
    serial = run_sweep(tasks, LINEAR, tmp_path / "serial.parquet", serial=True, progress=False)
    dask = run_sweep(tasks, LINEAR, tmp_path / "dask.parquet", client=client, progress=False)
    assert serial.computed == dask.computed == len(tasks) == 12 and dask.failed == serial.failed == 2
    a = {(r["point_id"], r["set"]): tuple(r[c] for c in COMPARED) for r in read_results(tmp_path / "serial.parquet")[1]}
    b = {(r["point_id"], r["set"]): tuple(r[c] for c in COMPARED) for r in read_results(tmp_path / "dask.parquet")[1]}
    assert a == b
    workers = {r["worker"] for r in dask.rows}
    assert len(workers) == 2 and f"{socket.gethostname()}:{os.getpid()}" not in workers   # really elsewhere


@pytest.mark.parametrize("batch", [1, 3])
def test_a_worker_killed_mid_sweep_loses_no_finished_row(tmp_path, client, batch):
    pids = client.run(os.getpid)
    tasks = plan_tasks(grid_points(4, 3), ["pi"], ["pe2-step"])          # 12 rows of ~0.1 s each
    out = tmp_path / "s.csv"
    before_kill: list[dict] = []
    killed = []

    def on_row(row):
        if not killed:
            before_kill.append(dict(row))
        if len(before_kill) == 3 and not killed:
            victim = next(pid for pid in pids.values() if row["worker"].endswith(f":{pid}"))
            os.kill(victim, signal.SIGKILL)                               # it is busy with its next row
            killed.append(victim)

    started = time.time()
    outcome = run_sweep(tasks, LINEAR, out, client=client, progress=False, on_row=on_row, batch=batch)
    removed = [e for t, e in client.get_events("all") if t >= started and e.get("action") == "remove-worker"]
    assert any(e["processing-tasks"] for e in removed)                   # it died with a row in progress
    assert killed and outcome.computed == 12 and outcome.lost == 0 and outcome.failed == 0
    _, rows = read_results(out)
    assert len(rows) == 12 and {r["point_id"] for r in rows} == {t.point.id for t in tasks}
    final = {r["point_id"]: r for r in rows}
    for r in before_kill:
        assert final[r["point_id"]] == r                                  # kept as written
    assert any(r["worker"].endswith(f":{killed[0]}") for r in rows)       # it did work before it died
    client.wait_for_workers(2, timeout=60)                               # the nanny brought it back
    client.run(_warm, LINEAR)
    rerun = run_sweep(tasks, LINEAR, out, client=client, progress=False)
    assert (rerun.computed, rerun.skipped) == (0, 12)


def test_scheduler_without_workers_and_bad_addresses():
    from distributed import LocalCluster

    with pytest.raises(CosimError, match="expected an address"):
        connect(scheduler="nowhere")
    with LocalCluster(n_workers=0, processes=False, dashboard_address=None) as empty:
        start = time.monotonic()
        with pytest.raises(CosimError, match="has no workers"):
            connect(scheduler=empty.scheduler_address)
        assert time.monotonic() - start < 10.0


def test_named_scheduler_runs_the_sweep(tmp_path, client):
    out = tmp_path / "s.parquet"
    tasks = plan_tasks(grid_points(1, 2), ["pi"], ["pe2-step"])
    outcome = run_sweep(tasks, LINEAR, out, scheduler=client.scheduler.address, progress=False)
    assert outcome.computed == 2 and outcome.where == client.scheduler.address and outcome.workers == 2


def test_cli_unreachable_scheduler_fails_in_one_line_within_10_s(tmp_path, capsys):
    """Through the command, so it also covers connect()'s CosimError (the CLI's one line is its message); one
    test, not two, because each waits out the same connect timeout (5 s)."""
    from cosim.cli import main

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    start = time.monotonic()
    rc = main(["sweep", "--scheduler", f"tcp://127.0.0.1:{port}", "--grid", "2x2", "--out",
               str(tmp_path / "s.parquet"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and time.monotonic() - start < 10.0
    assert err[-1].startswith(f"upfc-cosim sweep: error: cannot reach the Dask scheduler at tcp://127.0.0.1:{port}")
    assert not (tmp_path / "s.parquet").exists()


def _heartbeat_log_passes() -> dict:
    """On a worker: which of two records its 'distributed.worker' logger lets through."""
    import logging

    from cosim.sweep.worker_signals import HEARTBEAT_FAILED

    log = logging.getLogger("distributed.worker")
    records = {name: logging.LogRecord("distributed.worker", logging.ERROR, __file__, 1, msg, None, None)
               for name, msg in (("heartbeat", f"{HEARTBEAT_FAILED}."), ("other", "Compute Failed"))}
    return {name: bool(log.filter(record)) for name, record in records.items()}


def test_the_sweeps_workers_print_no_heartbeat_traceback_while_the_cluster_closes(client):
    """A heartbeat in flight while the cluster closes found the scheduler's connection gone and printed a 30-line
    traceback after a finished sweep (docs/sweep.md's example, about one run in ten on 2 busy cores): the sweep's
    own workers drop that one message, and only that one."""
    for passes in client.run(_heartbeat_log_passes).values():
        assert passes == {"heartbeat": False, "other": True}


def test_the_local_cluster_warns_nothing_when_port_8787_is_taken():
    """F20's noise: with another cluster on the machine (port 8787 taken), Dask's scheduler warned in four lines
    that it hosts its HTTP server elsewhere; the sweep's cluster asks for a free local port from the start."""
    import warnings

    holder = socket.socket()
    try:
        holder.bind(("", 8787))
        holder.listen()
    except OSError:
        pass                            # already taken by another process: the situation itself
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            c, cluster = connect(workers=1)
            c.close()
            cluster.close()
    finally:
        holder.close()
    assert [str(w.message) for w in caught if "8787" in str(w.message)] == []
