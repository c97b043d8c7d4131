"""Silhouette fits against pyrender-made, jittered targets from a finer, differently meshed pear."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import fitting
from fitting.solvers._uncertainty import Z95
from wither_jax import WitherInputError

ROOT = Path(__file__).resolve().parents[1]
from data_synthetic import make_silhouette_targets as mst  # noqa: E402

DAY = 86400.0
TIMES = [0.0, 10 * DAY, 20 * DAY, 40 * DAY]


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return mst.truth_model(), mst.fit_model(tmp_path_factory.mktemp("pear"))


def _params(model, **kw):
    return mst.run_params(model, **kw)


def test_bad_mask_size(models, tmp_path):
    truth, model = models
    cams = mst.cameras(32, 1)
    obs = [fitting.Observation(0.0, "view0", np.ones((16, 16), bool), "m.png")]
    with pytest.raises(WitherInputError, match="mask is 16x16 but the camera is 32x32"):
        fitting.fit_silhouettes(model, _params(model), {c.name: c for c in cams}, obs, "ks")


@pytest.mark.parametrize("make, match", [
    (lambda: fitting.IntervalOptions(kind="bootstrap"), "intervals must be 'cluster' or 'gauss-newton', got 'bootstrap'"),
    (lambda: fitting.IntervalOptions(cluster_px=0), "cluster_px must be a positive integer, got 0"),
    (lambda: fitting.LossOptions(target="grey"), "target must be 'soft' or 'binary', got 'grey'"),
    (lambda: fitting.LossOptions(sigma=0.0), "sigma must be a positive number"),
    (lambda: fitting.LossOptions(mass_sigma_kg=-1.0), "mass_sigma_kg must be a positive number of kg"),
    (lambda: fitting.SolverOptions(method="newton"), "unknown solver 'newton'"),
    (lambda: fitting.SolverOptions(max_steps=0), "max_steps must be a positive integer"),
])
def test_bad_options_fail_when_made(make, match):
    """Each option object checks its fields when it is made, before any fit."""
    with pytest.raises(WitherInputError, match=match):
        make()


def test_options_take_the_old_image_offset_flags():
    assert [fitting.NuisanceOptions(image_offset=v).image_offset for v in (True, False, "shared")] == ["camera", "none", "shared"]


def test_default_smoothness_scales_with_the_masks_pixels():
    """The prior's default weight is `SILHOUETTE_SMOOTHNESS` at 128^2 and falls as 1/pixels (the
    misfit is normalised by mask area), averaged over the observations' cameras."""
    cams = {c.name: c for c in mst.cameras(128, 1) + [dataclasses.replace(c, name="big") for c in mst.cameras(256, 1)]}
    obs = lambda *names: [fitting.Observation(0.0, n, np.zeros((cams[n].height, cams[n].width), bool), "") for n in names]
    assert fitting.silhouette_smoothness(cams, obs("view0")) == fitting.silhouettes.SILHOUETTE_SMOOTHNESS
    assert fitting.silhouette_smoothness(cams, obs("big", "big")) == pytest.approx(fitting.silhouettes.SILHOUETTE_SMOOTHNESS / 4, rel=1e-12)
    # one 128^2 and one 256^2 mask: 128^2 / mean(128^2, 256^2) = 2/5
    assert fitting.silhouette_smoothness(cams, obs("view0", "big")) == pytest.approx(fitting.silhouettes.SILHOUETTE_SMOOTHNESS * 0.4, rel=1e-12)


def test_malformed_manifest_is_one_line(tmp_path):
    bad = tmp_path / "manifest.json"
    bad.write_text(json.dumps({"cameras": [], "observations": [{"time_s": 0}]}))
    r = subprocess.run([sys.executable, "-m", "wither_cli", "fit", "--silhouettes", str(bad), "--mesh", str(mst.PEAR_OBJ),
                        "--fit", "ks", "--out", str(tmp_path / "o")], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and r.stderr.startswith("error: ") and "cameras" in r.stderr


@pytest.mark.slow  # make validate (minutes: docs/validation.md)
def test_ks_and_d_from_two_view_pear_silhouettes(models):
    """The stored targets (pyrender masks of the 7.2k-tet truth, 2 views x 4 times at
    96^2, 1 px boundary jitter) fitted on the committed 3.4k-tet fTetWild pear from Ks x 1.5,
    D x 0.5, against the masks' soft targets: Ks within 5 % (measured -1 ... +1 %).
    D is weakly seen at this size: over 10 jitter draws and over fTetWild's
    (non-deterministic) meshes it landed -26 ... +21 % with intervals of about x/ 1.2, so
    whether one draw's interval covers it is a coin weighted ~9:1 -- coverage is measured
    over draws in benchmarks/accuracy_intervals.py, not asserted on one here. What one
    fit must do: move D from -50 % to within 40 % (1.5x the largest error measured)."""
    _, model = models
    cams, obs = fitting.load_manifest(ROOT / "data_synthetic" / "targets" / "pear_silhouettes" / "manifest.json")
    start = _params(model, ks=1.5 * mst.TRUTH["ks"], diffusivity=0.5 * mst.TRUTH["diffusivity"])
    fit = fitting.fit_silhouettes(model, start, cams, obs, ("ks", "diffusivity"))
    assert fit.report.converged, fit.report.stats["result"]
    v, ci = fit.report.values, fit.report.ci95
    assert abs(v["ks"] / mst.TRUTH["ks"] - 1) < 0.05, v
    assert abs(v["diffusivity"] / mst.TRUTH["diffusivity"] - 1) < 0.4, (v, ci)
    assert min(fit.iou) > 0.9
    # The intervals are the cluster-robust ones (16-px tiles per camera), reported beside Gauss-Newton's,
    # with the outline-error term added (the sandwich is linear in its meat: the variances add).
    st = fit.report.stats
    assert st["intervals"] == "cluster" and st["n_clusters"] >= 4, st["n_clusters"]
    assert np.all(np.asarray(st["stderr_outline_error"]) > 0)
    se = np.hypot(st["stderr_cluster_robust"], st["stderr_outline_error"])
    np.testing.assert_allclose(ci["diffusivity"], v["diffusivity"] * np.exp([-Z95 * se[1], Z95 * se[1]]), rtol=1e-9)
    assert np.all(np.isfinite(st["stderr_gauss_newton"])) and np.all(se > 0)
    # ... and the report says what they leave out.
    assert [w for w in fit.report.warnings if w.startswith("the diffusivity interval leaves out")], fit.report.warnings


@pytest.mark.slow  # make validate (minutes: docs/validation.md)
def test_loss_field_intervals_from_the_regularised_jacobian(models):
    """A loss-multiplier fit reports per-patch intervals: the Jacobian is taken one tangent at a
    time (the same matrix as jacfwd), with the prior's rows in it, and every interval is
    finite and holds its value."""
    import dataclasses

    from fitting.silhouettes._objective import _jac

    _, model = models
    cams, obs = fitting.load_manifest(ROOT / "data_synthetic" / "targets" / "pear_silhouettes" / "manifest.json")
    patches = fitting.make_patches(model, 4, seed=0)
    fit = fitting.fit_silhouettes(model, _params(model), cams, obs, ("loss_multiplier",), patches=patches,
                                  solver=fitting.SolverOptions(max_steps=4))
    # 96^2 masks: the 128^2 default weight scaled by (128/96)^2.
    assert fit.objective.smoothness == pytest.approx(fitting.silhouettes.SILHOUETTE_SMOOTHNESS * (128 / 96) ** 2, rel=1e-12)
    v, ci = np.asarray(fit.report.values["loss_multiplier"]), np.asarray(fit.report.ci95["loss_multiplier"])
    assert ci.shape == (4, 2) and np.all(np.isfinite(ci)), ci
    assert np.all((ci[:, 0] < v) & (v < ci[:, 1])), (v, ci)
    notes = [w.split(":")[0] for w in fit.report.warnings if "leave" in w]
    assert notes == ["loss_multiplier intervals leave out the fit mesh's own error"], fit.report.warnings

    # Cluster ids: one per camera pixel at 1-px tiles (shared over times, never across cameras), -1 for the prior.
    ids = fit.objective.row_clusters(fit.data, 1)
    assert np.sum(ids == -1) == fit.objective.n_extra
    assert len(np.unique(ids[ids >= 0])) == sum(c.width * c.height for c in fit.objective.cameras)

    fwd = dataclasses.replace(fit.objective, autodiff="forward")
    x = jnp.asarray(fit.report.x)
    r1, j1 = fitting.silhouettes.jacobian_by_columns(fwd, x, fit.data)
    r2, j2 = (np.asarray(a) for a in _jac(fwd, x, fit.data))
    assert j1.shape == (r1.size, 4 + fit.objective.n_nuisance) and fit.objective.n_nuisance == 4 and np.abs(j1).max() > 0
    np.testing.assert_allclose(r1, r2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(j1, j2, rtol=0, atol=1e-9 * np.abs(j2).max())


@pytest.mark.slow  # make validate (minutes: docs/validation.md)
def test_planted_cut_ranks_first_among_32_patches(models, tmp_path):
    """Issue 3's cut, small: x5 loss on one of the fit mesh's 32 k-means skin patches (its
    Voronoi cell on the 6.8k-tet truth's skin, ~3 % of it), pyrender masks from 6 views at days
    0, 10, 20, 40 at 96^2 with 1 px jitter (seed 3, as the benchmark's first); BFGS on the 32
    log multipliers of the committed 3.4k-tet pear with the default prior. The patch must come out
    first, and above every other patch by more than any of them departs from 1 (the no-cut
    value). The multiplier's accuracy (within 20 %) needs more pixels: the benchmark's, 12
    views at 256^2 (benchmarks/RESULTS.md)."""
    truth, model = models
    climate = dict(temperature=20.0, rh=0.6, diffusivity=1e-10)
    patches = fitting.make_patches(model, 32, seed=0)
    patch = mst.side_patch(patches)
    cut = mst.plant_cut(truth, patches, patch, 5.0)
    man = mst.write_targets(tmp_path / "cut", truth, TIMES, mst.cameras(96, 6), seed=3, loss_multiplier=cut, **climate)
    cams, obs = fitting.load_manifest(man)
    fit = fitting.fit_silhouettes(model, _params(model, **climate), cams, obs, ("loss_multiplier",), patches=patches,
                                  solver=fitting.SolverOptions(max_steps=150))
    v = np.asarray(fit.report.values["loss_multiplier"])
    others = np.delete(v, patch)
    assert np.argmax(v) == patch, (patch, np.round(v, 2))
    assert v[patch] - 1 > np.max(np.abs(others - 1)), (v[patch], np.round(others, 2))
