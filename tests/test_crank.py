"""Checks of Crank's sphere solutions (tests/_crank.py) against known limits."""

import numpy as np
import pytest

from _crank import (
    evaporation_roots,
    sphere_dirichlet,
    sphere_dirichlet_short_time,
    sphere_evaporation,
)

FO = np.array([0.005, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0])


def test_dirichlet_series_converged_at_small_fo():
    # default truncation vs. many more terms: the tail is far below 1e-8
    a = sphere_dirichlet(FO)
    b = sphere_dirichlet(FO, n_terms=5000)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_dirichlet_matches_error_function_series():
    # eq. 6.20 (exponential series) and eq. 6.21 (ierfc series) are one solution
    fo = np.array([0.005, 0.01, 0.05, 0.1, 0.5])
    np.testing.assert_allclose(sphere_dirichlet(fo), sphere_dirichlet_short_time(fo),
                               rtol=0, atol=1e-10)


def test_dirichlet_small_fo_limit():
    # M_t/M_inf -> (6/sqrt(pi)) sqrt(Fo) - 3 Fo, exponentially accurate for small Fo
    fo = np.array([0.005, 0.01, 0.02])
    approx = 6.0 / np.sqrt(np.pi) * np.sqrt(fo) - 3.0 * fo
    np.testing.assert_allclose(sphere_dirichlet(fo), approx, rtol=0, atol=1e-9)


def test_dirichlet_limits_and_monotone():
    assert sphere_dirichlet(0.0) == 0.0
    assert sphere_dirichlet(10.0) == pytest.approx(1.0, abs=1e-12)
    m = sphere_dirichlet(np.linspace(0.005, 2.0, 200))
    assert np.all(np.diff(m) > 0)
    # late time: one term, 1 - (6/pi^2) exp(-pi^2 Fo)
    assert sphere_dirichlet(1.0) == pytest.approx(1 - 6 / np.pi**2 * np.exp(-np.pi**2), rel=1e-12)


@pytest.mark.parametrize("L", [1e-3, 0.5, 1.0, 2.0, 10.0, 1e3, 1e6])
def test_evaporation_roots(L):
    b = evaporation_roots(L, 40)
    n = np.arange(1, 41)
    assert np.all(b > (n - 1) * np.pi) and np.all(b < n * np.pi)
    np.testing.assert_allclose(b / np.tan(b) + L - 1.0, 0.0, atol=1e-8 * max(1.0, L))


def test_evaporation_roots_L_equal_one():
    # beta cot beta = 0  ->  beta = (n - 1/2) pi
    np.testing.assert_allclose(evaporation_roots(1.0, 10), (np.arange(1, 11) - 0.5) * np.pi,
                               rtol=1e-13)


def test_evaporation_large_L_tends_to_dirichlet():
    d = sphere_dirichlet(FO)
    for L, tol in [(1e4, 4e-4), (1e6, 4e-6), (1e8, 4e-8)]:
        np.testing.assert_allclose(sphere_evaporation(FO, L), d, rtol=0, atol=tol)
    np.testing.assert_array_equal(sphere_evaporation(FO, np.inf), d)


@pytest.mark.parametrize("L", [1e-4, 1e-3])
def test_evaporation_small_L_is_well_mixed(L):
    # slow surface transfer: the sphere stays uniform, M = 1 - exp(-3 L Fo);
    # the first root is beta_1^2 = 3 L (1 - L/5 + ...), so the error is O(L) relative
    fo = np.array([0.01, 1.0, 10.0, 100.0, 1000.0, 3000.0])
    np.testing.assert_allclose(sphere_evaporation(fo, L), 1.0 - np.exp(-3.0 * L * fo),
                               rtol=L, atol=1e-12)


def test_evaporation_series_converged_and_bounded():
    for L in [0.1, 1.0, 10.0]:
        a = sphere_evaporation(FO, L)
        b = sphere_evaporation(FO, L, n_terms=3000)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
        assert np.all(a <= sphere_dirichlet(FO) + 1e-15)  # finite surface resistance is slower
        assert np.all(np.diff(a) > 0)
    assert sphere_evaporation(0.0, 1.0) == 0.0
