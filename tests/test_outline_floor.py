"""The outline error's floor and the rest mesh's share (issue 29): fast, on soft discs.

A size error of one time that the fitted physics follows leaves no residual, so the
residuals' outline error is ~0 there; the floor (`fitting.IntervalOptions(outline_floor_px=...)`)
puts it back, and with ``rest_from_first`` the earliest time's error moves every later time's
prediction (its direction is the sum of theirs). Checked against the closed form, on three
times' soft discs with one parameter that dilates time t by t px.
"""

import jax.numpy as jnp
import numpy as np
import pytest

import fitting
from fitting.silhouettes._intervals import _outline_error
from fitting.silhouettes._space import SilhouetteData


def _disc(radius, n=48, sigma=1.0):
    y, x = np.mgrid[0:n, 0:n] + 0.5
    d = np.hypot(x - n / 2, y - n / 2) - radius
    return 1.0 / (1.0 + np.exp(d / sigma))


@pytest.fixture(scope="module")
def three_times():
    sil = [_disc(r) for r in (15.0, 14.0, 13.0)]
    data = SilhouetteData(masks=tuple(s > 0.5 for s in sil), dist=tuple(np.zeros_like(s) for s in sil), weights=jnp.ones(3),
                          times_s=jnp.array([0.0, 86400.0, 2 * 86400.0]))
    # U_t: each time's rows' change per px of outward move; the parameter dilates time t by t px.
    U = np.zeros((3, 3 * sil[0].size))
    for t, s in enumerate(sil):
        gy, gx = np.gradient(s)
        U[t, t * s.size:(t + 1) * s.size] = np.hypot(gx, gy).ravel()
    jac = (U[1] + 2 * U[2])[:, None]
    return data, sil, U, jac


def test_a_size_error_the_fit_took_up_leaves_no_residual_and_the_floor_puts_it_back(three_times):
    data, sil, U, jac = three_times
    e = 0.05 * (U[1] + 2 * U[2])  # time t's outline 0.05 t px out: what the parameter follows exactly
    r = e - jac @ np.linalg.lstsq(jac, e, rcond=None)[0]  # the residuals at the fit
    bare = _outline_error(data, sil, r, jac)
    assert bare["rms_px"] < 1e-12 and bare["delta"] == bare["rms_px"]
    floored = _outline_error(data, sil, r, jac, floor_px=0.03)
    assert floored["delta"] == pytest.approx(0.03, rel=1e-12) and floored["rms_px"] == bare["rms_px"]
    ju = jac.T @ U.T
    np.testing.assert_allclose(floored["meat"], 0.03**2 * ju @ ju.T, rtol=1e-12)
    np.testing.assert_allclose(floored["meat_residuals"], 0.0, atol=1e-20)


def test_rest_from_first_moves_every_later_time(three_times):
    data, sil, U, jac = three_times
    r = np.zeros(U.shape[1])
    out = _outline_error(data, sil, r, jac, floor_px=0.02, rest_from_first=True)
    moves = np.stack([U[1] + U[2], U[1], U[2]])  # the earliest time's error moves the later predictions
    ju = jac.T @ moves.T
    np.testing.assert_allclose(out["meat"], 0.02**2 * ju @ ju.T, rtol=1e-12)
    # Larger than counting the earliest time's own rows, which the parameter hardly moves.
    assert out["meat"][0, 0] > _outline_error(data, sil, r, jac, floor_px=0.02)["meat"][0, 0]


def test_bad_floor_is_refused():
    with pytest.raises(Exception, match="outline_floor_px must be a number of pixels >= 0, got -1"):
        fitting.IntervalOptions(outline_floor_px=-1)
