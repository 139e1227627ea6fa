"""Controller definitions: the printed numbers, the sign convention, metadata and the mu design file."""
import json

import control
import numpy as np
import pytest

from controllers import definitions as d
from controllers.definitions import controller_set
from numerics import EPS, factored_bound, response_with_bound
from plant.errors import UserInputError


def _gain_at(sys, w):
    return complex(control.evalfr(sys, 1j * w))


def _assert_realises(system, printed, w, operations):
    """The realisation's G(jw) equals the printed factored form within both rounding bounds (numerics.py).

    The bound comes from the evaluation's componentwise condition number, not from one library's evaluator:
    control.evalfr (slycot TB05AD) loses up to 2.7e-7 relative on Kpe2 at 0.01 rad/s depending on the release,
    while this bound is 5e-10 there (the observed error of the LU evaluation is 2e-11)."""
    g, bound = response_with_bound(system, w)
    assert abs(g - printed) <= bound + factored_bound(printed, operations), (w, g, printed, bound)


def test_published_kpe2_is_minus_the_printed_transfer_function():
    k = controller_set("published")["kpe2"]
    for w in (0.01, 0.3, 2.0, 50.0, 3e4):
        s = 1j * w
        printed = 0.011 * (s + 176.9) * (s + 2.316) * (s + 0.1244) / (s * (s + 2.579) * (s + 10000))
        _assert_realises(k.system, -printed, w, operations=7)
    # A is block triangular with the section denominators on its diagonal blocks (s, s + 2.579, s + 10000): its
    # eigenvalues are those roots up to eps * ||A|| ~ 2e-12 (balancing is an exact similarity); 1e-9 leaves room
    # for the eigenvalue condition number of the non-normal coupling (< 1e3 here).
    assert sorted(np.linalg.eigvals(k.matrices[0]).real) == pytest.approx([-10000, -2.579, 0.0], abs=1e-9)
    assert float(k.matrices[3][0, 0]) == pytest.approx(-0.011, rel=4 * EPS)  # D = -0.011 * 1: one rounding
    assert k.biproper


def test_published_kpe2_is_too_weak_to_track_as_the_spec_says():
    k = controller_set("published")["kpe2"]
    gains = [abs(_gain_at(k.system, w)) for w in np.logspace(-1, np.log10(30), 50)]
    assert max(gains) < 3e-4


def test_published_kvdc_reads_1406_as_s_plus_1406():
    k = controller_set("published")["kvdc"]
    for w in (0.05, 1.0, 5.7, 40.0):
        s = 1j * w
        printed = (30390 * (s + 2.88) * (s + 1.406) * (s * s + 0.9035 * s + 3.203)
                   / (s * (s + 30.31) * (s + 9.35) * (s * s + 0.8 * s + 32.94)))
        _assert_realises(k.system, -printed, w, operations=15)  # 9 products/quotients, 2 x 3 in the quadratics
    assert k.order == 5 and not k.biproper


def test_pi_set_gains_and_signs():
    c = controller_set("pi")
    for slot, kp, ki in (("kpe2", 0.5385, 1.8259), ("kvdc", 0.398, 0.5778)):
        A, B, C, D = c[slot].matrices
        assert A.tolist() == [[0.0]]  # an exact integrator
        assert float(D[0, 0]) == -kp and float((C @ B)[0, 0]) == -ki  # K = -(kp + ki/s)


def test_damping_controller_shared_and_positive():
    kd = [controller_set(s)["damping"] for s in ("published", "pi")]
    for w in (0.1, 7.9, 100.0):
        s = 1j * w
        printed = 536.0145 * s * (s + 3.656) / ((s + 0.1) * (s + 4.5))
        for k in kd:
            _assert_realises(k.system, printed, w, operations=5)
    assert all(np.array_equal(kd[0].matrices[i], kd[1].matrices[i]) for i in range(4))


def test_metadata_names_wiring_units_and_source():
    for set_name in ("published", "pi"):
        c = controller_set(set_name)
        assert set(c) == set(d.SLOTS)
        assert (c["kpe2"].input, c["kpe2"].output, c["kpe2"].units) == ("plant.dPe2", "plant.dmB_kpe2", ("pu", "pu"))
        assert (c["kvdc"].input, c["kvdc"].output, c["kvdc"].units) == ("plant.dVdc", "plant.ddeltaE", ("pu", "rad"))
        assert (c["damping"].input, c["damping"].output) == ("plant.dw", "plant.dmB_damping")
        for k in c.values():
            assert k.set_name == set_name and "Taher" in k.source and k.sign
            assert k.slot in k.describe()


def test_unknown_set_is_a_user_error():
    with pytest.raises(UserInputError, match="unknown controller set"):
        controller_set("lqr")


def test_mu_set_unavailable_without_design_file(tmp_path):
    with pytest.raises(d.ControllerSetUnavailable, match="does not exist"):
        d.mu_set(tmp_path / "mu.json")


def test_mu_set_from_design_file(tmp_path):
    path = tmp_path / "mu.json"
    path.write_text(json.dumps({
        "kpe2": {"A": [[-1.0, 0.0], [1.0, -2.0]], "B": [[1.0], [0.0]], "C": [[0.0, -3.0]], "D": [[0.0]],
                 "mu_upper_bound": 0.5},
        "kvdc": {"A": [[0.0]], "B": [[1.0]], "C": [[-0.5]], "D": [[-0.1]]},
    }))
    c = d.mu_set(path)
    assert c["kpe2"].order == 2 and c["kpe2"].metadata == {"mu_upper_bound": 0.5}
    # G(0) = -C A^-1 B with A^-1 B = -(1, 1/2): exact binary numbers, so any solver is within a few eps of -1.5
    assert _gain_at(c["kpe2"].system, 0.0) == pytest.approx(-1.5, rel=10 * EPS)
    assert c["kvdc"].biproper and c["damping"].set_name == "mu"


def test_mu_set_rejects_malformed_file(tmp_path):
    path = tmp_path / "mu.json"
    path.write_text(json.dumps({"kpe2": {"A": [[1.0]]}}))
    with pytest.raises(UserInputError, match="no state space"):
        d.mu_set(path)
    path.write_text("{not json")
    with pytest.raises(UserInputError, match="cannot read"):
        d.mu_set(path)


@pytest.mark.parametrize("n1, n2", [(2, 1), (0, 3), (3, 0), (4, 2)])
def test_a_series_connection_equals_python_controls_bit_for_bit(n1, n2):
    """controllers/realisation.py builds the sets without python-control; python-control's ``series`` and sign
    change of the same two sections give the same matrices bit for bit (same state order, same products), so the
    sets' matrices are the ones python-control gave before."""
    from controllers.realisation import Realisation

    rng = np.random.default_rng(n1 * 10 + n2)
    a, b = (Realisation.of(rng.normal(size=(n, n)), rng.normal(size=(n, 1)), rng.normal(size=(1, n)),
                           rng.normal(size=(1, 1))) for n in (n1, n2))
    ours, theirs = -a.then(b), -control.series(a.to_control(), b.to_control())
    for m in "ABCD":
        assert np.array_equal(getattr(ours, m), np.asarray(getattr(theirs, m), float)), m
