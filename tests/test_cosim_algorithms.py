"""The algorithms on a loop of two lags with direct feed-through, against its closed-form continuous solution.

Every algorithm holds inputs over a macro step, so each is first order in the step: its error halves when the
step halves. The time-integrated error (L1) shows this for all three; the largest error does too for the
iterative algorithm, while Jacobi and Gauss-Seidel keep an error of the size of the algebraic jump for the one
or two samples after the reference step (their inputs lag the algebraic loop by a step).
"""
import numpy as np
import pytest

from cosim.master.algorithms import GaussSeidel, Iterative, connection_order, make_algorithm
from cosim.master.errors import CosimError
from cosim.master.execution import Execution
from cosim.master.observers import TimeSeriesRecorder
from cosim.master.ssp import read_system
from cosim.master.structure import Component, Connection, System, SystemStructure
from fmus_for_tests.support import (LOOP, LOOP_CONNECTIONS, build_lag_fmu, lag_fmu, loop_reference,  # noqa: F401
                                    loop_ssp, ssd_text, write_ssp)

STOP = 2.0
EVENT = LOOP["a"]["step_time"]


@pytest.fixture(scope="module")
def execution(loop_ssp):
    ex = Execution(read_system(loop_ssp))
    yield ex
    ex.close()


def _run(ex, algorithm, step, stop=STOP, **kw):
    rec = TimeSeriesRecorder(["a.y", "b.y"])
    ex.run(algorithm if not isinstance(algorithm, str) else make_algorithm(algorithm), step=step, stop=stop,
           observers=[rec], **kw)
    return rec.series()


def _errors(series, step):
    ref = loop_reference(series.time)
    e = np.maximum(np.abs(series["a.y"] - ref["a.y"]), np.abs(series["b.y"] - ref["b.y"]))
    return e.sum() * step, e.max(), e


@pytest.mark.parametrize("name", ["jacobi", "gauss-seidel", "iterative"])
def test_first_order_convergence_to_the_closed_form(execution, name):
    steps = (0.01, 0.005, 0.0025)
    l1 = [_errors(_run(execution, name, h), h)[0] for h in steps]
    for coarse, fine in zip(l1, l1[1:]):
        assert 1.8 < coarse / fine < 2.2, l1
    assert l1[-1] < 3e-3


def test_iterative_max_error_is_first_order_and_the_others_keep_the_jump(execution):
    worst = {}
    for name in ("jacobi", "gauss-seidel", "iterative"):
        worst[name] = [_errors(_run(execution, name, h), h)[1] for h in (0.01, 0.005, 0.0025)]
    it = worst["iterative"]
    assert 1.8 < it[0] / it[1] < 2.2 and 1.8 < it[1] / it[2] < 2.2
    jump = LOOP["a"]["D"] * LOOP["a"]["step_size"] / (1 - LOOP["a"]["D"] * LOOP["b"]["D"])  # a.y's jump at 0.3 s
    for name in ("jacobi", "gauss-seidel"):
        assert min(worst[name]) > 0.1 * jump  # does not shrink with the step: the lagged algebraic loop
    # away from the jump, Gauss-Seidel is first order in the largest error too
    errs = []
    for h in (0.01, 0.005, 0.0025):
        s = _run(execution, "gauss-seidel", h)
        errs.append(_errors(s, h)[2][np.abs(s.time - EVENT) > 2.5 * h].max())
    assert 1.7 < errs[0] / errs[1] < 2.3 and 1.7 < errs[1] / errs[2] < 2.3


def test_newton_and_fixed_point_reach_the_same_coupling(execution):
    a = _run(execution, Iterative(method="newton", tolerance=1e-12), 0.01)
    b = _run(execution, Iterative(method="fixed-point", tolerance=1e-12, max_iterations=200), 0.01)
    # each converges every step to within its 1e-12 tolerance of the same fixed point; the loop is stable, so
    # step errors add at most linearly over the 100 steps: <= 1e-10
    assert np.max(np.abs(a.values - b.values)) < 1e-10


def test_newton_solves_a_loop_fixed_point_iteration_cannot(tmp_path, lag_fmu):
    params = {"a": {**LOOP["a"], "D": 2.0, "x0": 0.0}, "b": {**LOOP["b"], "D": -0.8}}  # loop gain -1.6
    ssp = write_ssp(tmp_path / "strong.ssp", ssd_text({"a": "lag.fmu", "b": "lag.fmu"}, LOOP_CONNECTIONS,
                                                       parameters=params), {"lag.fmu": lag_fmu})
    with Execution(read_system(ssp)) as ex:
        worst = []
        for h in (0.01, 0.005):
            s = _run(ex, Iterative(method="newton"), h, stop=1.0)
            ref = loop_reference(s.time, params["a"], params["b"])
            worst.append(np.max(np.abs(s["a.y"] - ref["a.y"])))
        assert 1.8 < worst[0] / worst[1] < 2.2 and worst[1] < 0.04
        with pytest.raises(CosimError) as info:
            _run(ex, Iterative(method="fixed-point", max_iterations=30), 0.01, stop=1.0)
    message = str(info.value)
    assert "did not converge in the step from t = 0.29 s to 0.3 s" in message
    assert "after 30 iterations the coupling residual of" in message and "tolerance 1e-10" in message
    assert str(ssp) in message and "\n" not in message


def test_iterative_needs_state_handling(tmp_path):
    from fmus_for_tests.support import LAG_SCRIPT, build_test_fmu

    fmu = build_test_fmu(LAG_SCRIPT, tmp_path / "nostate", canGetAndSetFMUstate="false")
    ssp = write_ssp(tmp_path / "s.ssp", ssd_text({"a": "lag.fmu", "b": "lag.fmu"}, LOOP_CONNECTIONS,
                                                 parameters=LOOP), {"lag.fmu": fmu})
    with Execution(read_system(ssp)) as ex:
        with pytest.raises(CosimError, match="component 'a' .* cannot save and restore its state"):
            _run(ex, "iterative", 0.01)
        _run(ex, "gauss-seidel", 0.01)  # the others do not need it


def test_instances_are_reused_across_runs(execution):
    handles = {n: s.c.value for n, s in execution.simulators.items()}
    first = _run(execution, "gauss-seidel", 0.01)
    other = _run(execution, "gauss-seidel", 0.01, parameters={"a.K": 2.0})
    again = _run(execution, "gauss-seidel", 0.01)
    assert {n: s.c.value for n, s in execution.simulators.items()} == handles
    assert np.array_equal(first.values, again.values)  # reset leaves nothing of the previous run
    assert not np.allclose(first.values, other.values)


def test_gauss_seidel_order_from_the_connection_graph():
    def system(components, connections):
        st = SystemStructure("s", "f", tuple(Component(c, "", None) for c in components),
                             tuple(Connection(*c) for c in connections))
        return System(st, {})

    star = [("plant", "y1", "k1", "u"), ("k1", "y", "plant", "u1"), ("plant", "y2", "k2", "u"),
            ("k2", "y", "plant", "u2"), ("plant", "y3", "k3", "u"), ("k3", "y", "plant", "u3")]
    assert connection_order(system(["k1", "k2", "plant", "k3"], star)) == ["plant", "k1", "k2", "k3"]
    chain = [("a", "y", "b", "u"), ("b", "y", "c", "u")]
    assert connection_order(system(["c", "b", "a"], chain)) == ["a", "b", "c"]
    mixed = [("src", "y", "x", "u"), ("x", "y", "z", "u"), ("z", "y", "x", "v"), ("z", "w", "sink", "u")]
    assert connection_order(system(["sink", "z", "x", "src"], mixed)) == ["src", "x", "z", "sink"]


def test_gauss_seidel_order_matters_and_can_be_given(execution):
    ab = _run(execution, GaussSeidel(order=["a", "b"]), 0.01)
    ba = _run(execution, GaussSeidel(order=["b", "a"]), 0.01)
    assert not np.allclose(ab.values, ba.values)
    for s in (ab, ba):
        assert _errors(s, 0.01)[0] < 0.01
    with pytest.raises(CosimError, match="must name every component"):
        _run(execution, GaussSeidel(order=["a"]), 0.01)


def test_unknown_algorithm():
    with pytest.raises(CosimError, match="unknown algorithm 'rk4'; choose one of: jacobi, gauss-seidel, iterative"):
        make_algorithm("rk4")


@pytest.mark.parametrize("name", ["jacobi", "gauss-seidel"])
def test_multirate_with_unit_multiples_is_the_single_rate_run(execution, name):
    a = _run(execution, name, 0.01)
    b = _run(execution, name, 0.01, steps={"a": 0.01, "b": 0.01})
    assert np.array_equal(a.values, b.values)


@pytest.mark.parametrize("name", ["jacobi", "gauss-seidel"])
def test_multirate_error_grows_with_the_slow_step(execution, name):
    base = _run(execution, name, 0.001)
    d = {}
    for m in (5, 10, 20):
        s = _run(execution, name, 0.001, steps={"b": m * 0.001})
        d[m] = _errors(s, 0.001)[0] - _errors(base, 0.001)[0]
    assert d[5] > 0 and 1.5 < d[10] / d[5] < 2.6 and 1.5 < d[20] / d[10] < 2.6, d


def test_iterative_refuses_multirate(execution):
    with pytest.raises(CosimError, match="needs one communication step for all components"):
        _run(execution, "iterative", 0.01, steps={"b": 0.02})
