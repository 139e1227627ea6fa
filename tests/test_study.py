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
def runner(built_fmus, tmp_path_factory):
    r = CosimRunner(built_fmus, ssp_dir=tmp_path_factory.mktemp("cases"))
    yield r
    r.close()


def _dw_recovered(case, t, dw) -> bool:
    """|Δω| back below 1e-4 pu within 10 s of clearing (and staying there)."""
    after = t >= case.clearing_time + 10.0
    if not np.any(after):
        after = t >= t[-1] - 1e-9
    return bool(np.max(np.abs(dw[after])) < 1e-4)


@pytest.mark.parametrize("case", ALL_CASES, ids=[c.label for c in ALL_CASES])
def test_every_case_runs_for_every_set(runner, case):
    """Each scenario at each loading it applies to, for every set and for the damping loop alone."""
    for label in SETS + ("damping",):
        spec = SetSpec(None, None, "pi") if label == "damping" else SetSpec.uniform(label)
        run = runner.run(case, spec)
        assert run.complete and run.time[-1] == pytest.approx(case.stop_time)
        summary = summarize(run.time, run.signals, case)
        assert all(np.all(np.isfinite(v)) for v in run.signals.values())
        if label in ("pi", "damping", "mu"):
            assert summary["stable"], (label, case.label)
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
    with pytest.raises(CosimError, match=r"crossed\.ssp: controller 'kvdc' reads plant\.dw"):
        check_local_inputs(read_system(bad))


def test_a_slot_filled_from_another_set_or_off_leaves_the_others_untouched(runner, built_fmus):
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
    with zipfile.ZipFile(run.ssp) as z, zipfile.ZipFile(built_fmus / "pi.ssp") as z_pi:
        # the plant and the pi Kpe2 FMU are byte-identical to those of the pi set's own file
        for fmu in ("resources/upfc_plant.fmu", "resources/upfc_pi_kpe2.fmu"):
            assert z.read(fmu) == z_pi.read(fmu)
    t_ref, ref = monolithic_run_case(case, spec)
    for name in ("plant.dPe2", "plant.dVdc", "plant.dw"):
        peak = np.max(np.abs(ref[name]))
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
        assert 0 < diff < 0.05 * np.max(np.abs(a.signals[name])), name
    # the damping controller's output is held for 10 ms: piecewise constant over 10 samples
    y = b.signals["damping.y"]
    i = np.searchsorted(b.time, 2.0)
    assert np.all(y[i + 1:i + 10] == y[i + 1]) and y[i + 10] != y[i + 9]


def test_run_command_writes_files_and_summary(built_fmus, tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "--set", "pi", "--set", "pi,damping=off",
                        "--scenario", "pm-step", "--stop", "3", "--model", "linear", "--out", str(out),
                        "--fmu-dir", str(built_fmus)], capture_output=True, text=True)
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


@pytest.mark.parametrize("args, match", [
    (["--set", "lqr"], "lqr"),
    (["--scenario", "blackout"], "blackout"),
    (["--step", "0.0007", "--stop", "2"], "not a whole number of steps"),
    (["--scenario", "fault", "--stop", "1.005"], "longer than the run"),
    (["--controller-step", "kvdc=0.0015"], "multiple of --step"),
    (["--algorithm", "newmark"], "newmark"),
])
def test_run_command_bad_input_is_one_line(args, match, tmp_path):
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "--out", str(tmp_path), *args],
                       capture_output=True, text=True)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and match in lines[0] and "Traceback" not in r.stderr


def test_reduced_report_builds_on_the_cosimulation(built_fmus, tmp_path):
    """The CI's reduced grid through the FMUs, with the monolithic accuracy table and the loop-at-a-time table."""
    out = tmp_path / "report"
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "report", "--quick", "--stop", "4", "--model", "linear",
                        "--set", "pi", "--fmu-dir", str(built_fmus), "--out", str(out)],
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
