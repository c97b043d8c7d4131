"""Accuracy experiment (issue 3): Ks and D from two-view pear silhouettes, cross-mesh.

Truth: the pear meshed finely (pyrender masks with 1 px jitter, data_synthetic/
make_silhouette_targets.py); fit: a coarser, differently tetrahedralised pear.
Goal: both within 5 %. Measured so far (2-core CPU): not met -- the coarse mesh
loses volume ~2x faster than the fine one at the same parameters, so the fit
lands near ks ~ 24-89 depending on sigma (truth 80). Run:

    python benchmarks/accuracy_fit_silhouettes.py
"""

import sys
import tempfile
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import fitting  # noqa: E402
import wither_jax as wj  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "data_synthetic"))
import make_silhouette_targets as mst  # noqa: E402

DAY = 86400.0
TIMES = [0.0, 10 * DAY, 20 * DAY, 40 * DAY]


def _params(model, **kw):
    return wj.make_params(model, mst.PEAR, dt=2 * DAY, dtype=jnp.float64, **{**mst.CLIMATE, **kw})


def main():
    tmp = Path(tempfile.mkdtemp())
    truth, model = mst.truth_model(), mst.fit_model(tmp / "pear")
    man = mst.write_targets(tmp / "t", truth, TIMES, mst.cameras(96, 2), seed=1)
    cams, obs = fitting.load_manifest(man)
    fit = fitting.fit_silhouettes(model, _params(model, ks=80 * 1.5, diffusivity=5e-11 * 0.5), cams, obs,
                                  ("ks", "diffusivity"), max_steps=40, sigma=0.05)
    v = fit.report.values
    print("fitted", v, "ci95", fit.report.ci95, "steps", fit.report.stats["num_steps"], fit.report.stats["result"], "IoU", np.round(fit.iou, 3))
    for name in ("ks", "diffusivity"):
        print(f"{name}: error {100 * (v[name] / mst.TRUTH[name] - 1):+.1f} % (goal: within 5 %)")


if __name__ == "__main__":
    main()
