"""Property tests of the μ bounds (controllers/mu/analysis.py) against closed forms and independent references."""
import numpy as np
import pytest
from scipy.optimize import minimize

from controllers.mu.analysis import analysis_grid, mu_analysis, mu_lower, mu_upper, mu_upper_stack
from controllers.mu.lti import Lti
from controllers.mu.structure import BlockStructure

RNG = np.random.default_rng(7)
STRUCTURES = [[1, 1, 1], [1, 1, 2], [2, 2], [1, 3], [1, 1, 1, 1]]


def _rand(n):
    return RNG.standard_normal((n, n)) + 1j * RNG.standard_normal((n, n))


def _independent_upper(M, blocks):
    """min over positive block scales of σ̄(D M D⁻¹), by Nelder–Mead from several starts (a second optimiser)."""
    expand = blocks.expand

    def f(x):
        d = np.exp(expand(np.concatenate([x, [0.0]])))
        return np.linalg.norm(d[:, None] * M / d[None, :], 2)

    best = np.inf
    for x0 in [np.zeros(blocks.nblocks - 1)] + [RNG.standard_normal(blocks.nblocks - 1) for _ in range(4)]:
        r = minimize(f, x0, method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000})
        best = min(best, r.fun)
    return best


@pytest.mark.parametrize("sizes", STRUCTURES)
def test_spectral_radius_le_mu_le_sigma_max(sizes):
    blocks = BlockStructure.complex(sizes)
    for _ in range(5):
        M = _rand(blocks.n)
        mu = mu_upper(M, blocks)
        rho = np.max(np.abs(np.linalg.eigvals(M)))
        sig = np.linalg.norm(M, 2)
        assert rho <= mu * (1 + 1e-9)
        assert mu <= sig * (1 + 1e-9)
        assert mu_lower(M, blocks) <= mu * (1 + 1e-6)


@pytest.mark.parametrize("sizes", [[1, 1, 1], [1, 1, 2], [2, 2]])
def test_upper_bound_matches_an_independent_d_scale_optimiser(sizes):
    blocks = BlockStructure.complex(sizes)
    M = _rand(blocks.n)
    # two optimisers of the same D-scaling: sigma_max(D M D^-1) is flat at its minimum, so a scale error e costs
    # ~e^2 relative; Nelder-Mead here stops at xatol 1e-10, AB13MD at its own rule: 1e-4 allows e ~ 1e-2
    assert mu_upper(M, blocks) == pytest.approx(_independent_upper(M, blocks), rel=1e-4)


@pytest.mark.parametrize("alpha", [0.01, 3.0, -2.5, 1.5j, 2 - 7j])
def test_mu_scales_with_abs_alpha(alpha):
    blocks = BlockStructure.complex([1, 1, 2])
    M = _rand(4)
    # exact in theory; two separate optimisations, each flat (error ~e^2) at its stop: 1e-6 allows e ~ 1e-3
    assert mu_upper(alpha * M, blocks) == pytest.approx(abs(alpha) * mu_upper(M, blocks), rel=1e-6)


def test_single_full_block_is_sigma_max():
    M = _rand(4)
    # one full block: no scaling to optimise, an SVD either way (~10 eps); 1e-9 covers AB13MD's final rescaling
    assert mu_upper(M, BlockStructure.complex([4])) == pytest.approx(np.linalg.norm(M, 2), rel=1e-9)
    # the power iteration converges like (sigma_2 / sigma_1)^(2k): < 1e-6 after its 40 steps unless the gap < 16 %
    assert mu_lower(M, BlockStructure.complex([4])) == pytest.approx(np.linalg.norm(M, 2), rel=1e-6)


def test_block_diagonal_matrix_gives_the_largest_block_norm():
    blocks = BlockStructure.complex([1, 2, 2])
    parts = [_rand(1), _rand(2), 3 * _rand(2)]
    M = np.zeros((5, 5), complex)
    for sl, P in zip(blocks.slices(), parts):
        M[sl, sl] = P
    exact = max(np.linalg.norm(P, 2) for P in parts)
    # the optimal scaling separates the blocks (D -> 0/inf on the others): reached only asymptotically, the
    # coupling-free matrix makes the remainder vanish to first order; 1e-6 as for the scaling test above
    assert mu_upper(M, blocks) == pytest.approx(exact, rel=1e-6)
    assert mu_lower(M, blocks) == pytest.approx(exact, rel=1e-6)


def test_scalar_blocks_on_a_diagonal_matrix_give_the_largest_entry():
    M = np.diag([0.3 + 0.4j, -2.0, 1.0j])
    assert mu_upper(M, BlockStructure.complex([1, 1, 1])) == pytest.approx(2.0, rel=1e-9)  # D = I optimal: an SVD


def test_rank_one_with_scalar_blocks_is_the_sum_of_products():
    # μ of a rank-one a·bᴴ over scalar complex blocks is Σ|a_i||b_i| (closed form)
    a, b = RNG.standard_normal(3) + 1j * RNG.standard_normal(3), RNG.standard_normal(3) + 1j * RNG.standard_normal(3)
    M = np.outer(a, b.conj())
    exact = float(np.sum(np.abs(a) * np.abs(b)))
    blocks = BlockStructure.complex([1, 1, 1])
    # the optimal D equalises |a_i| d_i and |b_i| / d_i, a flat optimum (error ~e^2) that AB13MD approaches along
    # a rank-one (degenerate) sigma_max: 1e-5 allows e ~ 3e-3
    assert mu_upper(M, blocks) == pytest.approx(exact, rel=1e-5)
    assert mu_lower(M, blocks) == pytest.approx(exact, rel=1e-5)


@pytest.mark.parametrize("sizes", [[1, 1, 1], [1, 1, 2], [2, 1]])
def test_lower_bound_meets_upper_bound_for_three_full_blocks(sizes):
    # with at most three complex full blocks μ equals its D-scaled upper bound (Doyle 1982)
    blocks = BlockStructure.complex(sizes)
    assert blocks.is_exact()
    for _ in range(4):
        M = _rand(blocks.n)
        # the lower bound's power iteration converges linearly; 40 steps at a rate <= 0.85 leave 0.85^40 = 1.5e-3
        assert mu_lower(M, blocks, starts=6) == pytest.approx(mu_upper(M, blocks), rel=2e-3)


def test_d_scales_reproduce_the_bound():
    blocks = BlockStructure.complex([1, 1, 2])
    F = np.stack([_rand(4) for _ in range(6)])
    mu, d = mu_upper_stack(F, blocks)
    assert np.all(d[:, -1] == 1.0)
    for Fi, mi, di in zip(F, mu, d):
        dd = blocks.expand(di)
        # the bound is sigma_max at the returned scales (flat: AB13MD's last scale update changes it by ~e^2)
        assert np.linalg.norm(dd[:, None] * Fi / dd[None, :], 2) == pytest.approx(mi, rel=1e-6)


def test_grid_adds_the_closed_loop_pole_frequencies_and_the_peak_is_refined():
    # a lightly damped 2nd-order loop: the resonance at 3.3 rad/s falls between points of a coarse grid
    wn, z = 3.3, 0.002
    G = Lti([[0.0, 1.0], [-wn ** 2, -2 * z * wn]], [[0.0], [wn ** 2]], [[1.0, 0.0]], [[0.0]])
    blocks = BlockStructure.complex([1])
    exact = 1 / (2 * z * np.sqrt(1 - z ** 2))
    coarse = np.logspace(-2, 2, 9)
    blind = mu_analysis(G, blocks, omega=coarse, refine=0, lower=False)
    assert blind.peak_upper < 0.05 * exact
    grid = analysis_grid(G, lo=1e-2, hi=1e2, points=9)
    assert np.any(np.isclose(grid, wn, rtol=1e-6))  # |eig| of a 2x2 companion matrix: exact to ~1e-15
    seen = mu_analysis(G, blocks, omega=grid, lower=False)
    # the refinement searches log w to xatol 1e-6: near a peak of Q = 250 the gain drops by ~(2 Q dw/w)^2 = 2.5e-7
    # and the frequency is off by <= 1e-6 relative; 1e-3 keeps room for the grid bracket's own tolerance
    assert seen.peak_upper == pytest.approx(exact, rel=1e-3)
    assert seen.peak_omega == pytest.approx(wn * np.sqrt(1 - 2 * z ** 2), rel=1e-3)


def test_unstable_loop_is_refused():
    G = Lti([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(ValueError, match="unstable"):
        mu_analysis(G, BlockStructure.complex([1]))
