"""The cluster-robust covariance against Monte-Carlo truth on linear least squares.

For a linear model the estimator's covariance over noise draws is known by
simulation, independently of any formula: Gauss-Newton must match it when the
noise is independent, and the sandwich must match it when the noise is shared
within clusters (where Gauss-Newton is too narrow).
"""

import numpy as np

from fitting.solvers._uncertainty import cluster_meat, gauss_newton_uncertainty

N_CLUSTERS, PER_CLUSTER, REPS = 60, 20, 400


def _design(rng):
    x = rng.uniform(-1, 1, N_CLUSTERS * PER_CLUSTER)
    return np.stack([np.ones_like(x), x, x**2], axis=1)


def _draws(jac, clusters, shared, rng):
    """Least-squares estimates and both standard errors over noise draws
    (noise = shared per-cluster part + independent part, unit total variance)."""
    est, se_gn, se_cl = [], [], []
    n, p = jac.shape
    for _ in range(REPS):
        noise = np.sqrt(shared) * rng.standard_normal(N_CLUSTERS)[clusters] + np.sqrt(1 - shared) * rng.standard_normal(n)
        beta = np.linalg.lstsq(jac, noise, rcond=None)[0]  # truth is 0
        r = jac @ beta - noise
        est.append(beta)
        se_gn.append(gauss_newton_uncertainty(jac, float(r @ r) / (n - p), ["a", "b", "c"], "", [])[2])
        meat, g = cluster_meat(jac, r, clusters)
        assert g == N_CLUSTERS
        se_cl.append(gauss_newton_uncertainty(jac, 1.0, ["a", "b", "c"], "", [], meat=meat)[2])
    return np.array(est), np.array(se_gn), np.array(se_cl)


def test_independent_noise_sandwich_equals_gauss_newton():
    rng = np.random.default_rng(0)
    jac = _design(rng)
    est, se_gn, se_cl = _draws(jac, np.repeat(np.arange(N_CLUSTERS), PER_CLUSTER), 0.0, rng)
    true_sd = est.std(axis=0)
    # Monte-Carlo std has ~3.5 % sampling error at 400 draws
    np.testing.assert_allclose(se_gn.mean(axis=0) / true_sd, 1.0, atol=0.1)
    np.testing.assert_allclose(se_cl.mean(axis=0) / true_sd, 1.0, atol=0.12)


def test_clustered_noise_gauss_newton_too_narrow_sandwich_honest():
    rng = np.random.default_rng(1)
    jac = _design(rng)
    clusters = np.repeat(np.arange(N_CLUSTERS), PER_CLUSTER)
    est, se_gn, se_cl = _draws(jac, clusters, 0.5, rng)
    true_sd = est.std(axis=0)
    # Shared noise in 20-row clusters: Gauss-Newton underestimates the intercept's ~2.3x
    assert se_gn.mean(axis=0)[0] / true_sd[0] < 0.5
    np.testing.assert_allclose(se_cl.mean(axis=0) / true_sd, 1.0, atol=0.15)
    cover = np.abs(est) <= 1.96 * se_cl
    assert np.all(cover.mean(axis=0) > 0.88), cover.mean(axis=0)


def test_prior_rows_and_silent_clusters_are_left_out():
    rng = np.random.default_rng(2)
    jac = rng.standard_normal((10, 2))
    r = rng.standard_normal(10)
    clusters = np.array([0, 0, 1, 1, 2, 2, 3, 3, -1, -1])
    jac[6:8] = 0.0  # cluster 3 neither moves nor misses
    meat, g = cluster_meat(jac, r, clusters)
    assert g == 3
    s = np.stack([jac[2 * c: 2 * c + 2].T @ r[2 * c: 2 * c + 2] for c in range(3)])
    s -= s.mean(axis=0)
    np.testing.assert_allclose(meat, s.T @ s * 3 / 2, rtol=1e-12)
    assert np.all(np.isnan(cluster_meat(jac[:2], r[:2], clusters[:2])[0]))


def test_sandwich_of_one_cluster_per_row_matches_white():
    """With singleton clusters and a zero-mean score the meat is White's sum r_i^2 J_i J_i^T (x n/(n-1))."""
    rng = np.random.default_rng(3)
    shape = (5, 2)
    jac = rng.standard_normal(shape)
    r = rng.standard_normal(shape[0])
    r -= jac @ np.linalg.lstsq(jac, r, rcond=None)[0]  # at a least-squares solution: J^T r = 0
    meat, g = cluster_meat(jac, r, np.arange(shape[0]))
    white = (jac * r[:, None] ** 2).T @ jac * shape[0] / (shape[0] - 1)
    np.testing.assert_allclose(meat, white, rtol=1e-10, atol=1e-14)
