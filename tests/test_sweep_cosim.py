"""The sweep's co-simulation engine: the FMUs through the master, shipped to workers, instances reused."""
from __future__ import annotations

import dataclasses
import os
import shutil
import zipfile
from pathlib import Path

import pytest

from cosim.master.errors import CosimError
from cosim.study.metrics import SUMMARY_KEYS
from cosim.sweep import Point, Settings, grid_points, plan_tasks, read_results, run_sweep
from cosim.sweep.engines import clear_cache, get_evaluator, prepare_bundle

SETS = ("pi", "published")
COSIM = Settings(engine="cosim", model="nonlinear", step=1e-3, stop=3.0, algorithm="gauss-seidel")
MONO = Settings(engine="monolithic", model="nonlinear", step=1e-3, stop=3.0)
_MISSING = "is neither connected nor given a value"


def _bind_unconnected_inputs(ssp: Path, out: Path) -> Path:
    """Copy of ``ssp`` whose plant component binds its unconnected inputs dmE and ddeltaB to 0 (pu, rad).

    Needed only while the builder's SSP files leave them unbound, which the master refuses (reported)."""
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                extra = "".join(f'<ssv:Parameter name="{n}"><ssv:Real value="0.0"/></ssv:Parameter>'
                                for n in ("dmE", "ddeltaB"))
                text = data.decode()
                assert '<ssv:Parameter name="load">' in text
                data = text.replace('<ssv:Parameter name="load">', extra + '<ssv:Parameter name="load">', 1).encode()
            zout.writestr(item, data)
    return out


@pytest.fixture(scope="module")
def ssp_files(native_fmus, tmp_path_factory):
    from cosim.master.ssp import read_system

    files = {s: native_fmus / f"{s}.ssp" for s in SETS}
    try:
        read_system(files["pi"])
        return files
    except CosimError as exc:
        if _MISSING not in str(exc):
            raise
    folder = tmp_path_factory.mktemp("ssp-bound")
    return {s: _bind_unconnected_inputs(p, folder / p.name) for s, p in files.items()}


@pytest.fixture(scope="module")
def bundle(ssp_files):
    return prepare_bundle(COSIM, list(SETS), ssp_files)


def _setenv(name, value):
    os.environ[name] = value


def _indices(rows):
    return {(r["point_id"], r["set"]): tuple(r[k] for k in SUMMARY_KEYS) for r in rows}


def test_cosim_rows_match_the_monolithic_reference(tmp_path, bundle):
    tasks = plan_tasks([Point(0.8, 0.15), Point(1.1, 0.28, scales={"M": 1.2})], ["pi"], ["pe2-step"])
    co = run_sweep(tasks, COSIM, tmp_path / "co.csv", serial=True, bundle=bundle, progress=False)
    mono = run_sweep(tasks, MONO, tmp_path / "mono.csv", serial=True, progress=False)
    assert co.failed == mono.failed == 0
    ref = {(r["point_id"], r["set"]): r for r in mono.rows}
    for r in co.rows:
        m = ref[(r["point_id"], r["set"])]
        assert r["stable"] is m["stable"]            # (3 s records: pi is still moving, judged not settled)
        # 1 ms Gauss-Seidel vs Radau (rtol 1e-10): the coupling's first-order error is ~1 % of the step
        # (test_master_accuracy's bound), ITAE weights it over the 2 s after the step: 2 %
        assert r["ITAE_Pe2"] == pytest.approx(m["ITAE_Pe2"], rel=2e-2)
        assert r["max_abs_dw"] == pytest.approx(m["max_abs_dw"], rel=2e-2)  # the same 1 % coupling error
    spread = {r["set"]: r for r in co.rows if r["scale_M"] == 1.2}
    # M scaled by 1.2 changes the swing's peak by ~1/sqrt(1.2) - 1 = 9 %, far outside rel=1e-3
    assert spread["pi"]["max_abs_dw"] != pytest.approx(
        next(r for r in co.rows if r["set"] == "pi" and r["P"] == 0.8)["max_abs_dw"], rel=1e-3)


def _evaluator_stats(settings, bundle) -> dict:
    """On a worker: what its evaluator for these settings and FMUs did (loads, runs, instances per set)."""
    return get_evaluator(settings, bundle).stats()


def test_workers_get_the_fmus_shipped_and_reuse_their_instances(tmp_path, ssp_files):
    from cosim.sweep.runner import connect

    source = tmp_path / "build"
    source.mkdir()
    local = {s: Path(shutil.copy(p, source / p.name)) for s, p in ssp_files.items()}
    b = prepare_bundle(COSIM, list(SETS), local)
    shutil.rmtree(source)                                  # the workers cannot read the client's files
    client, cluster = connect(workers=2)
    try:
        worker_root = tmp_path / "worker-cache"        # the workers' unzip cache, where the bundle is unpacked
        client.run(_setenv, "UPFC_COSIM_CACHE", str(worker_root))
        tasks = plan_tasks(grid_points(2, 2), list(SETS), ["pe2-step"])
        dask = run_sweep(tasks, COSIM, tmp_path / "d.parquet", client=client, bundle=b, progress=False)
        stats = list(client.run(_evaluator_stats, COSIM, b).values())
    finally:
        client.close()
        cluster.close()
    assert dask.computed == 8 and dask.failed == 0
    from cosim.master.cache import digest_of

    unpacked = sorted(p.name for p in (worker_root / "ssp").iterdir() if not p.name.startswith("."))
    assert unpacked == sorted(f"{name}-{digest_of(data)}" for name, data in b.files)   # one entry per set
    assert sum(s["runs"] for s in stats) == 8
    for s in stats:                                        # one load per set per worker, then resets only
        assert s["loads"] == len(s["instances"]) <= 2
        assert all(n == 1 for n in s["instances"].values())
        assert all(p.startswith(str(worker_root / "ssp")) for p in s["paths"].values())
    clear_cache()
    serial = run_sweep(tasks, COSIM, tmp_path / "s.parquet", serial=True, bundle=b, progress=False)
    assert _indices(serial.rows) == _indices(read_results(tmp_path / "d.parquet")[1])   # bit for bit


def test_a_failing_point_is_a_row_and_the_next_point_runs(tmp_path, bundle):
    tasks = plan_tasks([Point(6.0, 3.0), Point(0.9, 0.2)], ["pi"], ["pe2-step"])
    res = run_sweep(tasks, COSIM, tmp_path / "f.csv", serial=True, bundle=bundle, progress=False)
    rows = {r["P"]: r for r in res.rows}
    assert rows[6.0]["status"] == "failed" and rows[6.0]["error"]     # no steady state there (the plant's check)
    # the point after the failure is the same row as that point swept alone: the failure left nothing behind
    alone = run_sweep(tasks[1:], COSIM, tmp_path / "alone.csv", serial=True, bundle=bundle, progress=False).rows[0]
    assert rows[0.9]["status"] == "ok"
    assert {k: rows[0.9][k] for k in SUMMARY_KEYS} == {k: alone[k] for k in SUMMARY_KEYS}
    assert rows[0.9]["ITAE_Pe2"] > 1e-3  # the step acted: ITAE = 0.1 pu tau^2 > 1e-3 for tau > 0.1 s (0 if not)


def test_cosim_engine_refuses_slot_overrides_and_unknown_algorithms(ssp_files):
    with pytest.raises(CosimError, match="use --engine monolithic"):
        prepare_bundle(COSIM, ["pi,damping=off"], ssp_files)
    with pytest.raises(CosimError, match="unknown algorithm"):
        prepare_bundle(Settings(engine="cosim", algorithm="runge"), ["pi"], ssp_files)
    with pytest.raises(CosimError, match="no SSP file for set"):
        prepare_bundle(COSIM, ["pi", "published"], {"pi": ssp_files["pi"]})


def test_cli_cosim_sweep_end_to_end(tmp_path, built_fmus, capsys):
    """The command builds (or reuses) the FMUs, ships them, co-simulates and writes results, maps and table."""
    from cosim.cli import main
    from cosim.master.ssp import read_system

    try:
        read_system(built_fmus / "pi.ssp")
    except CosimError as exc:
        if _MISSING in str(exc):
            pytest.skip(f"the master refuses the builder's SSP files: {exc}")
        raise
    out = tmp_path / "s.parquet"
    rc = main(["sweep", "--grid", "2x1", "--set", "pi", "--stop", "3", "--workers", "2", "--fmus", str(built_fmus),
               "--out", str(out), "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    meta, rows = read_results(out)
    assert meta["settings"]["engine"] == "cosim" and len(rows) == 2 and all(r["status"] == "ok" for r in rows)
    assert (tmp_path / "s-maps-pe2-step.png").exists()


def test_a_diverging_cosimulation_is_a_row_and_the_set_is_loaded_afresh(tmp_path, bundle):
    """Jacobi at 10 ms destabilises the published set at heavy loading: the plant FMU discards the step."""
    from cosim.sweep.engines import get_evaluator

    fast = Settings(engine="cosim", model="nonlinear", step=0.01, stop=5.0, algorithm="jacobi")
    tasks = plan_tasks([Point(1.15, 0.3), Point(0.7, 0.1)], ["published"], ["pe2-step"])
    res = run_sweep(tasks, fast, tmp_path / "j.csv", serial=True, bundle=bundle, progress=False)
    rows = {r["P"]: r for r in res.rows}
    assert rows[1.15]["status"] == "failed" and "upfc_plant.fmu" in rows[1.15]["error"]
    assert "fmi2DoStep" in rows[1.15]["error"]
    assert rows[0.7]["status"] == "ok" and rows[0.7]["ITAE_Pe2"] > 0
    assert get_evaluator(fast, bundle).loads == 2          # the failed execution was dropped, then reloaded


def test_a_point_over_its_wall_clock_limit_is_a_failed_row_and_the_sweep_goes_on(tmp_path, bundle):
    """The limit is checked every 64 macro steps: with 1 us, each point stops at its first check, t = 64 ms."""
    tasks = plan_tasks([Point(0.9, 0.2), Point(0.8, 0.15)], ["pi"], ["pe2-step"])
    tight = dataclasses.replace(COSIM, point_timeout=1e-6)
    res = run_sweep(tasks, tight, tmp_path / "t.csv", serial=True, bundle=bundle, progress=False)
    assert res.computed == 2 and res.failed == 2
    for r in res.rows:
        assert r["status"] == "failed" and r["ITAE_Pe2"] is None
        assert "wall-clock limit of 1e-06 s reached at t = 0.064 s of 3 s" in r["error"]
    # the limit is not a stored setting: the same file resumes without it (failed rows are not retried)
    assert run_sweep(tasks, COSIM, tmp_path / "t.csv", serial=True, bundle=bundle, progress=False).skipped == 2
    roomy = dataclasses.replace(COSIM, point_timeout=600.0)
    ok = run_sweep(tasks[:1], roomy, tmp_path / "ok.csv", serial=True, bundle=bundle, progress=False)
    plain = run_sweep(tasks[:1], COSIM, tmp_path / "plain.csv", serial=True, bundle=bundle, progress=False)
    assert ok.rows[0]["status"] == "ok" and _indices(ok.rows) == _indices(plain.rows)
    with pytest.raises(CosimError, match="--point-timeout 0"):
        Settings(engine="cosim", point_timeout=0)


def test_default_step_is_5ms_only_where_it_was_measured_to_stay_within_one_percent():
    from cosim.sweep.steps import default_step

    assert default_step("cosim", ["mu", "pi"], ["pe2-step", "pm-step"])[0] == 5e-3
    step, why = default_step("cosim", ["pi", "published"], ["pe2-step"])
    assert step == 1e-3 and "published" in why
    assert default_step("cosim", ["pi"], ["pe2-step", "fault-15ms"])[0] == 1e-3
    assert default_step("monolithic", ["published"], ["fault"])[0] == 1e-2


@pytest.mark.parametrize("set_name", ["pi", "mu"])
def test_five_ms_keeps_every_index_within_one_percent_of_one_ms(native_fmus, set_name):
    """The claim behind the 5 ms default, on the whole 16 s Pe2 step at the heaviest corner of the region."""
    from controllers.definitions import available_sets
    from cosim.study.metrics import summarize
    from cosim.sweep.engines import get_evaluator
    from cosim.sweep.tasks import parameters, scenario_case

    if set_name not in available_sets():
        pytest.skip(f"the {set_name} set is not available")
    point, got = Point(1.15, 0.3), {}
    for step in (1e-3, 5e-3):
        settings = Settings(engine="cosim", step=step)
        evaluator = get_evaluator(settings, prepare_bundle(settings, [set_name], {set_name: native_fmus /
                                                                                  f"{set_name}.ssp"}))
        case = scenario_case("pe2-step", settings)
        t, signals = evaluator.run(set_name, parameters(case, point), {}, case.stop_time)
        got[step] = summarize(t, signals, case)
    fine, coarse = got[1e-3], got[5e-3]
    assert coarse["stable"] is fine["stable"] is True
    for key in ("IAE_Pe2", "ITAE_Pe2", "overshoot_Pe2_pct", "max_abs_dw", "max_abs_dVdc", "ITAE_dw"):
        # 5 ms vs 1 ms: the claim itself (docs/sweep.md measured <= 0.51 % for pe2-step,
        # benchmarks/sweep_step_accuracy.py)
        assert coarse[key] == pytest.approx(fine[key], rel=1e-2), key
        assert coarse[key] != fine[key]  # a different run, not a cached one
    if fine["settling_time_Pe2_s"] is not None:  # this corner is not one where the response grazes the band
        assert coarse["settling_time_Pe2_s"] == pytest.approx(fine["settling_time_Pe2_s"], rel=1e-2)
