"""Sweep without Dask: points, one row against the monolithic reference, the results file, maps, bad input."""
from __future__ import annotations


import numpy as np
import pytest

from cosim.master.errors import CosimError
from cosim.study.metrics import SUMMARY_KEYS, summarize
from cosim.sweep import COLUMNS, Point, Region, ResultStore, Settings, Task, evaluate, grid_points, plan_tasks, \
    read_results, run_sweep, sample_points
from cosim.sweep.grid import REGION, parse_grid, parse_range, parse_spreads
from cosim.sweep.maps import format_worst_case, robustness_maps, worst_case
from cosim.sweep.tasks import parameters, scenario_case

LINEAR = Settings(engine="monolithic", model="linear", step=1e-2)


# ---------------------------------------------------------------------------------------------------------------
# points
# ---------------------------------------------------------------------------------------------------------------

def test_region_is_the_papers_and_the_plants():
    from plant.params import UNCERTAINTY_REGION

    assert REGION == {"P": (0.7, 1.15), "Q": (0.1, 0.3)} == UNCERTAINTY_REGION


def test_grid_spans_the_region_corners_included_and_ids_are_distinct():
    pts = grid_points(10, 10)
    assert len(pts) == 100 and len({p.id for p in pts}) == 100
    assert {(p.P, p.Q) for p in pts} >= {(0.7, 0.1), (0.7, 0.3), (1.15, 0.1), (1.15, 0.3)}
    assert sorted({p.P for p in pts})[1] == pytest.approx(0.75, rel=4 * np.finfo(float).eps)  # 0.7 + (1.15 - 0.7) / 9
    assert grid_points(10, 10)[37].id == pts[37].id                       # ids are a function of the inputs


def test_samples_are_reproducible_inside_the_region_and_spreads_in_their_band():
    a = sample_points(200, seed=7, spreads={"M": 0.1, "x_tl": 0.05})
    b = sample_points(200, seed=7, spreads={"M": 0.1, "x_tl": 0.05})
    c = sample_points(200, seed=8, spreads={"M": 0.1, "x_tl": 0.05})
    assert [p.id for p in a] == [p.id for p in b] != [p.id for p in c]
    assert all(0.7 <= p.P <= 1.15 and 0.1 <= p.Q <= 0.3 for p in a)
    m = np.array([p.scale("M") for p in a])
    assert m.min() >= 0.9 and m.max() <= 1.1 and m.max() - m.min() > 0.18   # uniform over the whole band
    assert all(p.scale("Cdc") == 1.0 for p in a)


def test_grid_with_spreads_draws_per_node():
    pts = grid_points(2, 3, spreads={"Cdc": 0.2}, draws=4, seed=1)
    assert len(pts) == 24 and len({(p.P, p.Q) for p in pts}) == 6
    assert len({p.id for p in pts}) == 24


@pytest.mark.parametrize("text, message", [
    ("1.1:0.8", "inverted"), ("", "LOW:HIGH"), (":", "LOW:HIGH"), ("a:b", "LOW:HIGH"), ("0.7:1:2", "LOW:HIGH"),
])
def test_bad_ranges_are_one_line_errors(text, message):
    with pytest.raises(CosimError, match=message):
        lo, hi = parse_range(text, "P")
        Region((lo, hi))


def test_bad_grids_and_spreads():
    for text in ("0x5", "x", "10y10", "-3"):
        with pytest.raises(CosimError, match="--grid"):
            parse_grid(text)
    with pytest.raises(CosimError, match="unknown plant parameter 'xd'"):
        parse_spreads(["xd=0.1"])
    with pytest.raises(CosimError, match="between 0 and"):
        parse_spreads(["M=2"])
    assert parse_spreads(["M=10%", "x_BV=0.05"]) == {"M": pytest.approx(0.1, rel=2 * np.finfo(float).eps), "x_BV": 0.05}
    with pytest.raises(CosimError, match="at least one sample"):
        sample_points(0, seed=1)


# ---------------------------------------------------------------------------------------------------------------
# one row against the monolithic reference called directly
# ---------------------------------------------------------------------------------------------------------------

def _direct(set_name, P, Q, model="linear", step=1e-2, plant_params=None, scenario="pe2-step"):
    from controllers.definitions import controller_set
    from cosim.study.monolithic import simulate

    case = scenario_case(scenario, Settings(engine="monolithic", model=model, step=step))
    par = case.fmu_parameters()
    par.update({"plant.load": 3, "plant.P": P, "plant.Q": Q, "plant.Vt0": 1.032})
    tr = simulate(controller_set(set_name), par, case.stop_time, step, model, plant_params=plant_params)
    return summarize(tr.time, tr.signals, case)


def test_row_equals_the_monolithic_reference_called_directly():
    row = evaluate(Task(Point(0.9, 0.2), "pi", "pe2-step"), LINEAR)
    assert row["status"] == "ok" and row["error"] is None and row["elapsed_s"] > 0
    ref = _direct("pi", 0.9, 0.2)
    assert {k: row[k] for k in SUMMARY_KEYS} == ref
    assert 0.5 < row["ITAE_Pe2"] < 1.5 and row["stable"] is True        # the PI set tracks the step


def test_spread_reaches_the_plant():
    from plant import PlantParams

    row = evaluate(Task(Point(0.9, 0.2, scales={"M": 1.2, "x_tl": 0.9}), "pi", "pe2-step"), LINEAR)
    ref = _direct("pi", 0.9, 0.2, plant_params=PlantParams(M=9.6, x_tl=1.3 * 0.9))
    nominal = _direct("pi", 0.9, 0.2)
    assert {k: row[k] for k in SUMMARY_KEYS} == ref
    assert row["max_abs_dw"] != pytest.approx(nominal["max_abs_dw"], rel=1e-3)
    assert row["scale_M"] == 1.2 and row["scale_x_tl"] == 0.9 and row["scale_Cdc"] == 1.0


def test_custom_loading_reaches_the_plant():
    p = parameters(scenario_case("pm-step", LINEAR), Point(1.1, 0.25, 1.0))
    assert p["plant.load"] == 3 and (p["plant.P"], p["plant.Q"], p["plant.Vt0"]) == (1.1, 0.25, 1.0)
    assert p["plant.pm_step_size"] == 0.1 and p["kpe2.ref_step_size"] == 0.0
    low = evaluate(Task(Point(0.7, 0.1), "pi", "pe2-step"), LINEAR)
    high = evaluate(Task(Point(1.15, 0.3), "pi", "pe2-step"), LINEAR)
    assert low["max_abs_dw"] != pytest.approx(high["max_abs_dw"], rel=1e-2)


def test_a_point_that_cannot_run_is_a_row_with_its_error():
    row = evaluate(Task(Point(6.0, 3.0), "pi", "pe2-step"), LINEAR)        # no operating point at 6 pu
    assert row["status"] == "failed" and row["error"]
    assert all(row[k] is None for k in SUMMARY_KEYS)
    odd_step = evaluate(Task(Point(0.9, 0.2), "pi", "pe2-step"), Settings(engine="monolithic", model="linear",
                                                                         step=0.3))
    assert odd_step["status"] == "failed" and "whole number of steps" in odd_step["error"]


def test_scenario_labels():
    s = Settings(engine="monolithic", model="nonlinear", step=1e-2, stop=4.0)
    assert scenario_case("fault-15ms", s).fault_duration == pytest.approx(0.015, rel=2 * np.finfo(float).eps)  # 15/1000
    assert scenario_case("fault", s).fault_duration == pytest.approx(0.010, rel=2 * np.finfo(float).eps)
    assert scenario_case("pe2-step", s).stop_time == 4.0
    for bad in ("pe3-step", "fault-xms", "fault-0ms"):
        with pytest.raises(CosimError):
            scenario_case(bad, s)
    with pytest.raises(CosimError, match="nonlinear"):
        scenario_case("fault", LINEAR)


# ---------------------------------------------------------------------------------------------------------------
# the results file
# ---------------------------------------------------------------------------------------------------------------

SHORT = Settings(engine="monolithic", model="linear", step=1e-2, stop=4.0)


def _tasks(n_p=2, n_q=2, sets=("pi",)):
    return plan_tasks(grid_points(n_p, n_q), list(sets), ["pe2-step"])


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_rerun_skips_finished_rows_and_adds_only_new_ones(tmp_path, suffix):
    out = tmp_path / f"s{suffix}"
    first = run_sweep(_tasks(2, 2), SHORT, out, serial=True, progress=False)
    assert (first.computed, first.skipped) == (4, 0)
    seen = []
    again = run_sweep(_tasks(2, 2), SHORT, out, serial=True, progress=False, on_row=seen.append)
    assert (again.computed, again.skipped, seen) == (0, 4, [])
    more = run_sweep(_tasks(2, 2, ("pi", "published")), SHORT, out, serial=True, progress=False, on_row=seen.append)
    assert (more.computed, more.skipped) == (4, 4) and {r["set"] for r in seen} == {"published"}
    meta, rows = read_results(out)
    assert len(rows) == 8 and meta["settings"] == SHORT.as_dict() and list(rows[0]) == list(COLUMNS)
    old = {(r["point_id"], r["set"]): r for r in first.rows}
    for r in rows:
        if r["set"] == "pi":
            assert r == old[(r["point_id"], "pi")]                         # kept bit for bit


def test_parquet_rows_survive_a_writer_that_never_closed(tmp_path):
    out = tmp_path / "s.parquet"
    rows = [evaluate(t, SHORT) for t in _tasks(2, 1)]
    store = ResultStore(out, SHORT.as_dict(), flush_every=1e9)
    for r in rows:
        store.write(r)
    store._fh.close()                      # the process dies: no flush, no close; the journal holds the rows
    assert not out.exists()
    with ResultStore(out, SHORT.as_dict()) as again:
        assert again.done == {(r["point_id"], r["set"], r["scenario"]) for r in rows}
    assert out.exists() and not (tmp_path / "s.parquet.journal").exists()
    assert len(read_results(out)[1]) == 2


def test_csv_row_cut_short_by_a_kill_is_ignored_and_recomputed(tmp_path):
    out = tmp_path / "s.csv"
    run_sweep(_tasks(2, 1), SHORT, out, serial=True, progress=False)
    text = out.read_text()
    out.write_text(text[:-40])                                # the last row loses its end
    resumed = run_sweep(_tasks(2, 1), SHORT, out, serial=True, progress=False)
    assert (resumed.computed, resumed.skipped) == (1, 1)
    assert len(read_results(out)[1]) == 2


def test_failed_rows_are_kept_and_not_retried_lost_rows_are(tmp_path):
    out = tmp_path / "s.csv"
    bad = Task(Point(6.0, 3.0), "pi", "pe2-step")
    good = Task(Point(0.9, 0.2), "pi", "pe2-step")
    from cosim.sweep.tasks import lost_row

    with ResultStore(out, SHORT.as_dict()) as store:
        store.write(lost_row(good, "KilledWorker: test"))
    res = run_sweep([bad, good], SHORT, out, serial=True, progress=False)
    assert (res.computed, res.failed, res.lost) == (2, 1, 0)
    res = run_sweep([bad, good], SHORT, out, serial=True, progress=False)
    assert res.computed == 0
    rows = {r["point_id"]: r for r in read_results(out)[1]}
    assert rows[good.point.id]["status"] == "ok" and rows[bad.point.id]["status"] == "failed"


def test_an_internal_error_is_an_error_row_that_a_rerun_retries(tmp_path, monkeypatch):
    """A bug of the sweep's own code (here: the indices raising ZeroDivisionError, once) is not the point's verdict:
    the row says 'error' with the exception's type and origin, the sweep goes on, and a rerun computes it."""
    import cosim.sweep.tasks as tasks

    out = tmp_path / "s.csv"
    first, second = _tasks(2, 1)
    real, calls = tasks.summarize, []

    def summarize_with_a_bug(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            raise ZeroDivisionError("float division by zero")
        return real(*args, **kwargs)

    monkeypatch.setattr(tasks, "summarize", summarize_with_a_bug)
    res = run_sweep([first, second], SHORT, out, serial=True, progress=False)
    assert (res.computed, res.failed, res.errors, res.lost) == (2, 0, 1, 0)
    rows = {r["point_id"]: r for r in read_results(out)[1]}
    assert rows[first.point.id]["status"] == "error" and rows[second.point.id]["status"] == "ok"
    assert rows[first.point.id]["error"].startswith("ZeroDivisionError: ")
    assert "test_sweep_plan.py:" in rows[first.point.id]["error"]          # where the bug is
    assert all(rows[first.point.id][k] is None for k in SUMMARY_KEYS)
    monkeypatch.setattr(tasks, "summarize", real)
    rerun = run_sweep([first, second], SHORT, out, serial=True, progress=False)
    assert (rerun.computed, rerun.skipped, rerun.errors) == (1, 1, 0)
    assert {r["status"] for r in read_results(out)[1]} == {"ok"}


def test_a_worker_that_cannot_set_up_its_engine_gives_error_rows_not_failed_ones():
    row = evaluate(Task(Point(0.9, 0.2), "pi", "pe2-step"), Settings(engine="cosim", step=5e-3), bundle=None)
    assert row["status"] == "error" and row["error"]      # "no FMUs were given to this worker": not the point's fault


@pytest.mark.parametrize("settings", [Settings(engine="monolithic", model="linear", step=1e-2, stop=1e300),
                                      Settings(engine="monolithic", model="linear", step=1e-9)],
                         ids=["stop-1e300", "step-1e-9"])
def test_a_run_of_absurdly_many_steps_is_refused_before_the_file_is_opened(tmp_path, settings):
    from cosim.sweep.steps import MAX_STEPS

    out = tmp_path / "s.csv"
    with pytest.raises(CosimError) as err:
        run_sweep(_tasks(1, 1), settings, out, serial=True, progress=False)
    assert len(str(err.value).splitlines()) == 1 and f"{MAX_STEPS:,}" in str(err.value)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(CosimError):
        scenario_case("pe2-step", settings)       # what the command checks for every scenario before any work


@pytest.mark.parametrize("engine", ["cosim", "monolithic"])
def test_cli_stop_1e300_is_refused_in_one_line_before_any_work(tmp_path, capsys, engine):
    from cosim.cli import main

    out = tmp_path / "sweep" / "s.csv"
    rc = main(["sweep", "--engine", engine, "--set", "pi", "--serial", "--grid", "1x1", "--stop", "1e300",
               "--fmus", str(tmp_path / "fmus"), "--out", str(out), "--no-progress"])
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and line.startswith("upfc-cosim sweep: error: --stop 1e+300 ")
    assert list(tmp_path.iterdir()) == []         # no FMU built, no results file, no folder


def _write_foreign_parquet(path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"P": [0.8], "ITAE_Pe2": [1.0]}), path)


@pytest.mark.parametrize("name, content", [
    ("a.csv", "time,plant.Pe2\n0,0.8\n"),                      # results.csv of `upfc-cosim run`
    ("b.csv", ""),
    ("c.parquet", "not parquet at all"),
    ("d.parquet", None),                                        # Parquet, but not a sweep's
    ("e.csv", '# upfc-cosim-sweep {"format": "upfc-cosim-sweep", "version": 99}\n'),
])
def test_a_file_that_is_not_a_sweeps_is_refused_untouched(tmp_path, name, content):
    path = tmp_path / name
    if content is None:
        _write_foreign_parquet(path)
    else:
        path.write_text(content)
    before = path.read_bytes()
    with pytest.raises(CosimError) as err:
        run_sweep(_tasks(1, 1), SHORT, path, serial=True, progress=False)
    assert "\n" not in str(err.value) and str(path) in str(err.value)
    assert path.read_bytes() == before


def test_other_settings_are_refused(tmp_path):
    out = tmp_path / "s.parquet"
    run_sweep(_tasks(1, 1), SHORT, out, serial=True, progress=False)
    other = Settings(engine="monolithic", model="linear", step=1e-2, stop=5.0)
    with pytest.raises(CosimError, match=r"other settings: stop=4.0 \(now 5.0\)"):
        run_sweep(_tasks(1, 1), other, out, serial=True, progress=False)
    with pytest.raises(CosimError, match="expected a .parquet or .csv"):
        run_sweep(_tasks(1, 1), SHORT, tmp_path / "s.txt", serial=True, progress=False)


def test_two_writers_cannot_share_a_file(tmp_path):
    out = tmp_path / "s.csv"
    with ResultStore(out, SHORT.as_dict()):
        with pytest.raises(CosimError, match="being written by another sweep"):
            ResultStore(out, SHORT.as_dict())


# ---------------------------------------------------------------------------------------------------------------
# maps and worst case
# ---------------------------------------------------------------------------------------------------------------

def _row(P, Q, s, itae, dw, stable=True, status="ok", settle=1.0):
    return {"point_id": f"{P}-{Q}-{s}", "P": P, "Q": Q, "set": s, "scenario": "pe2-step", "ITAE_Pe2": itae,
            "max_abs_dw": dw, "max_abs_dVdc": None if dw is None else dw * 10, "stable": stable, "status": status,
            "settling_time_Pe2_s": settle}


def test_worst_case_table_by_hand():
    rows = [_row(0.7, 0.1, "pi", 1.0, 1e-4), _row(1.15, 0.3, "pi", 3.0, 2e-5, settle=None),
            _row(0.9, 0.2, "pi", None, None, stable=None, status="failed", settle=None),
            _row(0.7, 0.1, "mu", 0.5, 5e-5, stable=False), _row(1.15, 0.3, "mu", 0.4, 6e-5, settle=2.5)]
    table = {e["set"]: e for e in worst_case(rows)}
    assert table["pi"]["points"] == 3 and table["pi"]["stable"] == 2 and table["pi"]["failed"] == 1
    assert (table["pi"]["worst_ITAE_Pe2"], table["pi"]["at_P"], table["pi"]["at_Q"]) == (3.0, 1.15, 0.3)
    assert (table["pi"]["worst_max_abs_dw"], table["pi"]["dw_at_P"]) == (1e-4, 0.7)
    assert table["pi"]["worst_settling_time_Pe2_s"] is None          # one run never settles
    assert table["mu"]["stable"] == 1 and table["mu"]["worst_settling_time_Pe2_s"] == 2.5
    text = format_worst_case(worst_case(rows))
    assert "never" in text and "(1.150, 0.300)" in text


def test_maps_one_column_per_set(tmp_path):
    import matplotlib.image as mpimg

    rows = [_row(p, q, s, 1 + p + q + (s == "mu"), 1e-5 * (1 + p), stable=(p < 1.1))
            for p in (0.7, 0.85, 1.0, 1.15) for q in (0.1, 0.2, 0.3) for s in ("pi", "mu")]
    one = robustness_maps([r for r in rows if r["set"] == "pi"], tmp_path / "one")
    two = robustness_maps(rows, tmp_path / "two", sets=["pi", "mu"])
    assert [p.name for p in two] == ["two-maps-pe2-step.png"]
    w1, w2 = mpimg.imread(one[0]).shape[1], mpimg.imread(two[0]).shape[1]
    assert w2 > 1.6 * w1 - 200                                       # a second column of panels
    scattered = [dict(r, P=r["P"] + 0.01 * i) for i, r in enumerate(rows)]  # not a grid: markers
    mc = mpimg.imread(robustness_maps(scattered, tmp_path / "mc")[0])
    assert mc.shape == mpimg.imread(two[0]).shape               # both sets' columns, like the gridded map
    assert np.mean(np.any(mc[..., :3] < 0.5, axis=-1)) > 1e-3   # dark ink (axes, markers, text): not blank


# ---------------------------------------------------------------------------------------------------------------
# the command line: every mistake one line, exit 2, nothing run
# ---------------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("argv, message", [
    (["--P", "1.1:0.8"], "inverted"),
    (["--Q", ""], "LOW:HIGH"),
    (["--grid", "0x4"], "--grid"),
    (["--samples", "0"], "at least one sample"),
    (["--set", "robust"], "unknown controller set 'robust'"),
    (["--scenario", "pe2-stp"], "unknown scenario 'pe2-stp'"),
    (["--scenario", "fault", "--model", "linear"], "nonlinear"),
    (["--spread", "M=0.1"], "needs --samples"),
    (["--grid", "3x3", "--samples", "4"], "give --spread"),
    (["--workers", "0"], "at least 1"),
    (["--point-timeout", "5"], "applies to --engine cosim"),
])
def test_cli_bad_input(tmp_path, capsys, argv, message):
    from cosim.cli import main

    out = tmp_path / "s.parquet"
    rc = main(["sweep", "--engine", "monolithic", "--out", str(out), "--no-progress", *argv])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and message in err and len(err.splitlines()) == 1 and err.startswith("upfc-cosim sweep: error:")
    assert not out.exists()


HEAVY = ("scipy", "control", "controllers", "distributed", "fmpy", "matplotlib")
"""What the sweep command imports for its work (seconds of imports): a usage mistake is refused before them."""


def _too_many_workers() -> str:
    from cosim.sweep.runner import WORKERS_PER_CORE, default_workers

    return str(WORKERS_PER_CORE * default_workers() + 1)


@pytest.mark.parametrize("argv, option", [
    (["--out", "x.txt"], "--out"),                                          # F2: a name's suffix
    (["--workers", _too_many_workers()], "--workers"),                     # F20: no 1000 worker processes
    (["--grid", "1000000x1000000"], "--grid"),                              # F18: no 1e12 points planned
    (["--samples", "1000000"], "--samples"),
    (["--grid", "300x300", "--set", "pi", "--set", "published"], "--grid"),  # 180 000 runs
], ids=["suffix", "workers", "grid", "samples", "runs"])
def test_cli_refuses_an_absurd_request_before_any_heavy_import(tmp_path, argv, option):
    """One line, exit 2, nothing written, and none of the work's modules imported (the refusal takes a fraction
    of a second, not the seconds those imports and the planning take)."""
    import json
    import subprocess
    import sys

    code = ("import json, sys; from cosim.cli import main; rc = main(sys.argv[1:]); "
            "print(json.dumps([rc, sorted({m.split('.')[0] for m in sys.modules})]))")
    out = ["--out", str(tmp_path / "s.csv")] if option != "--out" else []
    proc = subprocess.run([sys.executable, "-c", code, "sweep", "--engine", "monolithic", "--no-progress", *out,
                           *[str(tmp_path / a) if a == "x.txt" else a for a in argv]],
                          capture_output=True, text=True, timeout=60)
    rc, modules = json.loads(proc.stdout.splitlines()[-1])
    (line,) = proc.stderr.strip().splitlines()
    assert rc == 2 and line.startswith(f"upfc-cosim sweep: error: {option} "), proc.stderr
    assert not set(HEAVY) & set(modules), set(HEAVY) & set(modules)
    assert list(tmp_path.iterdir()) == []


def test_the_library_refuses_absurd_plans_and_worker_counts_too():
    from cosim.sweep.grid import MAX_RUNS
    from cosim.sweep.runner import WORKERS_PER_CORE, check_workers, connect, default_workers

    def refused(call, *args, **kwargs) -> str:
        with pytest.raises(CosimError) as info:
            call(*args, **kwargs)
        assert len(str(info.value).splitlines()) == 1
        return str(info.value)

    assert "1,000,000,000,000 points" in refused(grid_points, 1_000_000, 1_000_000)
    assert f"{MAX_RUNS + 1:,} points" in refused(sample_points, MAX_RUNS + 1, 0)
    assert len(grid_points(1000, 1000, Region((1.0, 1.0), (0.2, 0.2)))) == 1   # a degenerate region is one point
    assert "120,000 runs" in refused(plan_tasks, grid_points(200, 100), ["pi", "published"],
                                     ["pe2-step", "pm-step", "fault"])
    too_many = WORKERS_PER_CORE * default_workers() + 1
    for bad in (0, -2, too_many):
        assert refused(check_workers, bad).startswith(f"--workers {bad}: ")
        assert refused(connect, workers=bad).startswith(f"--workers {bad}: ")   # before Dask starts anything
    check_workers(None)
    check_workers(WORKERS_PER_CORE * default_workers())


def test_cli_foreign_output_refused(tmp_path, capsys):
    from cosim.cli import main

    out = tmp_path / "results.csv"
    out.write_text("time,plant.Pe2\n0,0.8\n")
    rc = main(["sweep", "--engine", "monolithic", "--model", "linear", "--grid", "1x1", "--serial",
               "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and "is not an upfc-cosim sweep's results file" in err[-1]
    assert out.read_text() == "time,plant.Pe2\n0,0.8\n"


def test_cli_serial_sweep_writes_results_maps_and_table(tmp_path, capsys):
    from cosim.cli import main

    out = tmp_path / "s.csv"
    argv = ["sweep", "--engine", "monolithic", "--model", "linear", "--grid", "2x2", "--stop", "4", "--serial",
            "--set", "pi", "--set", "published", "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "8 runs computed, 0 already" in text and "pe2-step" in text
    assert (tmp_path / "s-maps-pe2-step.png").exists() and (tmp_path / "s-worst-case.csv").exists()
    assert main(argv) == 0 and "0 runs computed, 8 already" in capsys.readouterr().out


# ---------------------------------------------------------------------------------------------------------------
# the FMU kind is one of the recorded settings

def _cosim_settings(kind):
    from cosim.sweep.cosim_engine import default_algorithm

    return Settings(engine="cosim", model="nonlinear", step=5e-3, stop=3.0, algorithm=default_algorithm(), kind=kind)


def test_the_fmu_kind_is_recorded_and_a_resume_with_another_kind_is_refused(tmp_path):
    from cosim.sweep.store import check_output, read_results

    out = tmp_path / "s.csv"
    with ResultStore(out, _cosim_settings("python").as_dict()):
        pass
    assert read_results(out)[0]["settings"]["kind"] == "python"
    assert check_output(out, _cosim_settings("python").as_dict()) == set()       # the same kind resumes
    with pytest.raises(CosimError) as err:
        check_output(out, _cosim_settings("native").as_dict())
    assert "\n" not in str(err.value) and "kind='python' (now 'native')" in str(err.value)


def test_cli_resume_with_another_kind_is_one_line_and_exit_2_before_any_build(tmp_path, capsys):
    from cosim.cli import main
    from cosim.sweep.cosim_engine import default_algorithm

    out = tmp_path / "s.csv"
    with ResultStore(out, _cosim_settings("python").as_dict()):
        pass
    before = out.read_bytes()
    rc = main(["sweep", "--engine", "cosim", "--kind", "native", "--set", "pi", "--serial", "--grid", "1x1",
               "--step", "5e-3", "--stop", "3", "--algorithm", default_algorithm(), "--fmus", str(tmp_path / "fmus"),
               "--out", str(out), "--no-progress"])
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and "kind='python' (now 'native')" in line and "other settings" in line
    assert out.read_bytes() == before and not (tmp_path / "fmus").exists()      # nothing built, nothing written


def test_a_file_from_before_the_kind_was_recorded(tmp_path):
    """A co-simulated sweep's file without a kind is refused (its kind is unknown: native was the default where a C
    compiler exists, python elsewhere); a monolithic one resumes (its rows ran no FMUs)."""
    from cosim.sweep.store import check_output

    def legacy(path, settings):
        old = {k: v for k, v in settings.as_dict().items() if k != "kind"}
        with ResultStore(path, old):
            pass

    legacy(tmp_path / "cosim.csv", _cosim_settings("native"))
    for kind in ("native", "python"):
        with pytest.raises(CosimError) as err:
            check_output(tmp_path / "cosim.csv", _cosim_settings(kind).as_dict())
        assert "\n" not in str(err.value) and "--kind" in str(err.value)
    legacy(tmp_path / "mono.csv", SHORT)
    assert check_output(tmp_path / "mono.csv", SHORT.as_dict()) == set()
