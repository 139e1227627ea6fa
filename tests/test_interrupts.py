"""Ctrl-C (SIGINT) and SIGTERM through the installed ``upfc-cosim`` command: exit 130 with one line, no row for an
unfinished point, finished rows kept, a rerun resumes; an interrupted re-run of ``run`` leaves the earlier complete
results as they were.

"Mid-run" is detected from structured evidence, never a fixed sleep: the sweep's first progress line (one row
finished, the next one running), or the plant FMU's shared library mapped into the process (or into every worker
process) that steps it. Runs are made long (--stop) so that they are surely still going when the signal lands;
each test ends within seconds of it.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest

from cosim.sweep.store import read_results

COMMAND = str(Path(sys.executable).with_name("upfc-cosim"))
WAIT = 90.0  # s: bound on reaching "mid-run" (FMU loading, a Dask cluster starting on a loaded 2-core machine)


class Command:
    """The installed command in a subprocess, stderr read line by line as it comes."""

    def __init__(self, *args: str, env: dict | None = None, **popen):
        # its own process group, as a terminal's foreground job: stop(group=True) is what Ctrl-C there does
        self.proc = subprocess.Popen([COMMAND, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     start_new_session=True, env=env, **popen)
        self.lines: list[str] = []
        self.out: list[str] = []
        self._reader = threading.Thread(target=self._read, args=(self.proc.stderr, self.lines), daemon=True)
        self._reader.start()
        threading.Thread(target=self._read, args=(self.proc.stdout, self.out), daemon=True).start()

    @staticmethod
    def _read(stream, lines) -> None:
        for line in stream:
            lines.append(line)

    def wait_for(self, ready) -> int:
        """Wait until ``ready()`` is true (the process still running); returns how many stderr lines came first."""
        deadline = time.monotonic() + WAIT
        while not ready():
            assert self.proc.poll() is None, f"ended before it was mid-run: {''.join(self.lines)[-2000:]}"
            assert time.monotonic() < deadline, "not mid-run in time"
            time.sleep(0.02)
        return len(self.lines)

    def stop(self, signum: int, seen: int, group: bool = False, times: int = 3) -> tuple[int, list[str]]:
        """Send ``signum`` ``times`` times 20 ms apart (an impatient user; each one lands somewhere else: in an
        FMU's Python code, in the master, in the clean-up) to the command, or with ``group`` to it and all its
        workers as Ctrl-C in a terminal does; returns the exit code and the stderr lines after the first ``seen``."""
        for k in range(times):
            if k:
                time.sleep(0.02)
            if self.proc.poll() is not None:
                break
            if group:
                os.killpg(self.proc.pid, signum)
            else:
                self.proc.send_signal(signum)
        self.proc.wait(timeout=60)
        self._reader.join(timeout=10)
        return self.proc.returncode, self.lines[seen:]


def _one_line_no_traceback(cmd: Command, after: list[str]) -> None:
    assert "Traceback" not in "".join(cmd.lines), "".join(cmd.lines)[-3000:]
    assert len([line for line in after if line.strip()]) == 1, after


def _maps_plant(pid: int) -> bool:
    """Whether the process has loaded the plant FMU's binary (it is initializing or stepping)."""
    try:
        return any(m.path.endswith("upfc_plant.so") for m in psutil.Process(pid).memory_maps())
    except (psutil.NoSuchProcess, psutil.AccessDenied):
        return False


def _progress_line(cmd: Command):
    return lambda: any(line.startswith("sweep [") for line in cmd.lines)


# --------------------------------------------------------------------------------------------------------------
# sweep
# --------------------------------------------------------------------------------------------------------------

def _sweep_args(fmus: Path, out: Path, *extra: str) -> list[str]:
    # 3 points of 20 s at 5 ms: about 1 s each here, so the signal lands inside the second point
    return ["sweep", "--grid", "3x1", "--set", "pi", "--stop", "20", "--no-maps", "--fmus", str(fmus),
            "--out", str(out), *extra]


def _assert_finished_rows_only(out: Path, total: int) -> int:
    _, rows = read_results(out)
    assert rows, "the row finished before the signal was lost"
    assert len(rows) < total, "the sweep was not interrupted"
    assert all(r["status"] == "ok" for r in rows), [(r["status"], r["error"]) for r in rows]
    assert all(r["IAE_Pe2"] is not None and r["IAE_Pe2"] > 0 for r in rows)   # complete rows, indices computed
    return len(rows)


@pytest.mark.parametrize("mode", ["serial", "dask"])
def test_an_interrupted_sweep_keeps_finished_rows_only_and_a_rerun_completes_it(built_fmus, tmp_path, mode):
    out = tmp_path / "sweep.parquet"
    extra = ("--serial",) if mode == "serial" else ("--workers", "2")
    tmpdir = tmp_path / "tmpdir"
    tmpdir.mkdir()
    cmd = Command(*_sweep_args(built_fmus, out, *extra), env=dict(os.environ, TMPDIR=str(tmpdir)))
    seen = cmd.wait_for(_progress_line(cmd))            # one row stored, the next point(s) running
    # serial: the signal to the command alone; Dask: to its process group, so the workers get it too
    code, after = cmd.stop(signal.SIGINT, seen, group=mode == "dask")
    assert code == 130
    _one_line_no_traceback(cmd, after)
    kept = _assert_finished_rows_only(out, 3)
    assert not out.with_name(out.name + ".journal").exists()   # closed cleanly: every kept row is in the file
    assert os.listdir(tmpdir) == []                            # nothing staged there (the unzip cache has it)

    rerun = subprocess.run([COMMAND, *_sweep_args(built_fmus, out, "--serial", "--no-progress")],
                           capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    _, rows = read_results(out)
    assert len(rows) == 3 and all(r["status"] == "ok" for r in rows)
    assert len({r["point_id"] for r in rows}) == 3 and kept < 3


def _descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _starting_workers(pid: int) -> bool:
    """Whether the command has begun starting its Dask cluster: a process of multiprocessing's (the fork server or
    resource tracker the cluster's start-up launches first, or a spawned worker) is among its descendants."""
    def cmdline(p):
        try:
            return " ".join(p.cmdline())
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            return ""
    return any("from multiprocessing." in cmdline(p) for p in _descendants(pid))


@pytest.mark.parametrize("group", [True, False], ids=["process-group", "process"])
def test_ctrl_c_while_the_dask_cluster_starts_stops_the_sweep(built_fmus, tmp_path, group):
    """SIGINT as soon as the cluster's start-up has launched its first process, long before the workers are up:
    exit 130 with one line, no traceback (the workers, which get a terminal's Ctrl-C too, ignore it while they
    start), no results file (no run began), no process and nothing in $TMPDIR left behind."""
    tmpdir = tmp_path / "tmpdir"
    tmpdir.mkdir()
    out = tmp_path / "sweep.parquet"
    cmd = Command(*_sweep_args(built_fmus, out, "--workers", "2"), env=dict(os.environ, TMPDIR=str(tmpdir)))
    seen = cmd.wait_for(lambda: _starting_workers(cmd.proc.pid))
    code, after = cmd.stop(signal.SIGINT, seen, group=group)
    assert code == 130
    _one_line_no_traceback(cmd, after)
    assert not any(line.startswith("sweep [") for line in cmd.lines)   # no point had finished
    assert not out.exists()
    assert psutil.wait_procs(_with_tmpdir(tmpdir), timeout=30)[1] == []   # workers and fork server are gone
    assert os.listdir(tmpdir) == []


def _with_tmpdir(tmpdir: Path) -> list[psutil.Process]:
    """Every process whose environment has ``TMPDIR=tmpdir``: the command's, whoever started them."""
    found = []
    for p in psutil.process_iter():
        try:
            if p.environ().get("TMPDIR") == str(tmpdir):
                found.append(p)
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            pass
    return found


# --------------------------------------------------------------------------------------------------------------
# run
# --------------------------------------------------------------------------------------------------------------

def _run_args(fmus: Path, out: Path, sets, stop: str) -> list[str]:
    args = ["run", "--no-plot", "--fmu-dir", str(fmus), "--out", str(out), "--stop", stop]
    for s in sets:
        args += ["--set", s]
    return args


def _snapshot(folder: Path) -> dict[str, bytes]:
    """The results of a run folder: every CSV and summary.json, by name (the SSP files are inputs it rewrites)."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.suffix == ".csv" or p.name == "summary.json"}


@pytest.mark.parametrize("sets, signum", [(("pi",), signal.SIGINT), (("pi",), signal.SIGTERM),
                                          (("pi", "published"), signal.SIGINT)],
                         ids=["one-set-SIGINT", "one-set-SIGTERM", "two-sets-SIGINT"])
def test_an_interrupted_rerun_leaves_the_complete_run_intact(built_fmus, tmp_path, sets, signum):
    out = tmp_path / "latest"
    first = subprocess.run([COMMAND, *_run_args(built_fmus, out, sets, "1.5")], capture_output=True, text=True,
                           timeout=120)
    assert first.returncode == 0, first.stderr[-2000:]
    before = _snapshot(out)
    assert "summary.json" in before and len(before) == 1 + len(sets)

    cmd = Command(*_run_args(built_fmus, out, sets, "200"))   # 200 s: 15 s or more of stepping per set
    if len(sets) == 1:
        ready = lambda: _maps_plant(cmd.proc.pid)                           # noqa: E731
    else:  # both sets in their worker processes
        def ready():
            children = psutil.Process(cmd.proc.pid).children()
            return len(children) == len(sets) and all(_maps_plant(c.pid) for c in children)
    seen = cmd.wait_for(ready)   # the parent alone gets the signal: it must tell its workers
    children = psutil.Process(cmd.proc.pid).children()
    code, after = cmd.stop(signum, seen)
    assert code == 130
    _one_line_no_traceback(cmd, after)
    assert _snapshot(out) == before        # nothing of the unfinished run is written over the complete one
    gone = psutil.wait_procs(children, timeout=10)[1]
    assert not gone, "worker processes outlived the interrupted command"


def _two_set_rerun(fmus, tmp_path, stop="200", **popen):
    """A complete two-set run in ``latest``, then a long rerun into it (``stop`` s of simulated time) with both
    workers mid-run: (folder, its complete results, the rerun, its two worker processes)."""
    sets = ("pi", "published")
    out = tmp_path / "latest"
    first = subprocess.run([COMMAND, *_run_args(fmus, out, sets, "1.5")], capture_output=True, text=True,
                           timeout=120)
    assert first.returncode == 0, first.stderr[-2000:]
    before = _snapshot(out)
    cmd = Command(*_run_args(fmus, out, sets, stop), **popen)

    def ready():
        children = psutil.Process(cmd.proc.pid).children()
        return len(children) == 2 and all(_maps_plant(c.pid) for c in children)
    seen = cmd.wait_for(ready)
    return out, before, cmd, seen, psutil.Process(cmd.proc.pid).children()


# The kind matters only for where the signal lands (in a Python FMU's code or in C); the other set then runs to
# its end, so the long stop times are paid in full: the native FMUs step 60 s of simulated time in about 2 s (the
# signal lands within 0.1 s of both workers' plants being loaded), the Python ones 200 s in about 40 s (-m slow).
WORKER_SIGNAL_CASES = [pytest.param("native", "60", signum, id=f"native-{signum.name}")
                       for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)] + \
                      [pytest.param("python", "200", signal.SIGINT, id="python-SIGINT", marks=pytest.mark.slow)]


@pytest.mark.parametrize("kind, stop, signum", WORKER_SIGNAL_CASES)
def test_a_signal_to_one_sets_worker_loses_that_set_alone_and_keeps_the_earlier_run(request, tmp_path, kind, stop,
                                                                                     signum):
    """SIGINT/SIGTERM to one worker was a TypeError traceback (F13); SIGKILL lost both sets and the earlier run
    (F14). Now: exit 2, one error line naming the lost set, the earlier complete run as it was, and the other
    set's complete results in a dated sibling folder."""
    fmus = request.getfixturevalue("native_fmus" if kind == "native" else "built_fmus")
    out, before, cmd, seen, workers = _two_set_rerun(fmus, tmp_path, stop)
    os.kill(workers[0].pid, signum)
    code = cmd.proc.wait(timeout=600)         # the other set runs to its end
    cmd._reader.join(timeout=10)
    errors = [line for line in cmd.lines[seen:] if line.startswith("upfc-cosim run: error:")]
    assert code == 2 and len(errors) == 1, "".join(cmd.lines)[-3000:]
    assert "Traceback" not in "".join(cmd.lines)
    assert _snapshot(out) == before
    kept = [p for p in tmp_path.iterdir() if p.name != "latest"]
    assert len(kept) == 1 and kept[0].name.startswith("latest-")
    summary = __import__("json").loads((kept[0] / "summary.json").read_text())
    done = [label for label in ("pi", "published") if label in summary]
    assert len(done) == 1 and f"set {({'pi', 'published'} - set(done)).pop()}:" in errors[0]
    results = (kept[0] / f"results-{done[0]}.csv").read_text().splitlines()
    assert float(results[-1].split(",")[0]) == float(stop)               # complete


def test_a_rerun_whose_workers_all_die_leaves_the_earlier_run_and_nothing_else(native_fmus, tmp_path):
    out, before, cmd, seen, workers = _two_set_rerun(native_fmus, tmp_path)
    for worker in workers:
        os.kill(worker.pid, signal.SIGKILL)
    code = cmd.proc.wait(timeout=60)
    cmd._reader.join(timeout=10)
    errors = [line for line in cmd.lines[seen:] if line.startswith("upfc-cosim run: error:")]
    assert code == 2 and len(errors) == 1 and "Traceback" not in "".join(cmd.lines)
    assert _snapshot(out) == before and sorted(p.name for p in tmp_path.iterdir()) == ["latest"]


def test_a_background_run_ignores_sigint_in_its_workers_as_it_does_itself(built_fmus, tmp_path):
    """A shell's background job ignores SIGINT; a SIGINT to its whole process group used to stop the workers
    (they installed their own handler) while the parent ran on, then a TypeError traceback (F13)."""
    ignore = lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)        # noqa: E731
    sets = ("pi", "published")
    out = tmp_path / "latest"
    cmd = Command(*_run_args(built_fmus, out, sets, "8"), preexec_fn=ignore)

    def ready():
        children = psutil.Process(cmd.proc.pid).children()
        return len(children) == 2 and all(_maps_plant(c.pid) for c in children)
    cmd.wait_for(ready)
    os.killpg(cmd.proc.pid, signal.SIGINT)
    assert cmd.proc.wait(timeout=300) == 0, "".join(cmd.lines)[-3000:]
    assert {"results-pi.csv", "results-published.csv", "summary.json"} <= set(_snapshot(out))


# --------------------------------------------------------------------------------------------------------------
# report: its runs on one worker process per core
# --------------------------------------------------------------------------------------------------------------

def _report(fmus: Path, out: Path) -> Command:
    # pi only, the three quick cases at 60 s, no loop table: 3 references and 3 runs of 1 s or more each here,
    # so once the first has ended (its progress line) both workers are mid-run
    return Command("report", "--quick", "--set", "pi", "--stop", "60", "--no-loops", "--fmu-dir", str(fmus),
                   "--out", str(out))


TWO_CORES = pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="the report runs in its own process on one core")


def _first_run_ended(cmd: Command):
    return lambda: any(line.startswith("report: [") for line in cmd.lines) and \
        len(psutil.Process(cmd.proc.pid).children()) == 2


@TWO_CORES
@pytest.mark.parametrize("signum, group", [(signal.SIGINT, True), (signal.SIGINT, False), (signal.SIGTERM, False)],
                         ids=["ctrl-c-process-group", "SIGINT-process", "SIGTERM-process"])
def test_an_interrupted_report_stops_its_workers_and_writes_nothing(native_fmus, tmp_path, signum, group):
    """The signal to the command's process group, as Ctrl-C in a terminal, or to the command alone (it forwards
    it to its workers): exit 130, one line, no report folder and no worker left."""
    out = tmp_path / "report"
    cmd = _report(native_fmus, out)
    seen = cmd.wait_for(_first_run_ended(cmd))
    workers = psutil.Process(cmd.proc.pid).children()
    code, after = cmd.stop(signum, seen, group=group)
    assert code == 130, "".join(cmd.lines)[-3000:]
    _one_line_no_traceback(cmd, after)
    assert "interrupted" in after[-1] and not out.exists() and list(tmp_path.iterdir()) == []
    assert psutil.wait_procs(workers, timeout=10)[1] == [], "worker processes outlived the interrupted report"


@TWO_CORES
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL])
def test_a_signal_to_one_report_worker_ends_the_report_with_one_line_and_writes_nothing(native_fmus, tmp_path,
                                                                                       signum):
    """A worker stopped by a signal of its own (SIGTERM: it stops its run at the next step; SIGKILL: it dies):
    the report cannot be complete, so it ends with one error line naming the run, exit 2, nothing written."""
    out = tmp_path / "report"
    cmd = _report(native_fmus, out)
    seen = cmd.wait_for(_first_run_ended(cmd))
    workers = psutil.Process(cmd.proc.pid).children()
    os.kill(workers[0].pid, signum)
    code = cmd.proc.wait(timeout=120)
    cmd._reader.join(timeout=10)
    errors = [line for line in cmd.lines[seen:] if line.startswith("upfc-cosim report: error:")]
    assert code == 2 and len(errors) == 1, "".join(cmd.lines)[-3000:]
    assert "Traceback" not in "".join(cmd.lines)
    assert ("stopped by SIGTERM" if signum == signal.SIGTERM else "ended abnormally") in errors[0]
    assert not out.exists() and list(tmp_path.iterdir()) == []
    assert psutil.wait_procs(workers, timeout=10)[1] == []


@TWO_CORES
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the workers follow their parent on Linux only")
def test_the_report_workers_end_with_a_report_killed_by_sigkill(native_fmus, tmp_path):
    """kill -9 of the command leaves it no chance to stop its workers: they ended with it (before, they stayed
    idle for good and ignored SIGTERM)."""
    cmd = _report(native_fmus, tmp_path / "report")
    cmd.wait_for(_first_run_ended(cmd))
    workers = psutil.Process(cmd.proc.pid).children()
    assert workers
    cmd.proc.kill()
    cmd.proc.wait(timeout=10)
    assert psutil.wait_procs(workers, timeout=10)[1] == [], "worker processes outlived the killed report"


# --------------------------------------------------------------------------------------------------------------
# the master, in this process
# --------------------------------------------------------------------------------------------------------------

def test_a_signal_during_a_run_ends_it_at_a_step_boundary_with_its_time(built_fmus):
    """SIGINT sent to this process at step 100 of a pi-set run (its handler the Interrupt, as the CLI installs it):
    the run ends with Interrupted, not a CosimError from an FMU that caught a KeyboardInterrupt; its time is the
    last complete step, which is where the recorder's samples end."""
    from cosim.master.algorithms import make_algorithm
    from cosim.master.errors import Interrupted
    from cosim.master.execution import Execution
    from cosim.master.interrupts import Interrupt, install
    from cosim.master.observers import Observer, TimeSeriesRecorder
    from cosim.master.ssp import read_system

    class SignalAt(Observer):
        def step_complete(self, n):
            if n == 100:
                os.kill(os.getpid(), signal.SIGINT)

    interrupt = Interrupt()
    restore = install(interrupt)
    recorder = TimeSeriesRecorder(["plant.dPe2"])
    try:
        with Execution(read_system(built_fmus / "pi.ssp"), observe=["plant.dPe2"], interrupt=interrupt) as ex:
            with pytest.raises(Interrupted) as caught:
                ex.run(make_algorithm("gauss-seidel"), step=1e-3, stop=16.0, observers=[SignalAt(), recorder])
            steps_done = ex.step_count
    finally:
        restore()
    series = recorder.series()
    # the handler runs within a few bytecodes of os.kill: at this step's boundary or inside the next step's calls
    assert steps_done in (100, 101)
    assert caught.value.time == pytest.approx(steps_done * 1e-3, abs=1e-12)   # exact decimal clock, 1 ns grid
    assert not series.complete and series.time[-1] == caught.value.time
    assert caught.value.signum == signal.SIGINT


@pytest.mark.parametrize("model", ["nonlinear", "linear"])
def test_a_signal_stops_the_monolithic_engine_within_a_second_with_its_time(model):
    """F10: the monolithic engine said no time and (with huge arrays) reacted only after tens of seconds. A
    SIGTERM 1 s into a long solve (its handler the Interrupt, as the CLI installs it) ends it within a second of
    wall time with Interrupted carrying the model time reached."""
    from cosim.master.errors import Interrupted
    from cosim.master.interrupts import Interrupt, install
    from cosim.study.runner import monolithic_run_case
    from cosim.study.scenarios import get_case
    from cosim.study.setspec import parse_set_spec

    case = get_case("pe2-step@nominal").with_stop_time(2000.0).with_model(model)
    monolithic_run_case(case.with_stop_time(1.5), parse_set_spec("pi"), 1e-3)   # the imports, before the clock
    interrupt = Interrupt()
    restore = install(interrupt)
    sent = []

    def send():
        sent.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGTERM)
    timer = threading.Timer(1.0, send)
    try:
        timer.start()
        with pytest.raises(Interrupted) as caught:
            monolithic_run_case(case, parse_set_spec("pi"), 1e-3, interrupt=interrupt)
        ended = time.monotonic()
    finally:
        timer.cancel()
        restore()
    assert sent and ended - sent[0] < 1.0
    assert caught.value.signum == signal.SIGTERM and 0.0 <= caught.value.time <= 2000.0


# --------------------------------------------------------------------------------------------------------------
# commands without a simulation time: build, validate, design
# --------------------------------------------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.1, 0.3, 0.6, 1.0, 1.5])
def test_a_native_build_stops_wherever_the_signal_lands(tmp_path, delay):
    """SIGINT at a range of moments after a native build printed its first line (the controllers' matrices and
    the compiles on two threads): exit 130 and one line every time. A signal raised in the middle of an import
    while a compile thread waited on that module's lock once left the command hung for good in the thread pool's
    shut-down. (A signal during Python's own start-up, before the command runs, is Python's: not tested here.)"""
    cmd = Command("build", "--kind", "native", "--force", "--set", "pi", "--out", str(tmp_path / "fmus"))
    cmd.wait_for(lambda: bool(cmd.out or cmd.lines))
    time.sleep(delay)
    if cmd.proc.poll() is not None:
        pytest.skip(f"the build ended within {delay} s of its first line")
    code, after = cmd.stop(signal.SIGINT, len(cmd.lines), times=1)
    assert code in (0, 130), "".join(cmd.lines)[-2000:]     # 0: the signal came after the last FMU was written
    if code == 130:
        _one_line_no_traceback(cmd, after)


@pytest.mark.parametrize("command", ["build", "validate", "design"])
def test_build_validate_and_design_stop_with_one_line_and_exit_130(built_fmus, tmp_path, command):
    """SIGINT once the command has printed its first line of work (an FMU written, a check passed, the design
    point): exit 130, one stderr line, no traceback; validate prints no FAIL for the check the signal cut short."""
    args = {"build": ["build", "--force", "--set", "pi", "--out", str(tmp_path / "fmus")],
            "validate": ["validate", str(built_fmus)],
            "design": ["design", "--out", str(tmp_path / "mu.json")]}[command]
    cmd = Command(*args)
    cmd.wait_for(lambda: bool(cmd.out))
    code, after = cmd.stop(signal.SIGINT, len(cmd.lines))
    assert code == 130
    _one_line_no_traceback(cmd, after)
    assert not any(line.startswith("FAIL") for line in cmd.out), cmd.out
    assert not (tmp_path / "mu.json").exists()
