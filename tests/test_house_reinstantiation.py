"""Issue 13, defect 1: an FMU whose fmi2Reset fails is freed and instantiated again before the second run; the
algorithm must then step the new instances (it used to keep the old handles and partial functions, bound before
``initialize()``, and stepped freed memory without an error)."""
from __future__ import annotations

import numpy as np
import pytest

from cosim.master.algorithms import make_algorithm
from cosim.master.execution import Execution
from cosim.master.observers import TimeSeriesRecorder
from cosim.master.ssp import read_system
from tests.fmus_for_tests.support import HERE, ssd_text, write_ssp



@pytest.fixture(scope="module")
def noreset_fmu(tmp_path_factory):
    from pythonfmu.builder import FmuBuilder

    dest = tmp_path_factory.mktemp("noreset")
    return FmuBuilder.build_FMU(HERE / "cosim_test_noreset.py", dest=dest, needsExecutionTool="false")


def _loop_ssp(fmu, folder, a, b):
    """Lags ``a`` (T = 0.3 s, x0 = 1) and ``b`` (T = 0.7 s, x0 = -0.5) in a loop; instance names are fresh per
    test, since the FMU counts constructions per name (every second one is a reset, refused)."""
    ssd = ssd_text({a: "noreset.fmu", b: "noreset.fmu"}, [(a, "y", b, "u"), (b, "y", a, "u")],
                   parameters={a: {"T": 0.3, "x0": 1.0}, b: {"T": 0.7, "x0": -0.5}}, stop=1.0, step=0.01)
    return write_ssp(folder / "loop.ssp", ssd, {"noreset.fmu": fmu})


def _closed_form(t):
    """The Jacobi recursion of the loop, written out: x_a' = x_a e_a + (1-e_a) x_b(n), and the same for b."""
    ea, eb = np.exp(-0.01 / 0.3), np.exp(-0.01 / 0.7)
    xa, xb, out = 1.0, -0.5, [(1.0, -0.5)]
    for _ in range(len(t) - 1):
        xa, xb = ea * xa + (1 - ea) * xb, eb * xb + (1 - eb) * xa
        out.append((xa, xb))
    return np.array(out)


@pytest.mark.parametrize("name", ["jacobi", "gauss-seidel"])
def test_second_run_after_failed_reset_steps_the_new_instances(noreset_fmu, tmp_path, name):
    a, b = f"a_{name[0]}", f"b_{name[0]}"
    system = read_system(_loop_ssp(noreset_fmu, tmp_path, a, b))
    with Execution(system, observe=[f"{a}.y", f"{b}.y"]) as ex:
        series = []
        for _ in range(2):
            recorder = TimeSeriesRecorder([f"{a}.y", f"{b}.y"])
            algorithm = make_algorithm(name)
            ex.run(algorithm, step=0.01, stop=1.0, observers=[recorder])
            series.append(recorder.series())
            # the plan the algorithm stepped holds the instance handles the simulators have now
            planned = {sim.name: c for sim, _, _, c, *_ in getattr(algorithm, "_fast", [])}
            for n, c in planned.items():
                assert c is ex.simulators[n].c
        assert all(s.state == "terminated" for s in ex.simulators.values())
    first, second = series
    np.testing.assert_array_equal(second[f"{a}.y"], first[f"{a}.y"])   # same FMUs, same inputs: bit for bit
    np.testing.assert_array_equal(second[f"{b}.y"], first[f"{b}.y"])
    if name == "jacobi":  # and both are the right numbers (exact recursion; only rounding differs, ~1e-16)
        ref = _closed_form(first.time)
        np.testing.assert_allclose(first[f"{a}.y"], ref[:, 0], rtol=0, atol=1e-14)
        np.testing.assert_allclose(first[f"{b}.y"], ref[:, 1], rtol=0, atol=1e-14)
