"""The native controllers' matrix exponential (fmus/native/src/expm.c) against closed forms and a 50-digit
reference, for every controller's ZOH matrix at the step lengths in use."""
import math

import numpy as np
import pytest

from controllers.definitions import available_sets, controller_set
from fmus_for_tests.native import augmented, decimal_expm, expm_probe

U = np.finfo(float).eps / 2  # unit roundoff


def _normwise_bound(M):
    """Scaling and squaring with Pade 13 has backward error <= u (Higham 2005); the s squarings and the Pade solve
    amplify rounding by about ||M||_1 + n: allow 50 u (1 + ||M||_1) relative to max |exp(M)|."""
    return 50 * U * (1.0 + float(np.max(np.sum(np.abs(M), axis=0)))) + 50 * U * M.shape[0]


def test_rotation_generator_gives_cos_and_sin():
    for theta in (1e-6, 0.3, 2.0, 40.0):
        got = expm_probe(np.array([[0.0, theta], [-theta, 0.0]]))
        want = np.array([[math.cos(theta), math.sin(theta)], [-math.sin(theta), math.cos(theta)]])
        assert np.max(np.abs(got - want)) <= _normwise_bound(np.array([[0.0, theta], [-theta, 0.0]]))


def test_nilpotent_and_diagonal_closed_forms():
    N = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    assert np.max(np.abs(expm_probe(N) - np.array([[1.0, 1.0, 0.5], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]]))) <= 4 * U
    d = np.array([-10.0, -0.1, 0.0, 3.0])
    assert np.allclose(expm_probe(np.diag(d)), np.diag(np.exp(d)), rtol=20 * U * 10, atol=0.0)


CASES = [(s, slot, h) for s in available_sets() for slot in ("kpe2", "kvdc", "damping")
         for h in (2.5e-4, 1e-3, 5e-3, 0.1)]


@pytest.mark.parametrize("set_name,slot,h", CASES)
def test_zoh_matrix_of_every_controller_matches_50_digit_reference(set_name, slot, h):
    A, B, _, _ = controller_set(set_name)[slot].matrices
    aug = augmented(A, B, h)
    ref = decimal_expm(aug)
    got = expm_probe(aug)
    assert np.max(np.abs(got - ref)) <= _normwise_bound(aug) * np.max(np.abs(ref))
