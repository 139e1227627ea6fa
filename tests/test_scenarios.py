"""The scenario catalogue: the paper's cases, their FMU parameters (docs/contracts.md) and user errors."""
import ast
import pathlib

import pytest
from numerics import EPS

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
        assert case.settling_band == pytest.approx(0.002, rel=4 * EPS)  # 2 % of 0.1 pu: one product, one rounding
    pe2, pm, fault = (scenarios.get_case(x) for x in ("pe2-step@heavy", "pm-step@nominal", "fault-12ms@heavy"))
    assert (pe2.pe2_ref_step, pe2.pm_step, pe2.fault_duration) == (0.1, 0.0, 0.0)
    assert (pm.pe2_ref_step, pm.pm_step, pm.fault_duration) == (0.0, 0.1, 0.0)
    assert (fault.pe2_ref_step, fault.pm_step, fault.fault_duration) == (0.0, 0.0, 0.012)
    assert fault.short_title == "12 ms, heavy loading" and pe2.short_title == "heavy loading"
    # 1 s + 12 ms: one rounded sum
    assert fault.clearing_time == pytest.approx(1.012, rel=2 * EPS) and pe2.clearing_time is None
    # recovery (|dw| < 1e-4 within 10 s of clearing) fits inside every fault run
    assert all(c.stop_time - c.clearing_time >= 10.0 for c in scenarios.cases("fault"))


def _load_codes_in_contract() -> dict[str, int]:
    """The plant FMU's ``load`` codes as docs/contracts.md writes them: "`load` (0 nominal, 1 heavy, 2 very-heavy"."""
    import re

    text = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "contracts.md").read_text()
    listed = re.search(r"`load` \(([^)]*)", text).group(1)
    return {name: int(code) for code, name in re.findall(r"(\d) ([a-z-]+)", listed)}


def test_fmu_parameters_follow_the_contract(built_fmus):
    """Each binding names a parameter the FMU declares, with its type, and carries the case's own numbers (the
    loading code from docs/contracts.md); checked against the built FMUs, not a copy of the dict."""
    from fmpy import read_model_description

    from cosim.study.runner import slot_fmus
    from cosim.study.setspec import SetSpec

    declared = {inst: {v.name: v for v in read_model_description(str(built_fmus / f"{fmu}.fmu")).modelVariables}
                for inst, fmu in slot_fmus(SetSpec.uniform("pi")).items()}
    codes = _load_codes_in_contract()
    assert codes == {"nominal": 0, "heavy": 1, "very-heavy": 2, "custom": 3}
    kinds = {bool: "Boolean", int: "Integer", float: "Real"}
    for case in (*scenarios.cases(), scenarios.get_case("pe2-step@very-heavy").with_model("linear")):
        params = case.fmu_parameters()
        assert {k.split(".")[0] for k in params} == set(declared)         # every FMU of the set, nothing else
        for key, value in params.items():
            inst, name = key.split(".")
            v = declared[inst][name]
            assert v.causality == "parameter" and v.type == kinds[type(value)], key
        assert params["plant.load"] == codes[case.load] and params["plant.linear"] is (case.model == "linear")
        assert params["plant.pm_step_time"] == case.event_time and params["plant.pm_step_size"] == case.pm_step
        assert params["plant.fault_start"] == case.event_time
        assert params["plant.fault_duration"] == case.fault_duration
        assert params["kpe2.ref_step_size"] == case.pe2_ref_step and params["kpe2.ref_step_time"] == case.event_time
        for slot in ("kvdc", "damping"):                                   # their references never step
            assert params[f"{slot}.ref_step_size"] == 0.0 and params[f"{slot}.ref_step_time"] == case.event_time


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
