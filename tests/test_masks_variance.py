"""How much correlated mask errors widen what the masks say of the physics (`fitting.silhouettes._fit`'s
variance inflation, which weights the masks against scale readings in a joint fit).

Analytic: one parameter whose Jacobian is 1 on every row, rows in tiles of k. With residuals equal
within each tile (an error that moves a whole stretch of outline together), the cluster-robust
variance of the mean is k times the independent-row one (the design effect of equal clusters of
k); with independent residuals it is 1 up to the spread of a variance estimated from g tiles,
sqrt(2 / g).
"""

import jax.numpy as jnp
import numpy as np
import pytest

import fitting
from data_synthetic import make_silhouette_targets as mst
from fitting.silhouettes._intervals import _masks_variance_inflation


class _Tiles:
    """An objective's one method the inflation reads: each row's tile."""

    def __init__(self, k: int, m: int):
        self.clusters = np.arange(m) // k

    def row_clusters(self, data, cluster_px):
        return self.clusters


def _data():
    """Any silhouette data (the tiles above stand in for its rows' clusters)."""
    cam = mst.cameras(8, 1)[0]
    mask = np.zeros((8, 8), bool)
    mask[2:6, 2:6] = True
    return fitting.silhouettes.silhouette_data({cam.name: cam}, [fitting.Observation(0.0, cam.name, mask, "")], jnp.float64, sigma=1.0)


def _inflation(r, k, jac=None):
    m = len(r)
    jac = np.ones((m, 1)) if jac is None else jac
    sigma_s = float(np.sqrt(r @ r / (m - 1)))
    return _masks_variance_inflation(_Tiles(k, m), _data(), r, jac, [], sigma_s, 1,
                                     fitting.IntervalOptions(kind="cluster", cluster_px=16, outline_error=False))


@pytest.mark.parametrize("k", [4, 16, 40])
def test_errors_shared_by_a_tile_inflate_by_its_size(k):
    rng = np.random.default_rng(k)
    g = 2000
    e = rng.standard_normal(g)
    r = np.repeat(e - e.mean(), k)  # at a least-squares solution the residuals sum to 0 against the column
    m = k * g
    # k, times the cluster-robust meat's small-sample factor g / (g - 1) and sigma_s's (m - 1) / m.
    assert _inflation(r, k) == pytest.approx(k * g / (g - 1) * (m - 1) / m, rel=1e-12)


def test_independent_errors_do_not_inflate():
    rng = np.random.default_rng(0)
    k, g = 16, 2000
    r = rng.standard_normal(k * g)
    r -= r.mean()
    c = _inflation(r, k)
    assert 1.0 <= c < 1.0 + 4 * np.sqrt(2.0 / g)  # at least 1 by definition; within 4 sd of 1 above


def test_a_parameter_the_masks_do_not_see_leaves_it_unknown():
    """No column moves any pixel: no ratio is finite, and the inflation is reported as unknown (None),
    not as a measured 1."""
    r = np.random.default_rng(1).standard_normal(640)
    assert _inflation(r, 16, jac=np.zeros((640, 1))) is None
