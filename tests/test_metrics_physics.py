"""The indices and the stability verdict on the real closed loop, solved by the monolithic reference.

Independent references: the linear closed loop's eigenvalues (stability), the printed-Kpe2 finding of spec §6,
and the recovery criterion of issue 6 (|dw| below 1e-4 pu within 10 s of clearing).
"""
import numpy as np
import pytest

from cosim.study import metrics
from cosim.study.runner import monolithic_run_case
from cosim.study.monolithic import closed_loop_eigenvalues, is_stable
from cosim.study.scenarios import cases, get_case
from cosim.study.setspec import parse_set_spec

STEP_CASES = [c.label for c in cases("pe2-step")] + [c.label for c in cases("pm-step")]


@pytest.mark.parametrize("spec", ["pi", "off,damping=pi"])
@pytest.mark.parametrize("label", STEP_CASES)
def test_pi_and_damping_only_are_stable_in_every_step_case(label, spec):
    case = get_case(label).with_model("linear")
    t, signals = monolithic_run_case(case, parse_set_spec(spec))
    summary = metrics.summarize(t, signals, case)
    assert summary["stable"] is True
    assert all(v is None or np.isfinite(v) for k, v in summary.items() if k != "stable")
    # the verdict (an envelope fit of the simulated record) agrees with the linear closed loop's eigenvalues,
    # which have a margin: the slowest decays at >= 0.03 1/s (eig error ~ eps ||A|| cond, < 1e-9 here)
    eig = closed_loop_eigenvalues(_slots(spec), case.fmu_parameters())
    assert max(eig.real) < -0.03, (label, spec, max(eig.real))


def _slots(spec: str) -> dict:
    """slot -> Controller of a set spec such as "pi" or "off,damping=pi" (the slots it does not turn off)."""
    from controllers.definitions import controller_set

    parsed = parse_set_spec(spec)
    chosen = {"kpe2": parsed.kpe2, "kvdc": parsed.kvdc, "damping": parsed.damping}
    return {slot: controller_set(name)[slot] for slot, name in chosen.items() if name}


def test_verdict_matches_the_eigenvalues_on_a_slowly_unstable_loop():
    # The printed Kvdc alone at heavy loading has an eigenvalue at +0.0187 +- 5.69j 1/s (growth x1.3 in 15 s).
    case = get_case("pm-step@heavy").with_model("linear")
    spec = parse_set_spec("kpe2=off,kvdc=published,damping=off")
    t, signals = monolithic_run_case(case, spec)
    verdict = metrics.stability(t, {k: signals[f"plant.{k}"] for k in metrics.SIGNALS}, case.event_time)
    assert not verdict.stable
    assert verdict.growing_modes[0].real == pytest.approx(0.0187, abs=5e-4)
    from controllers.definitions import controller_set

    eig = closed_loop_eigenvalues({"kvdc": controller_set("published")["kvdc"]}, case.fmu_parameters())
    # the named pair, to half a unit of its last printed digit (the eigenvalues themselves are exact to ~1e-12)
    top = eig[np.argmax(eig.real)]
    assert top.real == pytest.approx(0.0187, abs=5e-5) and abs(top.imag) == pytest.approx(5.69, abs=5e-3)
    # the fitted rate from the 15 s record: a rate error of 5e-4 1/s is a 0.75 % envelope change over 15 s, the
    # size of the other (decaying, -0.57 1/s) modes' leftover in the envelope after the first seconds
    assert not is_stable(eig) and max(eig.real) == pytest.approx(verdict.growing_modes[0].real, abs=5e-4)


def test_slow_pi_mode_is_judged_stable_at_heavy_loading():
    # PI at heavy loading: -0.056 +- 0.267j 1/s, a 23.5 s period -- the envelope alone would call it growing.
    case = get_case("pm-step@heavy").with_model("linear")
    t, signals = monolithic_run_case(case, parse_set_spec("pi"))
    verdict = metrics.stability(t, {k: signals[f"plant.{k}"] for k in metrics.SIGNALS}, case.event_time)
    assert verdict.stable
    eig = closed_loop_eigenvalues(_slots("pi"), case.fmu_parameters())
    slowest = eig[np.argmax(eig.real)]
    # the named pair, to half a unit of its last printed digit (eig error ~ eps ||A|| cond, < 1e-9)
    assert slowest.real == pytest.approx(-0.056, abs=5e-4) and abs(slowest.imag) == pytest.approx(0.267, abs=5e-4)
    assert 2 * np.pi / abs(slowest.imag) > 15.0  # a period longer than the 15 s record, as the comment says


def test_printed_kpe2_does_not_track():
    case = get_case("pe2-step@nominal").with_model("linear")
    t, signals = monolithic_run_case(case, parse_set_spec("published"))
    summary = metrics.summarize(t, signals, case)
    assert summary["stable"] is True and summary["settling_time_Pe2_s"] is None
    assert abs(signals["plant.dPe2"][-1]) < 1e-3  # spec §6: < 0.001 pu in 15 s after a 0.1 pu step
    assert summary["IAE_Pe2"] == pytest.approx(0.1 * 15, rel=0.01)  # error 0.1 ± 1e-3 pu for 15 s


@pytest.mark.parametrize("label, spec", [(c.label, "off,damping=pi") for c in cases("fault")])
def test_fault_cases_recover(label, spec):
    # (the PI set's fault runs take ~20 s each under Radau; the co-simulation acceptance tests cover them)
    case = get_case(label)
    t, signals = monolithic_run_case(case, parse_set_spec(spec))
    summary = metrics.summarize(t, signals, case)
    assert summary["stable"] is True
    recovery = metrics.settling_time(t, signals["plant.dw"], case.clearing_time, 0.0, 1e-4)  # |dw| < 1e-4 pu
    assert recovery is not None and recovery < 10.0
