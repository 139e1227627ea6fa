"""The report on synthetic closed-form runs: every table, figure and finding, the reduced CI grid, the CLI."""
import argparse
import io
import math
import re

import numpy as np
import pytest

from cosim.study import report
from cosim.cli import report as command
from cosim.master.errors import CosimError
from cosim.study.scenarios import cases, get_case
from cosim.study.setspec import SetSpec, parse_set_specs

H = 1e-3
TAU = {"pi": 0.8, "mu": 0.3, "published": 5e4}  # s, Pe2 time constant per set (published: barely moves)
WN = 2 * math.pi * 1.26  # rad/s, electromechanical mode


class SyntheticPlant:
    """Closed-form responses shaped like the study's (no FMU): a run_case for build_report.

    Pe2 follows the reference step with the set's time constant; dw is the 1.26 Hz mode, damped (zeta 0.5) with
    the damping controller and nearly undamped (zeta 0.01) without; dVdc grows (an unstable real mode) when the
    kvdc slot is off, so the loop-at-a-time table has something to show.
    """

    def __init__(self, offset=0.0):
        self.calls = []
        self.offset = offset

    def __call__(self, case, spec):
        self.calls.append((case.label, spec.label))
        t = np.arange(0.0, case.stop_time + H / 2, H)
        s = np.clip(t - case.event_time, 0.0, None)
        on = t >= case.event_time
        if case.pe2_ref_step:
            dpe2 = case.pe2_ref_step * (1 - np.exp(-s / TAU[spec.kpe2])) if spec.kpe2 else 0 * t
            amp = 1e-4
        elif case.pm_step:
            dpe2 = 0.02 * s / 0.5 * np.exp(-s / 0.5) if spec.kpe2 else 0.02 * (1 - np.exp(-s / 0.5))
            amp = 2e-3
        else:
            dpe2 = -0.05 * np.exp(-s / 0.3) * on
            amp = 1e-3 * case.fault_duration / 0.01
        zeta = 0.5 if spec.damping else 0.01
        wd = WN * math.sqrt(1 - zeta**2)
        dw = amp * np.exp(-zeta * WN * s) * np.sin(wd * s)
        dvdc = 1e-3 * s * np.exp(-s) if spec.kvdc else 1e-5 * (np.exp(0.3 * s) - 1)
        return t, {"plant.dPe2": dpe2 + self.offset, "plant.dVdc": dvdc, "plant.dw": dw, "kpe2.y": 0 * t}


def table_after(text, heading):
    """Rows (cells) of the first Markdown table after ``heading``."""
    section = text.split(heading, 1)[1].split("\n## ")[0]
    first_table = section[section.index("\n|") + 1:].split("\n\n")[0]
    return [[c.strip() for c in ln.strip("|").split(" | ")] for ln in first_table.splitlines()[2:]]


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    plant, reference, log = SyntheticPlant(), SyntheticPlant(offset=1e-6), io.StringIO()
    sets = parse_set_specs(["pi", "published"])
    path = command.build_report(
        out, plant, sets=sets, cases=command.report_grid(quick=True), reference=reference,
        paper_rows=[report.PaperRow("rotor angle δ (deg)", "51.61", "51.5", "agrees")],
        progress_stream=log,
    )
    return path, path.read_text(), plant, reference, log.getvalue()


def test_reduced_grid_is_one_nominal_case_per_scenario():
    grid = command.report_grid(quick=True)
    assert [c.label for c in grid] == ["pe2-step@nominal", "pm-step@nominal", "fault-10ms@nominal"]
    assert all(c.stop_time == command.QUICK_STOP for c in grid)
    assert len(command.report_grid()) == 9 and command.report_grid(stop_time=8.0)[-1].stop_time == 8.0


def test_report_has_every_section_and_figure(quick_report):
    path, text, *_ = quick_report
    for heading in ("Paper vs ours", "Figures", "Performance indices", "Peaks against the paper's figure axes",
                    "Loop at a time", "Accuracy against the monolithic reference", "Timing", "Definitions"):
        assert f"\n## {heading}\n" in text
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert images == ["pe2-step-nominal.png", "pm-step.png", "fault.png"]
    for name in images:
        png = path.parent / name
        assert png.read_bytes()[:4] == b"\x89PNG"


def test_indices_table_matches_summaries(quick_report):
    _, text, *_ = quick_report
    rows = table_after(text, "## Performance indices")
    assert [(r[0], r[1]) for r in rows] == [
        (c, s) for c in ("pe2-step@nominal", "pm-step@nominal", "fault-10ms@nominal") for s in ("pi", "published")
    ]
    pe2_pi = rows[0]
    # first-order step over T = 5 s: IAE = A tau (1 - e^-T/tau), ITAE = A (tau^2 - e^-T/tau (tau T + tau^2)),
    # settling = tau ln 50, no overshoot
    tau, a, big_t = 0.8, 0.1, 5.0
    # the table prints 4 significant digits (0.0798, ...): half a unit of the last is 5e-5 (trapezoid error 1e-7)
    assert float(pe2_pi[2]) == pytest.approx(a * tau * (1 - math.exp(-big_t / tau)), abs=1e-4)
    assert float(pe2_pi[3]) == pytest.approx(a * (tau**2 - math.exp(-big_t / tau) * (tau * big_t + tau**2)), abs=1e-4)
    assert float(pe2_pi[4]) == pytest.approx(0.8 * math.log(50), rel=1e-3)  # 3.13 printed: 3 digits
    assert pe2_pi[5] == "0" and pe2_pi[9] == "yes"
    assert rows[1][4] == "—"  # the published Kpe2 never settles within the run
    assert rows[2][5] == "—"  # no overshoot without a reference step


def test_published_kpe2_finding_and_injected_rows(quick_report):
    _, text, *_ = quick_report
    rows = table_after(text, "## Paper vs ours")
    assert rows[0] == ["rotor angle δ (deg)", "51.61", "51.5", "agrees"]
    finding = rows[1]
    assert finding[0].startswith("published set tracks the 0.1 pu Pe2 step")
    assert finding[3] == "**differs**"
    # 0.1 * (1 - exp(-5/5e4)) = 1.0e-5 pu after 5 s
    assert re.search(r"ΔPe2 = 1\.0+e-05 pu 5 s after the step", finding[2])


def test_loop_at_a_time_rows(quick_report):
    _, text, plant, *_ = quick_report
    rows = table_after(text, "## Loop at a time")
    configs = ["none (open loop)", "kpe2 only", "kvdc only", "damping only", "all"]
    assert [(r[0], r[1], r[2]) for r in rows] == [
        (c, s, k) for s in ("pi", "published") for c in ("pe2-step@nominal", "pm-step@nominal") for k in configs
    ]
    stable = {(r[0], r[1], r[2]): r[3] for r in rows}
    assert stable[("pm-step@nominal", "pi", "kvdc only")] == "yes"
    assert stable[("pm-step@nominal", "pi", "kpe2 only")] == "**no**"  # dVdc grows without the kvdc loop
    assert stable[("pe2-step@nominal", "published", "all")] == "yes"
    # every (case, spec) ran once: the open loop is shared by both sets, "all" reuses the grid's run
    assert len(plant.calls) == len(set(plant.calls)) == 3 * 2 + 2 * (1 + 2 * 3)


def test_accuracy_and_timing(quick_report):
    _, text, plant, reference, log = quick_report
    rows = table_after(text, "## Accuracy against the monolithic reference")
    assert len(rows) == 6 and len(reference.calls) == 6
    assert all(r[2] == "1.00e-06" for r in rows)  # the reference's dPe2 is offset by 1e-6 pu
    assert all(r[3] == "0" and r[4] == "0" for r in rows)
    timing = table_after(text, "## Timing")
    assert [r[0] for r in timing] == ["pi", "published"] and timing[0][1] == "3"
    assert "report writing (figures, tables) (s)" in text
    lines = log.splitlines()
    # 6 grid runs, 6 references, 14 loop runs not in the grid (the open loop shared by both sets)
    assert lines[0] == "report: [ 1/26]   0 %  pe2-step@nominal, set pi"
    assert lines[-2] == "runs finished in 0.0 s; writing the report" or lines[-2].startswith("runs finished in")
    assert any("monolithic reference" in ln for ln in lines) and lines[-1].startswith("report: done, 26/26 in ")


def test_paper_axes_rows_flag_peaks_outside():
    case = get_case("pe2-step@nominal").with_stop_time(6.0)
    t, sig = SyntheticPlant()(case, SetSpec.uniform("pi"))
    big = dict(sig, **{"plant.dw": sig["plant.dw"] * 100})
    header, rows = report.paper_axes_rows([report.RunRecord(case, "pi", t, sig, {}),
                                           report.RunRecord(case, "x100", t, big, {})])
    assert header == ["paper figure", "case", "signal", "paper's axis range", "pi", "x100"]
    by_signal = {r[2]: r for r in rows}
    assert by_signal["ΔPe2 (pu)"][:4] == ["Fig. 13", "pe2-step@nominal", "ΔPe2 (pu)", "0 … 0.12"]
    assert by_signal["ΔPe2 (pu)"][4] == "0 … 0.09981"  # 0.1 (1 - exp(-5 / 0.8)) at the end of the 5 s run
    assert by_signal["ΔVdc (pu)"][4] == "0 … 3.68e-04"  # 1e-3 s e^-s peaks at 1e-3/e, inside -2.5e-3 … 1e-3
    # dw of zeta 0.5 peaks near 4.7e-5, inside -2.5e-4 … 5e-5; a hundred times that is not
    assert not by_signal["Δω (pu)"][4].endswith("*outside*") and by_signal["Δω (pu)"][5].endswith("*outside*")


def test_full_catalogue_gives_the_papers_five_figures(tmp_path):
    plant = SyntheticPlant()
    grid = [c.with_stop_time(3.0) for c in cases()]
    path = command.build_report(tmp_path, plant, sets=parse_set_specs(["mu", "pi"]), cases=grid, loop_cases=[],
                                progress_stream=io.StringIO())
    text = path.read_text()
    assert re.findall(r"\]\(([^)]+\.png)\)", text) == [
        "pe2-step-nominal.png", "pe2-step-heavy.png", "pe2-step-very-heavy.png", "pm-step.png", "fault.png"]
    assert "*Fig. 16: 0.1 pu step in mechanical power; Δω*" in text
    assert len(table_after(text, "## Performance indices")) == 18
    assert "No monolithic reference was computed" in text


def test_markdown_helpers():
    assert [report.fmt(v) for v in (None, True, False, 0.0, 0.08, 1.23456e-4, 3, math.nan, "a|b")] == [
        "—", "yes", "**no**", "0", "0.08", "1.23e-04", "3", "—", "a|b"]
    table = report.markdown_table(["name", "x"], [["a|b", 1.5], ["c", None]])
    assert table.splitlines() == ["| name | x |", "|---|---:|", "| a\\|b | 1.5 |", "| c | — |"]


def parse(argv):
    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    return parser.parse_args(argv)


def test_command_runs_through_the_wired_runner(tmp_path, monkeypatch, capsys):
    from cosim.study import runner

    plant = SyntheticPlant()
    engines = []
    monkeypatch.setattr(runner, "case_engine", lambda fmu_dir, step, **settings: engines.append((fmu_dir, step)) or
                        (plant, None, lambda: None))
    code = command.run(parse(["--quick", "--stop", "3", "--no-loops", "--no-reference", "--serial",
                              "--set", "kpe2=pi,kvdc=pi,damping=off",
                              "--out", str(tmp_path / "r")]))
    assert code == 0
    assert (tmp_path / "r" / "report.md").exists()
    assert capsys.readouterr().out.strip() == str(tmp_path / "r" / "report.md")
    assert set(plant.calls) == {(c, "pi,damping=off") for c in ("pe2-step@nominal", "pm-step@nominal",
                                                                 "fault-10ms@nominal")}
    assert "| Vtd at nominal loading (pu) | 0.396 |" in (tmp_path / "r" / "report.md").read_text()
    from fmus.kinds import resolve

    assert engines == [(resolve("build/fmus")[0], 1e-3)]    # the default build folder's default kind


def test_reduced_report_on_the_monolithic_engine(tmp_path, capsys):
    # The real closed loop (no FMU): the CI's reduced grid, damping loop only, linear plant for the steps.
    code = command.run(parse(["--engine", "monolithic", "--quick", "--model", "linear", "--stop", "4",
                              "--no-loops", "--set", "off,damping=pi", "--out", str(tmp_path / "m")]))
    assert code == 0
    text = (tmp_path / "m" / "report.md").read_text()
    rows = table_after(text, "## Performance indices")
    assert [(r[0], r[1], r[-1]) for r in rows] == [
        ("pe2-step@nominal", "off,damping=pi", "yes"), ("pm-step@nominal", "off,damping=pi", "yes"),
        ("fault-10ms@nominal", "off,damping=pi", "yes")]
    # no kpe2: the error stays exactly 0.1 pu for 3 s; the trapezoid sum of a constant has only rounding error
    assert float(rows[0][2]) == pytest.approx(0.1 * 3.0, rel=1e-6)
    assert "| EM damping ratio with the damping controller, nominal | 0.5 (design value) | 0.499" in text
    assert all((tmp_path / "m" / n).exists() for n in ("pe2-step-nominal.png", "pm-step.png", "fault.png"))


def test_command_mistakes_are_cosim_errors():
    # the CLI turns CosimError into one line on stderr and exit code 2
    with pytest.raises(CosimError, match="unknown controller set 'pid'"):
        command.run(parse(["--set", "pid"]))
    with pytest.raises(CosimError, match="--stop -1"):
        command.run(parse(["--stop", "-1"]))
    with pytest.raises(CosimError, match="at least one set"):
        command.build_report("x", SyntheticPlant(), sets=[], cases=cases())


def test_default_sets_are_the_available_ones_in_paper_order():
    from controllers.definitions import available_sets

    assert command.default_sets() == tuple(s for s in ("mu", "pi", "published") if s in available_sets())
    assert command.default_sets()[-2:] == ("pi", "published")


def test_the_report_on_worker_processes_equals_the_report_in_one_process(native_fmus, tmp_path):
    """The runs, references and loop rows made on one worker process per core give the report that one process
    running them one after another gives, to the digit: only the wall times and the command line differ."""
    import re
    import subprocess
    import sys

    texts = {}
    for mode in ("serial", "workers"):
        argv = [sys.executable, "-m", "cosim.cli", "report", "--quick", "--stop", "1.5", "--set", "pi",
                "--fmu-dir", str(native_fmus), "--out", str(tmp_path / mode)] + (["--serial"] if mode == "serial" else [])
        done = subprocess.run(argv, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
        text = (tmp_path / mode / "report.md").read_text()
        text = text.split("## Timing")[0] if "## Timing" in text else text
        texts[mode] = re.sub(r"Generated by `[^`]*`", "", text)
    assert texts["workers"] == texts["serial"]
