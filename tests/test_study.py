"""The study through the co-simulation: every scenario for every set, loop independence, per-slot steps."""
from __future__ import annotations

import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from cosim.master.errors import CosimError
from cosim.study.metrics import summarize
from cosim.study.runner import CosimRunner, check_local_inputs, slot_fmus
from cosim.study.scenarios import cases
from cosim.study.setspec import SetSpec, parse_set_spec
from cosim.master.ssp import read_system

SETS = ("published", "pi", "mu")
ALL_CASES = cases()


@pytest.fixture(scope="module")
def runner(native_fmus, tmp_path_factory):
    r = CosimRunner(native_fmus, ssp_dir=tmp_path_factory.mktemp("cases"))
    yield r
    r.close()


def _dw_recovered(case, t, dw) -> bool:
    """|Δω| back below 1e-4 pu within 10 s of clearing (and staying there)."""
    after = t >= case.clearing_time + 10.0
    if not np.any(after):
        after = t >= t[-1] - 1e-9
    return bool(np.max(np.abs(dw[after])) < 1e-4)


def _assert_disturbance_acted(case, label, run, summary):
    """The case's disturbance reached the plant with its size, checked against closed forms."""
    t, sig = run.time, run.signals
    if case.pm_step:
        # Pm steps by 0.1 pu at t = 1 s from steady state: M dΔω/dt = ΔPm - ΔPe, ΔPe = K1 Δδ, Δδ = ω0 ∫Δω, so
        # Δω(1 s + h) = ΔPm h / M (1 - K1 ω0 h² / (6 M)); the controllers act from the next step (they read the
        # plant at t = 1 s, before the step). M = 8 s, ω0 = 377 rad/s, h = 1 ms: the neglected term is 1.6e-5 for
        # K1 <= 2 pu/rad; rel=1e-4 allows K1 up to 12 pu/rad and no more (the plant's RK error is O(h^5)).
        i = int(np.searchsorted(t, case.event_time + 1e-3 - 1e-9))
        assert sig["plant.dw"][i] == pytest.approx(case.pm_step * 1e-3 / 8.0, rel=1e-4), (label, case.label)
        assert abs(sig["plant.dw"][i - 1]) < 1e-12                       # at rest until the step (steady state)
    if case.pe2_ref_step:
        # IAE of the 0.1 pu reference error over the 15 s after the step: 0.1 * 15 = 1.5 pu s if Pe2 does not move
        if label == "published":
            # the printed Kpe2 moves Pe2 by < 1e-3 pu (spec §6), so the error is 0.1 ± 1e-3 pu: IAE within 1 %
            assert np.max(np.abs(sig["plant.dPe2"])) < 1e-3, case.label
            assert summary["IAE_Pe2"] == pytest.approx(1.5, rel=1e-2), case.label
        else:
            # pi and mu track with integral action: back to 0.1 pu within 10 % by 15 s after the step (PI's
            # slowest closed-loop mode, -0.056 1/s at heavy loading, leaves < 0.45 of a 7.7 % overshoot), and an
            # IAE of 0.1 pu times a time constant of seconds, far below the 1.5 pu s of no tracking
            assert sig["plant.dPe2"][-1] == pytest.approx(case.pe2_ref_step, rel=0.1), (label, case.label)
            assert summary["IAE_Pe2"] < 0.5, (label, case.label, summary["IAE_Pe2"])


@pytest.mark.parametrize("case", ALL_CASES, ids=[c.label for c in ALL_CASES])
def test_every_case_runs_for_every_set(runner, case):
    """Each scenario at each loading it applies to, for every set and for the damping loop alone (not for the
    Pe2 reference step, which enters through the Kpe2 FMU: without it the run would be the undisturbed plant)."""
    labels = SETS + (() if case.pe2_ref_step else ("damping",))
    for label in labels:
        spec = SetSpec(None, None, "pi") if label == "damping" else SetSpec.uniform(label)
        run = runner.run(case, spec)
        # the master's clock counts integer ns: the last time is 16 s to one rounding of t = n * h
        assert run.complete and run.time[-1] == pytest.approx(case.stop_time, rel=4 * np.finfo(float).eps)
        summary = summarize(run.time, run.signals, case)
        assert all(np.all(np.isfinite(v)) for v in run.signals.values())
        _assert_disturbance_acted(case, label, run, summary)
        if label in ("pi", "damping", "mu") or case.pe2_ref_step:
            # (the default coupling, Gauss-Seidel at 1 ms, keeps even the published set stable on the Pe2 step)
            assert summary["stable"], (label, case.label)
        if case.pe2_ref_step:
            assert np.max(np.abs(run.signals["plant.dw"])) < 1e-2, (label, case.label)
        if case.scenario == "fault" and label in ("pi", "damping", "mu"):
            assert np.max(np.abs(run.signals["plant.dw"])) > 5e-4      # the fault really hits the machine
            assert _dw_recovered(case, run.time, run.signals["plant.dw"]), (label, case.label)


def test_each_controller_reads_only_its_local_measurement(built_fmus):
    for name in SETS:
        lines = check_local_inputs(read_system(built_fmus / f"{name}.ssp"))
        assert set(lines) == {"kpe2", "kvdc", "damping"}
        assert "plant.dPe2" in lines["kpe2"] and "plant.dVdc" in lines["kvdc"] and "plant.dw" in lines["damping"]


def test_a_controller_wired_to_a_foreign_measurement_is_refused(built_fmus, tmp_path):
    bad = tmp_path / "crossed.ssp"
    with zipfile.ZipFile(built_fmus / "pi.ssp") as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "SystemStructure.ssd":
                text = data.decode()
                text = text.replace('startElement="plant" startConnector="dVdc" endElement="kvdc"',
                                    'startElement="plant" startConnector="dw" endElement="kvdc"')
                assert 'startConnector="dw" endElement="kvdc"' in text
                data = text.encode()
            dst.writestr(item, data)
    with pytest.raises(CosimError) as info:
        check_local_inputs(read_system(bad))
    error = info.value
    assert (error.file, error.component, error.variable) == (str(bad), "kvdc", "u")
    assert "plant.dw" in str(error)     # the foreign measurement it reads (no attribute names a connection's start)


def test_a_slot_filled_from_another_set_or_off_leaves_the_others_untouched(runner, native_fmus):
    """kpe2 from pi, kvdc from published, damping off: the SSP holds exactly those FMUs, and the run equals the
    monolithic reference with the same slot filling."""
    from cosim.study.runner import monolithic_run_case

    spec = parse_set_spec("kpe2=pi,kvdc=published,damping=off")
    assert slot_fmus(spec) == {"plant": "upfc_plant", "kpe2": "upfc_pi_kpe2", "kvdc": "upfc_published_kvdc",
                               "damping": None}
    case = cases("pm-step", "nominal")[0].with_stop_time(4.0).with_model("linear")
    run = runner.run(case, spec)
    system = read_system(run.ssp)
    assert system.component_names == ("plant", "kpe2", "kvdc")
    with zipfile.ZipFile(run.ssp) as z, zipfile.ZipFile(native_fmus / "pi.ssp") as z_pi:
        # the plant and the pi Kpe2 FMU are byte-identical to those of the pi set's own file
        for fmu in ("resources/upfc_plant.fmu", "resources/upfc_pi_kpe2.fmu"):
            assert z.read(fmu) == z_pi.read(fmu)
    t_ref, ref = monolithic_run_case(case, spec)
    for name in ("plant.dPe2", "plant.dVdc", "plant.dw"):
        peak = np.max(np.abs(ref[name]))
        # 1 ms Gauss-Seidel vs the monolithic reference: the coupling's first-order error, within 1 % of the
        # excursion at 1 ms (test_master_accuracy), doubled for the crossed sets' faster Kvdc loop
        assert np.max(np.abs(run.signals[name] - ref[name])) < 0.02 * peak, name


def test_each_controller_may_run_at_its_own_step(built_fmus, tmp_path):
    """Damping at 10 ms, Kvdc at 5 ms, Kpe2 and the plant at 1 ms: stable, and close to the all-1 ms run."""
    case = cases("pe2-step", "nominal")[0].with_stop_time(8.0).with_model("linear")
    base = CosimRunner(built_fmus, ssp_dir=tmp_path / "a")
    multi = CosimRunner(built_fmus, steps={"damping": 0.01, "kvdc": 0.005}, ssp_dir=tmp_path / "b")
    try:
        a = base.run(case, SetSpec.uniform("pi"))
        b = multi.run(case, SetSpec.uniform("pi"))
    finally:
        base.close()
        multi.close()
    assert summarize(b.time, b.signals, case)["stable"]
    for name in ("plant.dPe2", "plant.dVdc"):
        diff = np.max(np.abs(a.signals[name] - b.signals[name]))
        # a 10 ms hold lags by 5 ms: first-order coupling error ~5 x the 1 ms run's 1 % of the excursion
        assert 0 < diff < 0.05 * np.max(np.abs(a.signals[name])), name
    # the damping controller's output is held for 10 ms: piecewise constant over 10 samples
    y = b.signals["damping.y"]
    i = np.searchsorted(b.time, 2.0)
    assert np.all(y[i + 1:i + 10] == y[i + 1]) and y[i + 10] != y[i + 9]


def test_run_command_writes_files_and_summary(native_fmus, tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "--set", "pi", "--set", "pi,damping=off",
                        "--scenario", "pm-step", "--stop", "3", "--model", "linear", "--out", str(out),
                        "--fmu-dir", str(native_fmus)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "kvdc: reads only plant.dVdc" in r.stderr
    names = {p.name for p in out.iterdir()}
    assert {"results-pi.csv", "results-pi_damping-off.csv", "summary.json", "pm-step_nominal.png"} <= names
    doc = json.loads((out / "summary.json").read_text())
    assert doc["scenario"] == "pm-step" and doc["load"] == "nominal" and doc["algorithm"] == "gauss-seidel"
    assert doc["step"] == 0.001 and set(doc["pi"]) >= {"IAE_Pe2", "ITAE_Pe2", "settling_time_Pe2_s",
                                                       "overshoot_Pe2_pct", "max_abs_dVdc", "max_abs_dw",
                                                       "ITAE_dw", "stable"}
    header = (out / "results-pi.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "time" and "plant.Pe2" in header and "kpe2.y" in header


@pytest.mark.parametrize("args, offending", [   # the command line, and the value its one line must name
    (["--set", "lqr"], "lqr"),
    (["--scenario", "blackout"], "blackout"),
    (["--step", "0.0007", "--stop", "2"], "0.0007"),
    (["--scenario", "fault", "--stop", "1.005"], "1.005"),
    (["--controller-step", "kvdc=0.0015"], "kvdc=0.0015"),
    (["--algorithm", "newmark"], "newmark"),
])
def test_run_command_bad_input_is_one_line(args, offending, tmp_path):
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "--out", str(tmp_path), *args],
                       capture_output=True, text=True)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("upfc-cosim run: error: ") and offending in lines[0]
    assert "Traceback" not in r.stderr and list(tmp_path.iterdir()) == []   # refused before any work


def test_reduced_report_builds_on_the_cosimulation(native_fmus, tmp_path):
    """The CI's reduced grid through the FMUs, with the monolithic accuracy table and the loop-at-a-time table."""
    out = tmp_path / "report"
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "report", "--quick", "--stop", "4", "--model", "linear",
                        "--set", "pi", "--fmu-dir", str(native_fmus), "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "report: [" in r.stderr                                   # progress while it works
    text = (out / "report.md").read_text()
    for heading in ("## Performance indices", "Loop at a time", "monolithic", "Vtd at nominal loading"):
        assert heading.lower() in text.lower(), heading
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert len(pngs) >= 3
    for name in pngs:
        assert f"]({name})" in text or f"({name})" in text
