"""The per-camera image offset, a nuisance of every silhouette fit (issue 14, "Sub-pixel truth first").

One small problem throughout: the pear re-sampled coarsely (12 x 16 surface, 12 mm tets,
1066 tets: the committed mesh data_synthetic/meshes/tests/pear_12x16_e12mm, as fTetWild is
not deterministic) in ``constant`` mode, its rate fitted from 2 views x 3 times (days 0, 10, 20)
at 64^2; the truth runs on the same mesh, so what is measured is the offset's effect,
not the mesh's.
"""

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

import fitting
import wither_jax as wj
from fitting.silhouettes import SilhouetteObjective, silhouette_data
from fitting.silhouettes._objective import _jac
from wither_jax import WitherInputError

ROOT = Path(__file__).resolve().parents[1]
from data_synthetic import make_silhouette_targets as mst  # noqa: E402

# Compile-bound: XLA's optimisations off for this module (tests/conftest.py).
XLA_OPTIMISE = False

DAY = 86400.0
DT = 5 * DAY
TIMES = [0.0, 10 * DAY, 20 * DAY]
RATE = 1e-6  # 1/s: V/V0 about 0.87 at day 20
SIZE = 64
# Planted principal-point shifts, px (x right, y down): 0.4 px on each axis, opposite signs.
PLANTED = {"view0": (0.4, -0.4), "view1": (-0.4, 0.4)}


def _params(model, rate=RATE):
    return mst.constant_rate_params(model, rate, DT)


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    model = mst.fit_model(tmp_path_factory.mktemp("pear"), 12, 16, 0.012)
    p = _params(model)
    _, curve = wj.rollout(model, p, wj.init_state(model, p), int(round(TIMES[-1] / DT)), 1, save_fields=True)
    positions = [np.asarray(curve.positions[int(round(t / DT))]) for t in TIMES]
    cams = mst.cameras(SIZE, 2)
    return model, positions, {c.name: c for c in cams}


def _our_masks(model, positions, cams, shifts=None, jitter_seed=None):
    """Hard silhouettes by our rasteriser, each camera's principal point shifted by ``shifts[name]``."""
    faces = np.asarray(model.boundary_faces)
    rng = None if jitter_seed is None else np.random.default_rng(jitter_seed)
    obs = []
    for t, pos in zip(TIMES, positions):
        for name, cam in cams.items():
            c = cam if shifts is None else dataclasses.replace(cam, principal_offset=shifts[name])
            m = np.asarray(fitting.silhouettes.hard_silhouette(pos, faces, c))
            if rng is not None:
                m = mst.jitter_boundary(m, rng, 0.3)
            obs.append(fitting.Observation(t, name, m, ""))
    return obs


def _fit(model, cams, obs, **kw):
    fit = fitting.fit_silhouettes(model, _params(model, 1.5 * RATE), cams, obs, ("rate",), **kw)
    assert fit.report.converged, fit.report.stats["result"]
    return fit


@pytest.mark.slow  # make validate (~30-50 s: four one-off programs, reverse mode among them); recovering a planted shift stays in make test
def test_offset_gradients_match_finite_differences(case):
    """d residual / d (offset, log rate) in float64: the structured forward rule, plain jacfwd,
    reverse mode and central differences agree (contour rows on, nonzero offsets)."""
    model, positions, _ = case
    cams = {c.name: c for c in mst.cameras(40, 2)}
    obs = _our_masks(model, positions, cams, PLANTED)[2:4]  # day 10, both views
    p = _params(model)
    space = fitting.ParameterSpace.create(("rate",), p)
    obj = SilhouetteObjective.create(model, p, space, cams, obs, contour_weight=0.05)
    data = silhouette_data(cams, obs, jnp.float64, sigma=1.0)
    assert obj.space.size == 5 and obj.space.labels()[1:] == ["image_offset[view0].x", "image_offset[view0].y",
                                                              "image_offset[view1].x", "image_offset[view1].y"]
    x = jnp.asarray([0.2, 0.13, -0.21, -0.32, 0.27])
    r, jac = (np.asarray(a) for a in _jac(obj, x, data))
    plain = np.asarray(jax.jit(jax.jacfwd(lambda z: obj.plain_residuals(z, data)))(x))
    np.testing.assert_allclose(jac, plain, rtol=0, atol=1e-12 * np.abs(plain).max())
    rev = dataclasses.replace(obj, autodiff="reverse")
    grad = np.asarray(jax.jit(jax.grad(lambda z: 0.5 * jnp.sum(rev.residuals(z, data) ** 2)))(x))
    np.testing.assert_allclose(grad, jac.T @ r, rtol=1e-9, atol=1e-12 * np.abs(grad).max())
    f = jax.jit(lambda z: obj.plain_residuals(z, data))
    h = 1e-5
    for k in range(5):
        e = np.zeros(5)
        e[k] = h
        fd = (np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h)
        col = jac[:, k]
        assert np.abs(col).max() > 1e-3, k
        # Whole-column agreement, relative to the column's norm (measured 0.8 ... 5e-10:
        # the O(h^2) truncation error and rounding over h).
        assert np.linalg.norm(col - fd) <= 1e-8 * np.linalg.norm(col), (k, np.linalg.norm(col - fd) / np.linalg.norm(col))
    # The offsets' columns are zero outside their own camera's rows.
    cam_of_row = np.concatenate([np.full(40 * 40, c) for c in obj.cam_index] * 2)
    assert not np.any(jac[cam_of_row == 1, 1:3]) and not np.any(jac[cam_of_row == 0, 3:5])


def test_bad_image_offset_argument(case):
    model, positions, cams = case
    obs = _our_masks(model, positions, cams)[:2]
    with pytest.raises(WitherInputError, match="image_offset must be True, False"):
        fitting.fit_silhouettes(model, _params(model), cams, obs, ("rate",), nuisances=fitting.NuisanceOptions(image_offset="yes"))


def test_recovers_a_planted_shift(case):
    """Masks by our rasteriser from cameras whose principal points are shifted by 0.4 px on
    each axis (opposite signs per view): the fit, starting from 1.5x the rate and zero
    offsets, finds every shift to <= 0.05 px (measured errors 0.001 ... 0.012 px) and the
    rate within 5 % (measured -1.4 % on the committed mesh; +0.6 % and -2.3 % on two earlier
    fTetWild draws of the pear: 64^2 binary masks quantise the outline by an amount that
    depends on the mesh draw, and the interval, built from the residuals' scatter, does not
    cover that; on the second of those draws it missed the truth by 0.1 %. Coverage over draws
    is benchmarks/accuracy_intervals.py's question)."""
    model, positions, cams = case
    fit = _fit(model, cams, _our_masks(model, positions, cams, PLANTED))
    for name, planted in PLANTED.items():
        np.testing.assert_allclose(fit.image_offset[name], planted, rtol=0, atol=0.05)
    assert abs(fit.report.values["rate"] / RATE - 1) < 0.05, (fit.report.values, fit.report.ci95)
    # Reported beside the physics, not among them; in the solver's vector after them.
    assert fit.report.names == ["rate"] and list(fit.report.values) == ["rate"]
    st = fit.report.stats["image_offset"]
    assert st["fitted"] and set(st["cameras"]) == set(PLANTED) and fit.report.stats["n_nuisance"] == 4
    for name, entry in st["cameras"].items():
        (lx, hx), (ly, hy) = entry["ci95_px"]
        assert lx < entry["value_px"][0] < hx and ly < entry["value_px"][1] < hy
    np.testing.assert_array_equal(np.asarray(fit.report.x)[1:], np.concatenate([fit.image_offset[n] for n in PLANTED]))
    json_text = fitting.curves.fit_json(fit.report)["stats"]["image_offset"]
    assert json_text["cameras"]["view0"]["value_px"] == pytest.approx(fit.image_offset["view0"].tolist())


@pytest.mark.slow  # make validate (~20 s); recovering a planted shift stays in make test
def test_no_shift_leaves_the_physics_alone(case):
    """Masks by our rasteriser with no shift, their outlines jittered (30 % of the 1-px boundary
    ring flipped): fitting the offsets too moves the rate by a small fraction of its own
    standard error. Why that bound: the nuisance moves the physics by the offsets' noise times
    their correlation with it, a shift whose variance is se_on^2 - se_off^2 (Hausman); here
    the offsets cost the rate little precision (cluster-robust se 0.064 with, 0.068 without;
    GN 0.0281 vs 0.0279), so the shift must be well below se. Measured over 10 fTetWild draws
    of this pear: 0.003 ... 0.176 se (the committed mesh: 0.176, rate x0.976 with the offsets,
    x0.987 without). Asserted: below 0.25 se."""
    model, positions, cams = case
    obs = _our_masks(model, positions, cams, None, jitter_seed=1)
    on = _fit(model, cams, obs)
    off = _fit(model, cams, obs, nuisances=fitting.NuisanceOptions(image_offset=False))
    assert off.report.stats["image_offset"] == {"fitted": False} and off.image_offset == {} and off.report.x.shape == (1,)
    se = on.report.stats["stderr_cluster_robust"][0]  # of log(rate)
    shift = abs(np.log(on.report.values["rate"] / off.report.values["rate"]))
    assert shift < 0.25 * se, (shift / se, on.report.values, off.report.values)
    # The offsets found are the jitter's noise: within their own intervals' reach of 0.
    for entry in on.report.stats["image_offset"]["cameras"].values():
        assert np.all(np.abs(entry["value_px"]) < 3 * np.asarray(entry["stderr_px"]) + 0.05), entry


def _pyrender_depth_mask(mesh, cam):
    from data_synthetic.pyrender_masks import render_color

    _, depth = render_color([(mesh, np.eye(4))], cam)
    return depth > 0


def _disc_offset():
    """pyrender's depth-mask centroid minus the analytic centre of a disc facing the camera
    (radius 39 px at 160^2), mean of three sub-pixel placements, px (x right, y down)."""
    cam = fitting.silhouettes.camera_from_description(2.0, 0.0, 0.0, 0.6, 160, 160)
    n = 256
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    out = []
    for cx, cy in [(0.0, 0.0), (0.013, -0.021), (0.031, 0.017)]:
        v = np.r_[[[cx, cy, 0.0]], np.c_[cx + 0.3 * np.cos(a), cy + 0.3 * np.sin(a), np.zeros(n)]]
        f = np.c_[np.zeros(n, int), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n]
        rows, cols = np.nonzero(_pyrender_depth_mask(trimesh.Trimesh(v, f, process=False), cam))
        centre = np.asarray(fitting.silhouettes.project(cam, [cx, cy, 0.0])[0])
        out.append([cols.mean() + 0.5 - centre[0], rows.mean() + 0.5 - centre[1]])
    return np.mean(out, axis=0), np.ptp(out, axis=0)


def test_pyrender_depth_masks_offset_is_found(case):
    """pyrender's depth buffer (the mask a user gets from ``depth > 0``) samples each pixel at
    (0.375, 0.875) px from its top-left corner, not at its centre: a disc's depth mask sits
    (+0.125, -0.375) px off its analytic centre (measured here (+0.130, -0.374), spread over
    placements <= 0.03 px). Fitting depth masks of the pear, the offset comes out the same in
    both views (measured (+0.123, -0.369) and (+0.107, -0.375)); asserted within 0.05 px of the
    disc's (the disc's placement spread plus the fit's 2 se, 0.02-0.03 px, rounded up). The rate
    is not asserted: x1.009 on the committed mesh (x1.056 without the offsets); on two earlier
    fTetWild draws of the pear x1.015 (x1.044 without) and x1.053, the mesh draw's own scatter
    at 64^2."""
    model, positions, cams = case
    disc, spread = _disc_offset()
    assert np.all(spread < 0.05) and np.allclose(disc, [0.125, -0.375], atol=0.03), (disc, spread)
    faces = np.asarray(model.boundary_faces)
    obs = [fitting.Observation(t, name, _pyrender_depth_mask(trimesh.Trimesh(pos, faces, process=False), cam), "")
           for t, pos in zip(TIMES, positions) for name, cam in cams.items()]
    fit = _fit(model, cams, obs)
    for name in cams:
        np.testing.assert_allclose(fit.image_offset[name], disc, rtol=0, atol=0.05)
