"""Silhouette fits on the band of pixels about each mask's outline (`LossOptions.band`, issue 29).

The coarse committed pear (12 x 16 surface, 12 mm tets, 1066 tets), ``constant`` mode, its
rate fitted from our own hard masks of 2 views x 3 times at 96^2 (the truth on the same mesh),
from 1.5x the truth. Pixels outside the band are saturated at 0 or 1 wherever the outline
stays within the band less the cutoff: the band's fit is then the fit on every pixel, on a
fraction of the rows.
"""

import numpy as np
import pytest

import fitting
import wither_jax as wj
from data_synthetic import make_silhouette_targets as mst
from wither_jax import WitherInputError

# Compile-bound: XLA's optimisations off for this module (tests/conftest.py).
XLA_OPTIMISE = False

DAY = 86400.0
DT = 5 * DAY
TIMES = [0.0, 10 * DAY, 20 * DAY]
RATE = 1e-6
SIZE = 96


def _params(model, rate=RATE):
    return mst.constant_rate_params(model, rate, DT)


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    model = mst.fit_model(tmp_path_factory.mktemp("pear"), 12, 16, 0.012)
    p = _params(model)
    _, curve = wj.rollout(model, p, wj.init_state(model, p), int(round(TIMES[-1] / DT)), 1, save_fields=True)
    cams = {c.name: c for c in mst.cameras(SIZE, 2)}
    faces = np.asarray(model.boundary_faces)
    obs = [fitting.Observation(t, name, np.asarray(fitting.silhouettes.hard_silhouette(curve.positions[int(round(t / DT))], faces, cam)), "")
           for t in TIMES for name, cam in cams.items()]
    return model, cams, obs


def _fit(model, cams, obs, band):
    fit = fitting.fit_silhouettes(model, _params(model, 1.5 * RATE), cams, obs, ("rate",), loss=fitting.LossOptions(band=band))
    assert fit.report.converged, fit.report.stats["result"]
    return fit


@pytest.fixture(scope="module")
def full(case):
    """The every-pixel fit, once for the module's comparisons."""
    model, cams, obs = case
    return _fit(model, cams, obs, None)


@pytest.mark.slow  # make validate (with the next: ~60 s, two fits); make test keeps the refinement's band (test_refine_surface.py)
def test_band_fit_is_the_every_pixel_fit(case, full):
    """An 8 px band: the same solution as every pixel's (the same solver path: the pixels left
    out are saturated all the way), on under half the rows; its stats say so."""
    model, cams, obs = case
    band = _fit(model, cams, obs, 8.0)
    st = band.report.stats
    assert st["band_px"] == 8.0 and not st["band_fell_back"]
    assert full.report.stats["band_px"] is None and full.report.stats["n_rows"] == full.report.stats["n_pixels"]
    assert st["n_rows"] < 0.5 * st["n_pixels"], (st["n_rows"], st["n_pixels"])
    np.testing.assert_allclose(np.asarray(band.report.x), np.asarray(full.report.x), rtol=0, atol=1e-9)
    assert band.report.ci95["rate"] == pytest.approx(full.report.ci95["rate"], rel=1e-6)
    assert band.report.stats["n_informative_pixels"] == full.report.stats["n_informative_pixels"]


@pytest.mark.slow  # make validate
def test_band_too_narrow_falls_back_to_every_pixel(case, full):
    """A band of just the cutoff (sqrt(20 sigma) px): at its solution soft values reach past it,
    so the fit goes on with every pixel and reaches the every-pixel solution."""
    model, cams, obs = case
    narrow = _fit(model, cams, obs, float(np.sqrt(20.0)))
    assert narrow.report.stats["band_fell_back"] and narrow.report.stats["band_px"] is None
    assert narrow.report.stats["n_rows"] == narrow.report.stats["n_pixels"]
    assert narrow.report.values["rate"] == pytest.approx(full.report.values["rate"], rel=1e-4)


@pytest.mark.parametrize("band", [0.0, 3.0, float("nan"), float("inf")])
def test_bad_band(band):
    with pytest.raises(WitherInputError, match="band must be None or a number"):
        fitting.LossOptions(band=band)
