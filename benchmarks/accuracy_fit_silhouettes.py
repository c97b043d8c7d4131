"""Accuracy experiment (issue 3): Ks and D from two-view pear silhouettes, cross-mesh.

Truth: the pear meshed finely (7.2k tets; pyrender masks, 4x4-supersampled
coverage, 1 px boundary jitter; data_synthetic/make_silhouette_targets.py).
Fit: a coarser, differently tetrahedralised pear (3.1k tets), the ``solve``
contraction, contour-aggregated soft silhouettes, Levenberg-Marquardt from
Ks x 1.5, D x 0.5. Goal: both within 5 %. Run (minutes on 2 cores):

    python benchmarks/accuracy_fit_silhouettes.py [--size 256] [--days 0,5,...,40] [--seeds 1,2]

The default fit mesh also re-samples the surface (24 x 32 against the truth's 32 x 44);
``--fit-surface 32x44`` keeps the truth's surface and only meshes it anew, coarser (the
issue's protocol). RESULTS.md has both, at 256² and (``--size 512``, ~2 min a fit) 512²,
where the masks' noise no longer hides each fit mesh's own offset.
"""

import argparse
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import fitting  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
from data_synthetic import make_silhouette_targets as mst  # noqa: E402

DAY = 86400.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--views", type=int, default=2)
    ap.add_argument("--days", default="0,5,10,15,20,25,30,35,40")
    ap.add_argument("--seeds", default="1")
    ap.add_argument("--sigma", type=float, default=1.0)
    ap.add_argument("--truth-edge", type=float, default=0.006, help="tet edge length of the truth mesh, m")
    ap.add_argument("--jitter", type=float, default=0.3, help="boundary-pixel flip probability of the masks (0: clean)")
    mst.add_fit_mesh_arguments(ap)
    a = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp())
    truth = mst.truth_model(a.truth_edge)
    model = mst.fit_model_from_arguments(a, tmp / "pear", truth)
    times = [float(d) * DAY for d in a.days.split(",")]
    print(f"truth {truth.n_tets} tets ({truth.n_faces} skin faces), fit {model.n_tets} tets ({model.n_faces} skin faces); {a.views} views x {len(times)} times at {a.size}^2")
    for seed in (int(s) for s in a.seeds.split(",")):
        man = mst.write_targets(tmp / f"t{seed}", truth, times, mst.cameras(a.size, a.views), seed=seed, jitter=a.jitter)
        cams, obs = fitting.load_manifest(man)
        t0 = time.perf_counter()
        start = mst.run_params(model, ks=mst.TRUTH["ks"] * 1.5, diffusivity=mst.TRUTH["diffusivity"] * 0.5)
        fit = fitting.fit_silhouettes(model, start, cams, obs, ("ks", "diffusivity"), loss=fitting.LossOptions(sigma=a.sigma),
                                      solver=fitting.SolverOptions(max_steps=60))
        v, ci = fit.report.values, fit.report.ci95
        print(f"seed {seed}: {fit.report.stats['num_steps']} steps, {fit.report.stats['result']}, "
              f"{time.perf_counter() - t0:.0f} s, mean IoU {np.mean(fit.iou):.3f}")
        st = fit.report.stats
        for j, name in enumerate(("ks", "diffusivity")):
            err = 100 * (v[name] / mst.TRUTH[name] - 1)
            print(f"  {name}: {v[name]:.4g} (truth {mst.TRUTH[name]:.4g}) error {err:+.1f} %, 95 % CI ({st['intervals']}) "
                  f"[{ci[name][0]:.4g}, {ci[name][1]:.4g}] (goal: within 5 %); x/ Gauss-Newton "
                  f"{np.exp(1.96 * st['stderr_gauss_newton'][j]):.3f}, cluster-robust {np.exp(1.96 * st['stderr_cluster_robust'][j]):.3f}")


if __name__ == "__main__":
    main()
