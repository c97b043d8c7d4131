"""Silhouette fits against pyrender-made, jittered targets from a finer, differently meshed pear."""

import json
import subprocess
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import fitting
import wither_jax as wj
from wither_jax import WitherInputError

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "data_synthetic"))
import make_silhouette_targets as mst  # noqa: E402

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


def test_malformed_manifest_is_one_line(tmp_path):
    bad = tmp_path / "manifest.json"
    bad.write_text(json.dumps({"cameras": [], "observations": [{"time_s": 0}]}))
    r = subprocess.run([sys.executable, "-m", "fitting.silhouettes", "--silhouettes", str(bad), "--mesh", str(mst.PEAR_OBJ),
                        "--fit", "ks", "--out", str(tmp_path / "o")], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and r.stderr.startswith("error: ") and "cameras" in r.stderr


def test_ks_and_d_from_two_view_pear_silhouettes(models):
    """The stored targets (pyrender masks of the 7.2k-tet truth, 2 views x 4 times at
    96^2, 1 px boundary jitter) fitted on the 3.1k-tet pear from Ks x 1.5, D x 0.5:
    Ks within 5 % (measured -0.1 %). D is weakly seen at this size (measured -14 %,
    its 95 % interval +-20 %): the interval must cover the truth."""
    _, model = models
    cams, obs = fitting.load_manifest(ROOT / "data_synthetic" / "targets" / "pear_silhouettes" / "manifest.json")
    start = _params(model, ks=1.5 * mst.TRUTH["ks"], diffusivity=0.5 * mst.TRUTH["diffusivity"])
    fit = fitting.fit_silhouettes(model, start, cams, obs, ("ks", "diffusivity"))
    assert fit.report.converged, fit.report.stats["result"]
    v, ci = fit.report.values, fit.report.ci95
    assert abs(v["ks"] / mst.TRUTH["ks"] - 1) < 0.05, v
    lo, hi = ci["diffusivity"]
    assert lo < mst.TRUTH["diffusivity"] < hi, ci
    assert min(fit.iou) > 0.9
