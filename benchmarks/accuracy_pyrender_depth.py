"""Accuracy experiment (issue 29): a loss rate from pyrender's depth masks of a folding pear.

Truth: the pear's committed 6 mm mesh (`make_silhouette_targets.truth_model`), ``constant``
mode, the **thesis** contraction (which folds the skin at the tet scale as it shrinks), k =
1e-3/s, dt = 1 s, no diffusion, 600 steps (V/V0 0.857). Masks: pyrender's depth buffer
(``depth > 0``, one sample a pixel at (0.375, 0.875)) at 160^2 from two cameras
(`make_silhouette_targets.cameras`), at steps 0, 150, 300, 450, 600. Fit: the same mesh (what
is measured is rendering against rasterising, not meshing), the rate from 1.5x the truth,
with the per-camera image offsets (the default nuisance). Goal: the rate within 3 % of the
truth, with a 95 % interval that covers it. Run (about a minute a fit on 2 cores):

    python benchmarks/accuracy_pyrender_depth.py [--sigma 1.0] [--size 160] [--start 1.5]

Which `fitting` is measured is the one imported (``PYTHONPATH=<checkout>`` picks a checkout).
"""

import argparse
import os
import time

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402

import fitting  # noqa: E402
import wither_jax as wj  # noqa: E402
from data_synthetic import make_silhouette_targets as mst  # noqa: E402
from data_synthetic.pyrender_masks import render_color  # noqa: E402

RATE = 1e-3
DT = 1.0
STEPS = (0, 150, 300, 450, 600)


def params(model, rate):
    return wj.make_params(model, mst.PEAR, mode="constant", contraction="thesis", rate=rate, diffusivity=0.0, dt=DT,
                          dtype=jnp.float64)


def depth_masks(model, cams):
    p = params(model, RATE)
    _, curve = wj.rollout(model, p, wj.init_state(model, p), STEPS[-1], 1, save_fields=True)
    faces = np.asarray(model.boundary_faces)
    obs = []
    for k in STEPS:
        mesh = trimesh.Trimesh(np.asarray(curve.positions[k]), faces, process=False)
        for cam in cams:
            _, depth = render_color([(mesh, np.eye(4))], cam)
            obs.append(fitting.Observation(k * DT, cam.name, depth > 0, ""))
    return obs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=160)
    ap.add_argument("--sigma", type=float, default=1.0)
    ap.add_argument("--start", type=float, default=1.5, help="starting rate / truth")
    a = ap.parse_args(argv)
    print(f"fitting from {fitting.__file__}")
    model = mst.truth_model()
    cams = mst.cameras(a.size, 2)
    obs = depth_masks(model, cams)
    t0 = time.perf_counter()
    fit = fitting.fit_silhouettes(model, params(model, a.start * RATE), cams, obs, ("rate",),
                                  loss=fitting.LossOptions(sigma=a.sigma))
    v, ci, st = fit.report.values["rate"], fit.report.ci95["rate"], fit.report.stats
    offsets = {n: np.round(np.asarray(o), 3).tolist() for n, o in fit.image_offset.items()}
    print(f"{st['num_steps']} steps, {st['result']}, {time.perf_counter() - t0:.0f} s; mean IoU {np.mean(fit.iou):.4f}")
    print(f"rate {v:.5g} (truth {RATE:g}): error {100 * (v / RATE - 1):+.2f} %, 95 % CI ({st['intervals']}) "
          f"[{ci[0]:.5g}, {ci[1]:.5g}] {'covers' if ci[0] <= RATE <= ci[1] else 'MISSES'}; offsets px {offsets}")
    oe = st.get("outline_error")
    if oe:
        print(f"outline error {oe['rms_px']:.4f} px RMS (by time {oe['by_time_px']}); stderr of log rate: cluster "
              f"{st['stderr_cluster_robust'][0]:.4f}, outline {st['stderr_outline_error'][0]:.4f}, Gauss-Newton "
              f"{st['stderr_gauss_newton'][0]:.4f}")


if __name__ == "__main__":
    main()
