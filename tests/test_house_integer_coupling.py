"""Issue 13, defect 5: the iterative algorithm transfers Integer (and Boolean) connections also when a system has
no Real coupling at all (it used to take one pass without any transfer: the input kept its initial value)."""
from __future__ import annotations

import numpy as np
import pytest

from cosim.master import Master
from fmus_for_tests.support import HERE, ssd_text, write_ssp


@pytest.fixture(scope="module")
def counter_ssp(tmp_path_factory):
    from fmus_for_tests.support import build_test_fmu

    dest = tmp_path_factory.mktemp("counter")
    fmu = build_test_fmu(HERE / "cosim_test_counter.py", dest, needsExecutionTool="false", canGetAndSetFMUstate="true")
    ssd = ssd_text({"a": "counter.fmu", "b": "counter.fmu"}, [("a", "count", "b", "k")],
                   parameters={"a": {"k": 0}}, stop=0.1, step=0.01)
    return write_ssp(dest / "counter.ssp", ssd, {"counter.fmu": fmu})


@pytest.mark.parametrize("algorithm", ["iterative", "jacobi", "gauss-seidel"])
def test_integer_only_coupling_is_transferred(counter_ssp, algorithm):
    with Master(counter_ssp, record=["a.count", "b.seen"]) as master:
        result = master.run(algorithm=algorithm)
    n = np.arange(11)
    np.testing.assert_array_equal(result.series["a.count"], n)
    # b steps over [t_n, t_(n+1)] with k = a.count of t_n (Jacobi, iterative: no Real to iterate on) or of t_(n+1)
    # (Gauss-Seidel steps a first and hands its fresh count on)
    expected = np.concatenate([[0], n[1:] if algorithm == "gauss-seidel" else n[:-1]])
    np.testing.assert_array_equal(result.series["b.seen"], expected)
