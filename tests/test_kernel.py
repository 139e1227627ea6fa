"""The LTI stepping kernel against independent forced-response solvers (python-control, SciPy)."""
import json

import control
import numpy as np
import pytest
from scipy import signal

from controllers.definitions import controller_set
from controllers.lti_kernel import LtiKernel, MAX_UNROLLED_ORDER, zoh_discretise

ALL = [(s, slot) for s in ("published", "pi") for slot in ("kpe2", "kvdc", "damping")]


def _run(kernel, u, h):
    """Kernel output at t_k = k h for ZOH input u[k] held on [t_k, t_k+1) (output read with the current input)."""
    y = np.empty(len(u))
    for k, uk in enumerate(u):
        y[k] = kernel.output(uk)
        kernel.step(uk, h)
    return y


def _close(y, y_ref, tol=1e-12):
    scale = max(1.0, float(np.max(np.abs(y_ref))))
    assert np.max(np.abs(y - y_ref)) <= tol * scale, np.max(np.abs(y - y_ref)) / scale


@pytest.mark.parametrize("h", [1e-3, 1e-2])
@pytest.mark.parametrize("set_name,slot", ALL)
def test_step_response_equals_python_control(set_name, slot, h):
    ctrl = controller_set(set_name)[slot]
    t = np.arange(0, 3.0 + h / 2, h)
    u = np.full(t.shape, 0.1)  # a step at t = 0: ZOH and python-control's interpolation coincide exactly
    y_ref = control.forced_response(ctrl.system, T=t, U=u).outputs
    _close(_run(LtiKernel(*ctrl.matrices), u, h), y_ref)


@pytest.mark.parametrize("h", [1e-3, 1e-2])
@pytest.mark.parametrize("set_name,slot", ALL)
def test_zoh_sequence_equals_scipy_lsim(set_name, slot, h):
    ctrl = controller_set(set_name)[slot]
    rng = np.random.default_rng(7)
    t = np.arange(0, 400) * h
    u = np.repeat(rng.standard_normal(40) * 0.05, 10)  # piecewise constant over 10 steps
    _, y_ref, _ = signal.lsim(signal.StateSpace(*ctrl.matrices), u, t, interp=False)
    _close(_run(LtiKernel(*ctrl.matrices), u, h), y_ref)


@pytest.mark.parametrize("h", [1e-4, 1e-3, 1e-2, 0.1, 1.0])
def test_stiff_pole_exact_at_any_step(h):
    """Kpe2's pole at -10000: the kernel's first-order section decays exactly as exp(-10000 h)."""
    k = LtiKernel([[-1e4]], [[1e4]], [[1.0]], [[0.0]])  # 1/(1e-4 s + 1), unit DC gain
    x = 0.0
    for _ in range(5):
        k.step(1.0, h)
        x = 1.0 - (1.0 - x) * np.exp(-1e4 * h)
        assert k.get_state()[0] == pytest.approx(x, rel=1e-14, abs=1e-300)  # one exp and two flops per step: a few eps
    assert np.all(np.isfinite(k.get_state()))


def test_zoh_discretise_matches_cont2discrete():
    ctrl = controller_set("published")["kvdc"]
    A, B, C, D = ctrl.matrices
    Ad, Bd = zoh_discretise(A, B, 1e-3)
    Ad_ref, Bd_ref, *_ = signal.cont2discrete((A, B, C, D), 1e-3, method="zoh")
    # two expm-based discretisations: each backward stable to ~eps ||A h|| e^(||A h||), entries O(1): ~1e-15,
    # 1e-13 allows the Pade scaling-and-squaring's growth
    np.testing.assert_allclose(Ad, Ad_ref, rtol=0, atol=1e-13)
    np.testing.assert_allclose(Bd, Bd_ref, rtol=0, atol=1e-13)


@pytest.mark.parametrize("set_name,slot", ALL)
def test_state_get_set_continues_bit_identically(set_name, slot):
    ctrl = controller_set(set_name)[slot]
    rng = np.random.default_rng(3)
    u = rng.standard_normal(300)
    k = LtiKernel(*ctrl.matrices)
    _run(k, u[:100], 1e-3)
    saved = k.get_state()
    tail1 = _run(k, u[100:], 1e-3)
    k.set_state(json.loads(json.dumps(list(saved))))  # through JSON, as an FMU serialises it
    tail2 = _run(k, u[100:], 1e-3)
    assert np.array_equal(tail1, tail2)
    other = LtiKernel(*ctrl.matrices)  # a second kernel given the state continues identically too
    other.set_state(saved)
    assert np.array_equal(_run(other, u[100:], 1e-3), tail1)


def test_numpy_fallback_matches_unrolled_path():
    rng = np.random.default_rng(1)
    n = MAX_UNROLLED_ORDER + 2
    sys = control.rss(n, 1, 1, strictly_proper=False)
    big = LtiKernel(sys.A, sys.B, sys.C, sys.D)
    assert not big._unrolled
    t = np.arange(200) * 1e-3
    u = rng.standard_normal(200)
    _, y_ref, _ = signal.lsim(signal.StateSpace(sys.A, sys.B, sys.C, sys.D), u, t, interp=False)
    _close(_run(big, u, 1e-3), y_ref)


def test_mimo_kernel():
    A = np.array([[-1.0, 0.5], [0.0, -2.0]])
    B = np.eye(2)
    C = np.array([[1.0, 0.0], [1.0, 1.0]])
    D = np.array([[0.0, 1.0], [0.0, 0.0]])
    k = LtiKernel(A, B, C, D)
    t = np.arange(100) * 1e-2
    u = np.column_stack([np.ones(100), np.sin(t)])
    _, y_ref, _ = signal.lsim(signal.StateSpace(A, B, C, D), u, t, interp=False)
    y = []
    for uk in u:
        y.append(k.output(uk))
        k.step(uk, 1e-2)
    # the same recursion through two implementations: its matrices agree to 1e-13 (above), stable, O(1) outputs
    np.testing.assert_allclose(np.array(y), y_ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("h", [0.0, -1e-3, float("nan"), float("inf")])
def test_bad_step_length_is_refused(h):
    k = LtiKernel([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(ValueError, match="positive finite"):
        k.step(1.0, h)
    assert k.get_state() == (0.0,)


def test_direct_feedthrough_flag():
    c = controller_set("pi")
    assert LtiKernel(*c["kpe2"].matrices).direct_feedthrough
    assert not LtiKernel(*controller_set("published")["kvdc"].matrices).direct_feedthrough


def test_static_gain_has_no_state():
    k = LtiKernel([], [], [], [[-0.4]])
    assert k.n_states == 0 and k.direct_feedthrough
    k.step(1.0, 1e-3)
    assert k.get_state() == () and k.output(0.5) == -0.2
