"""The master against a second engine, at several rates, and with its default settings (issue 5, acceptance 2, 3
and the default's stability).

- Cross-engine: for each set, the master's Jacobi run of a case's SSP file equals libcosim (libcosimpy) running the
  same file at the same step, to 1e-9.
- Multi-rate: controllers at 5 ms and 10 ms against the plant at 1 ms stay stable and differ from the 1 ms run by a
  discretisation error that grows in proportion to the controller step.
- Default: Gauss-Seidel at 1 ms keeps every set stable at every loading (0.1 pu Pm step, the disturbance that moves
  every loop of every set), tracking the monolithic reference.
"""
import numpy as np
import pytest

from controllers.definitions import available_sets
from cosim.study.accuracy import trajectory_error
from cosim.study.runner import monolithic_run_case
from cosim.study.runner import DEFAULT_ALGORITHM, DEFAULT_STEP, CosimRunner, RunFailed
from cosim.study.scenarios import LOADINGS, cases
from cosim.study.setspec import SLOTS, SetSpec
from fmus.validation import run_libcosim

EVENT = 1.0
SETS = available_sets()


# ---- cross-engine --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("set_name", SETS)
def test_jacobi_equals_libcosim_on_the_same_ssp_file(built_fmus, tmp_path, set_name):
    seconds, h, outputs = 2.0, 1e-3, ("Pe2", "Vdc", "dw", "delta", "dPe2")
    case = cases("pe2-step", "nominal")[0].with_stop_time(seconds)
    runner = CosimRunner(built_fmus, "jacobi", h, ssp_dir=tmp_path)
    try:
        run = runner.run(case, SetSpec.uniform(set_name), ssp_path=tmp_path / f"{set_name}.ssp")
    finally:
        runner.close()
    times, theirs = run_libcosim(run.ssp, seconds, h, outputs)
    # libcosim's samples are t_1 .. t_N (read from step 1); ours t_0 .. t_N
    # both count integer ns; libcosim converts with a multiply, ours with a divide: last-bit differences (4e-15)
    assert len(times) == len(run.time) - 1 and np.allclose(times, run.time[1:], atol=1e-12, rtol=0)
    for name in outputs:
        ours = run.signals[f"plant.{name}"][1:]
        scale = max(1.0, np.max(np.abs(ours)))
        # the same FMUs and coupling: only those time bits differ, ~eps per step amplified over the run (1e-9)
        assert np.max(np.abs(theirs[name] - ours)) <= 1e-9 * scale, name
    # the case (its Pe2 reference step at 1 s) came from the SSP file's parameter bindings: the loop moved
    dpe2 = run.signals["plant.dPe2"]
    assert np.max(np.abs(dpe2[run.time > EVENT])) > (1e-5 if set_name == "published" else 1e-2)
    assert np.max(np.abs(dpe2[run.time < EVENT])) < 1e-12  # at rest before the step: steady-state rounding


# ---- multi-rate ----------------------------------------------------------------------------------------------
MULTIRATE_SETS = [s for s in ("pi", "mu") if s in SETS]


@pytest.fixture(scope="module")
def multirate_runs(native_fmus, tmp_path_factory):
    """set -> {controller step (s): CaseRun} with the plant at 1 ms (Gauss-Seidel), plus the reference."""
    case = cases("pe2-step", "nominal")[0].with_stop_time(4.0)
    out = {}
    for set_name in MULTIRATE_SETS:
        spec = SetSpec.uniform(set_name)
        runs = {}
        for hc in (1e-3, 5e-3, 10e-3):
            runner = CosimRunner(native_fmus, DEFAULT_ALGORITHM, 1e-3, steps={s: hc for s in SLOTS},
                                 ssp_dir=tmp_path_factory.mktemp(f"mr-{set_name}"))
            try:
                runs[hc] = runner.run(case, spec)
            finally:
                runner.close()
        out[set_name] = (runs, monolithic_run_case(case, spec, 1e-3))
    return out


@pytest.mark.parametrize("set_name", MULTIRATE_SETS)
def test_controllers_at_5_and_10_ms_against_the_plant_at_1_ms(multirate_runs, set_name):
    runs, (t_ref, ref) = multirate_runs[set_name]
    base = runs[1e-3]
    for hc in (5e-3, 10e-3):
        run = runs[hc]
        assert run.complete and np.all(np.isfinite(run.signals["plant.Pe2"]))
        # the controllers really held their outputs for hc: kpe2.y changes only at multiples of hc
        changes = run.time[1:][np.diff(run.signals["kpe2.y"]) != 0]
        assert len(changes) > 100
        m = np.round(changes / hc)
        assert np.max(np.abs(changes - m * hc)) < 1e-9, hc  # grid times: ns clock rounding (~1e-15), not a step
        # stable: Pe2 reached the new reference as the reference did, and dw decays as in the reference
        # a controller held for hc lags by hc/2: the first-order coupling error (test_error_is_first_order...)
        # at 10 ms is ~1 % of the 0.1 pu step; 2e-3 pu = 2 %
        assert run.signals["plant.Pe2"][-1] == pytest.approx(ref["plant.Pe2"][-1], abs=2e-3)
        tail = run.time >= 3.0
        assert np.max(np.abs(run.signals["plant.dw"][tail])) <= 1.05 * np.max(np.abs(ref["plant.dw"][tail]))
        # bounded difference from the 1 ms run (outside the event's transient of 10 controller steps)
        e = trajectory_error(run.time, run.signals["plant.Pe2"], base.signals["plant.Pe2"], 0.1, 1e-3,
                             events=[EVENT], window=round(10 * hc / 1e-3))
        assert e.max_settled <= 0.02, (hc, e)
    # ... and that difference is the zero-order-hold effect: first order in the controller step
    diff = {hc: trajectory_error(runs[hc].time, runs[hc].signals["plant.Pe2"], base.signals["plant.Pe2"], 0.1,
                                 1e-3).mean for hc in (5e-3, 10e-3)}
    ratio = diff[10e-3] / diff[5e-3]
    assert 1.6 <= ratio <= 2.6, (diff, ratio)


# ---- the default algorithm and step --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def default_runner(native_fmus, tmp_path_factory):
    runner = CosimRunner(native_fmus, DEFAULT_ALGORITHM, DEFAULT_STEP, ssp_dir=tmp_path_factory.mktemp("default"))
    yield runner
    runner.close()


def test_the_default_is_gauss_seidel_at_1_ms():
    assert (DEFAULT_ALGORITHM, DEFAULT_STEP) == ("gauss-seidel", 1e-3)


def _pm_step(load):
    return cases("pm-step", load)[0].with_stop_time(6.0)


def _run_default(runner, case, spec):
    try:
        return runner.run(case, spec)
    except RunFailed as exc:  # an FMU discard or NaN: unstable
        pytest.fail(f"{spec}@{case.load} ({case.model}): {exc}")


def _assert_tracks(run, t, ref, tolerances):
    assert run.complete and len(run.time) == len(t)
    for name, tolerance in tolerances.items():
        assert np.all(np.isfinite(run.signals[name])), name
        excursion = np.max(np.abs(ref[name] - ref[name][0]))
        e = trajectory_error(t, run.signals[name], ref[name], excursion, DEFAULT_STEP, events=[EVENT])
        assert e.max_settled <= tolerance, (name, e)


@pytest.mark.parametrize("load", LOADINGS)
@pytest.mark.parametrize("set_name", SETS)
def test_default_keeps_every_set_stable_at_every_loading(default_runner, set_name, load):
    """6 s of the 0.1 pu Pm step (Jacobi at 1 ms lets the published set diverge within this window: its plant FMU
    discards a step near t = 5 s at heavy loading).

    The linear plant FMU is compared with the linear monolithic reference (the same model: any difference is the
    coupling's); the nonlinear plant FMU must stay finite and decay like that reference in the last second.
    The comparison of the nonlinear run with the nonlinear reference is the slow variant below.
    """
    spec, case = SetSpec.uniform(set_name), _pm_step(load)
    t, ref = monolithic_run_case(case.with_model("linear"), spec, DEFAULT_STEP)
    linear = _run_default(default_runner, case.with_model("linear"), spec)
    _assert_tracks(linear, t, ref, {"plant.Pe2": 0.05, "plant.dw": 0.02, "plant.Vdc": 0.02})
    nonlinear = _run_default(default_runner, case, spec)
    assert nonlinear.complete and all(np.all(np.isfinite(v)) for v in nonlinear.signals.values())
    tail = t >= 5.0
    dw, dw_ref = np.abs(nonlinear.signals["plant.dw"][tail]).max(), np.abs(ref["plant.dw"][tail]).max()
    assert 0.8 * dw_ref <= dw <= 1.25 * dw_ref


@pytest.mark.slow
@pytest.mark.parametrize("load", LOADINGS)
@pytest.mark.parametrize("set_name", SETS)
def test_default_tracks_the_nonlinear_reference_at_every_loading(default_runner, set_name, load):
    spec, case = SetSpec.uniform(set_name), _pm_step(load)
    t, ref = monolithic_run_case(case, spec, DEFAULT_STEP)
    run = _run_default(default_runner, case, spec)
    _assert_tracks(run, t, ref, {"plant.Pe2": 0.05, "plant.dw": 0.02, "plant.Vdc": 0.02})
    tail = t >= 5.0
    dw, dw_ref = np.abs(run.signals["plant.dw"][tail]).max(), np.abs(ref["plant.dw"][tail]).max()
    # 1 ms Gauss-Seidel: the coupling's first-order error is ~1 % of the excursion (test_master_accuracy), and the
    # tail's peak |dw| is a maximum of a lightly damped swing, where a 1 ms phase lag costs (w h)^2/2 ~ 1e-3:
    # 5 % covers the lag's accumulation over the 11 s tail
    assert dw == pytest.approx(dw_ref, rel=0.05)
