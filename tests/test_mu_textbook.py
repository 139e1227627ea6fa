"""Textbook check: Skogestad & Postlethwaite's distillation column (MFC 2nd ed., §8.12.4).

Book values: inverse-based controller μ_RP = 5.7726, μ_RS = 0.5242, μ_NP = 0.500 on logspace(−3, 3, 61);
D–K: first γ = 1.1798, final μ_RP = 0.9975 (MATLAB, iteration 9).
"""
import numpy as np
import pytest

from controllers.mu import textbook as tb
from controllers.mu.analysis import mu_analysis
from controllers.mu.dfit import fit_system, scaling_systems
from controllers.mu.dk import dk_iteration, scale_plant
from controllers.mu.kstep import hinf_synthesis
from controllers.mu.lti import lft_lower, select, static
from controllers.mu.norms import hinf_norm, sigma_max
from controllers.mu.lti import freqresp

DK_GRID = np.logspace(-4, 3, 71)    # the book's density (10/decade), one decade lower
DENSE = np.logspace(-5, 5, 301)

# D-scale fits (θ of controllers/mu/dfit.py, 4th order, blocks δ1 and δ2) that the full D–K run below produced
# after its 21st iteration; one K-step on them is its 22nd iteration.
D_FIT_ITER21 = [
    [-3.66697920301, -2.240684255949, 0.296759628313, -2.054831057298, 1.658702708693, 2.35212732504,
     0.999872554586, -0.180796980467, -0.365322496409],
    [-3.666140432074, -2.241335364833, 0.296206097476, -2.059341283962, 1.654380268562, 2.349045835387,
     1.001966651452, -0.179579964797, -0.364784637728],
]


@pytest.fixture(scope="module")
def inverse_based_loop():
    return lft_lower(tb.generalized_plant(), tb.inverse_based_controller(), tb.NMEAS, tb.NCON)


def test_inverse_based_controller_mu_rp_rs_np_on_the_books_grid(inverse_based_loop):
    M = inverse_based_loop
    rp = mu_analysis(M, tb.BLOCKS, omega=tb.OMEGA, refine=0)
    rs = mu_analysis(select(M, [0, 1], [0, 1]), tb.RS_BLOCKS, omega=tb.OMEGA, refine=0)
    nps = sigma_max(freqresp(select(M, [2, 3], [2, 3]), tb.OMEGA)).max()
    # the book's numbers (Skogestad & Postlethwaite, Example 8.13) from MATLAB on the same 61-point grid: the
    # two upper-bound optimisers differ by their stopping rules (~1e-4, see test_mu_analysis) and the book
    # rounds to 4-5 digits; 5e-3 also covers the book's MATLAB version's grid-peak interpolation
    assert rp.peak_upper == pytest.approx(5.7726, rel=5e-3)
    assert rs.peak_upper == pytest.approx(0.5242, rel=5e-3)
    assert nps == pytest.approx(0.500, rel=5e-3)
    # μ is exact for three full blocks: the lower bound meets the upper bound (power iteration: 0.85^40 = 1.5e-3)
    assert rp.peak_lower == pytest.approx(rp.peak_upper, rel=2e-3)


def test_refined_peak_stays_within_half_a_percent_of_the_book(inverse_based_loop):
    rp = mu_analysis(inverse_based_loop, tb.BLOCKS)       # default grid + pole frequencies + refined peak
    assert rp.peak_upper >= 5.7726 * (1 - 1e-6)            # refinement can only find more
    assert rp.peak_upper == pytest.approx(5.7726, rel=5e-3)  # as above


def test_first_dk_iteration_is_the_h_infinity_optimum():
    r = hinf_synthesis(tb.generalized_plant(), tb.NMEAS, tb.NCON)
    # gamma is bisected to rtol 1e-3 (hinf_synthesis' default) above the optimum; the book prints 1.1798
    assert r.gamma == pytest.approx(1.1798, rel=2e-3)
    assert r.order == 6
    assert r.closed_loop.is_stable()
    assert hinf_norm(r.closed_loop)[0] == pytest.approx(r.gamma, rel=1e-6)  # the verified norm: AB13DD tol 1e-10


def test_dk_step_from_the_recorded_d_scales_reaches_mu_below_one():
    """Fast variant of the full D–K run: its 22nd K-step from the D-scales its 21st iteration fitted."""
    P = tb.generalized_plant()
    fits = [fit_system(th, 4) for th in D_FIT_ITER21] + [static([[1.0]])]
    for f in fits[:2]:
        assert f.is_stable() and np.all(np.linalg.eigvals(f.A - f.B @ f.C / f.D[0, 0]).real < 0)
    D, Dinv = scaling_systems(fits, tb.BLOCKS.sizes)
    Ps = scale_plant(P, D, Dinv, tb.NMEAS, tb.NCON)
    ks = hinf_synthesis(Ps, tb.NMEAS, tb.NCON, gamma_max=1.01)
    assert ks.order == 22
    cl = lft_lower(P, ks.K, tb.NMEAS, tb.NCON)
    mu = mu_analysis(cl, tb.BLOCKS, omega=DENSE)
    assert mu.peak_upper <= ks.gamma * (1 + 1e-6)          # μ ≤ the scaled H∞ norm (norms to ~1e-8)
    assert mu.peak_upper <= 1.0                             # the book's MATLAB: 0.9975
    # K-step gamma bisected to 1e-3 relative (one unit of 2e-3 abs at mu ~ 1), plus the D-fit's recorded
    # coefficients rounded to the digits stored in the test data
    assert mu.peak_upper == pytest.approx(0.9971, abs=2e-3)
    assert mu.peak_lower == pytest.approx(mu.peak_upper, rel=2e-3)  # power iteration, as above


@pytest.mark.slow
def test_full_dk_iteration_reaches_the_books_mu():
    log = []
    r = dk_iteration(tb.generalized_plant(), tb.NMEAS, tb.NCON, tb.BLOCKS, DK_GRID, max_iter=30, max_fit_order=4,
                     min_fit_order=4, fit_slack=1e-4, stall_iters=8, log=log.append)
    assert log[0].gamma == pytest.approx(1.1798, rel=2e-3)  # bisection to 1e-3, as above
    assert log[0].controller_order == 6 and log[1].controller_order == 22
    mus = [it.mu_upper for it in log]
    # the book's final mu_RP is 0.9975; each K-step bisects gamma to rtol 1e-3 and the run stalls at 1e-3, so over
    # ~10 iterations two implementations' paths (LAPACK/SLICOT versions included) may part by 1e-2
    book_bound = 0.9975 * (1 + 1e-2)
    assert min(mus) <= book_bound
    assert r.mu_upper == min(mus)
    dense = mu_analysis(lft_lower(tb.generalized_plant(), r.K, 2, 2), tb.BLOCKS, omega=DENSE)
    assert dense.peak_upper <= book_bound
