"""The scenario catalogue: the paper's cases, their FMU parameters (docs/contracts.md) and user errors."""
import ast
import pathlib

import pytest

from cosim.study import scenarios
from cosim.master.errors import CosimError


def test_catalogue_holds_the_papers_cases():
    labels = [c.label for c in scenarios.cases()]
    assert labels == [
        "pe2-step@nominal",
        "pe2-step@heavy",
        "pe2-step@very-heavy",
        "pm-step@nominal",
        "pm-step@heavy",
        "pm-step@very-heavy",
        "fault-10ms@nominal",
        "fault-15ms@nominal",
        "fault-12ms@heavy",
    ]
    assert [c.figure for c in scenarios.cases("pe2-step")] == ["Fig. 13", "Fig. 14", "Fig. 15"]
    assert scenarios.get_scenario("fault").loads == ("nominal", "heavy")
    assert scenarios.get_scenario("fault").models == ("nonlinear",)
    assert all(c.model == "nonlinear" for c in scenarios.cases())


def test_steps_and_timing():
    for case in scenarios.cases():
        assert case.event_time == 1.0 and case.stop_time == 16.0  # 15 s after the disturbance, the paper's window
        assert case.settling_band == pytest.approx(0.002)
    pe2, pm, fault = (scenarios.get_case(x) for x in ("pe2-step@heavy", "pm-step@nominal", "fault-12ms@heavy"))
    assert (pe2.pe2_ref_step, pe2.pm_step, pe2.fault_duration) == (0.1, 0.0, 0.0)
    assert (pm.pe2_ref_step, pm.pm_step, pm.fault_duration) == (0.0, 0.1, 0.0)
    assert (fault.pe2_ref_step, fault.pm_step, fault.fault_duration) == (0.0, 0.0, 0.012)
    assert fault.short_title == "12 ms, heavy loading" and pe2.short_title == "heavy loading"
    assert fault.clearing_time == pytest.approx(1.012) and pe2.clearing_time is None
    # recovery (|dw| < 1e-4 within 10 s of clearing) fits inside every fault run
    assert all(c.stop_time - c.clearing_time >= 10.0 for c in scenarios.cases("fault"))


def test_fmu_parameters_follow_the_contract():
    params = scenarios.get_case("fault-15ms@nominal").fmu_parameters()
    assert params == {
        "plant.load": 0,
        "plant.linear": False,
        "plant.pm_step_time": 1.0,
        "plant.pm_step_size": 0.0,
        "plant.fault_start": 1.0,
        "plant.fault_duration": 0.015,
        "kpe2.ref_step_time": 1.0,
        "kpe2.ref_step_size": 0.0,
        "kvdc.ref_step_time": 1.0,
        "kvdc.ref_step_size": 0.0,
        "damping.ref_step_time": 1.0,
        "damping.ref_step_size": 0.0,
    }
    step = scenarios.get_case("pe2-step@very-heavy").with_model("linear").fmu_parameters()
    assert step["plant.load"] == 2 and step["plant.linear"] is True and step["kpe2.ref_step_size"] == 0.1
    assert scenarios.get_case("pm-step@heavy").fmu_parameters()["plant.pm_step_size"] == 0.1
    assert {k.split(".")[0] for k in params} == {"plant", "kpe2", "kvdc", "damping"}


def test_paper_axes_are_kept_for_comparison():
    fig13 = scenarios.get_case("pe2-step@nominal").paper
    assert fig13["window_s"] == 15.0 and fig13["axes"]["dw"] == (-2.5e-4, 0.5e-4)
    assert scenarios.get_case("fault-12ms@heavy").paper["window_s"] == 5.0


def test_unknown_names_list_the_valid_ones():
    with pytest.raises(CosimError, match=r"unknown scenario 'step'; valid scenarios: pe2-step, pm-step, fault$"):
        scenarios.get_scenario("step")
    with pytest.raises(CosimError, match="valid loadings: nominal, heavy, very-heavy"):
        scenarios.cases("pm-step", load="light")
    with pytest.raises(CosimError, match="applies to: nominal, heavy"):
        scenarios.cases("fault", load="very-heavy")
    with pytest.raises(CosimError, match="nonlinear"):
        scenarios.get_case("fault-10ms@nominal").with_model("linear")
    with pytest.raises(CosimError, match="after the disturbance"):
        scenarios.get_case("pm-step@nominal").with_stop_time(0.5)
    with pytest.raises(CosimError, match="valid cases"):
        scenarios.get_case("fault@nominal")
    assert "\n" not in str(pytest.raises(CosimError, scenarios.get_scenario, "x").value)


def test_reduced_stop_time_keeps_the_rest():
    case = scenarios.get_case("pe2-step@nominal")
    short = case.with_stop_time(4.0)
    assert short.stop_time == 4.0 and short.label == case.label and short.fmu_parameters() == case.fmu_parameters()


def test_catalogue_imports_no_fmi_and_no_plant():
    source = pathlib.Path(scenarios.__file__).read_text()
    imported = {
        (n.module or "") if isinstance(n, ast.ImportFrom) else a.name
        for n in ast.walk(ast.parse(source))
        if isinstance(n, (ast.Import, ast.ImportFrom))
        for a in n.names
    }
    assert not {m for m in imported if m.split(".")[0] in {"fmpy", "pythonfmu", "plant", "controllers"}}
