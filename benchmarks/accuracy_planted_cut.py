"""Accuracy experiment (issue 3): a planted high-loss skin patch ("cut") from multi-view silhouettes.

Truth: the fine pear (7.2k tets) with one of the fit mesh's 32 k-means skin
patches (its Voronoi cell on the fine skin) losing ``--loss-multiplier`` x as much water;
pyrender masks from ``--views`` cameras at days 0, 10, 20, 40 with 1 px boundary
jitter. Fit: the coarse pear (3.1k tets), Ks and D known, the 32 log
multipliers by BFGS (reverse mode) with a smoothness prior (one fit per
``--smoothness`` weight). Goal: the planted patch ranks first and its
multiplier is within 20 %. The silhouette misfit and the prior are also
evaluated at the planted field itself and at no cut: that tells an optimiser
that stopped short from a field the silhouettes do not single out, and a
prior that outweighs the data.

    python benchmarks/accuracy_planted_cut.py [--smoothness 0.01,1e-3,1e-4] [--same-mesh] [--diffusivity 2e-11]

``--fit-surface 32x44`` fits on the truth's own surface meshed anew (coarser tets) instead of
the re-sampled 24 x 32 one; RESULTS.md has both.
"""

import argparse
import tempfile
import time
from pathlib import Path

import equinox as eqx
import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import fitting  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
from data_synthetic import make_silhouette_targets as mst  # noqa: E402

DAY = 86400.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--views", type=int, default=6)
    ap.add_argument("--loss-multiplier", type=float, default=5.0)
    ap.add_argument("--diffusivity", type=float, default=2e-11)
    ap.add_argument("--temperature", type=float, default=20.0)
    ap.add_argument("--rh", type=float, default=0.6)
    ap.add_argument("--smoothness", default="auto",
                    help="regulariser weight(s), comma-separated: one fit each ('auto': fitting.silhouette_smoothness)")
    ap.add_argument("--max-steps", type=int, default=200)
    ap.add_argument("--seeds", default="3", help="mask-jitter seeds, comma-separated (targets remade for each)")
    mst.add_fit_mesh_arguments(ap)
    a = ap.parse_args(argv)
    sim = dict(temperature=a.temperature, rh=a.rh, diffusivity=a.diffusivity)
    tmp = Path(tempfile.mkdtemp())
    truth = mst.truth_model()
    model = mst.fit_model_from_arguments(a, tmp / "pear", truth)
    patches = fitting.make_patches(model, 32, seed=0)
    patch = mst.side_patch(patches)
    cut = mst.plant_cut(truth, patches, patch, a.loss_multiplier)
    times = [0.0, 10 * DAY, 20 * DAY, 40 * DAY]
    print(f"fit mesh: {'the truth mesh (diagnostic)' if a.same_mesh else 'the coarse pear'}, {model.n_tets} tets; truth {truth.n_tets} tets")
    print(f"{a.views} views at {a.size}^2, D {a.diffusivity:g}, {a.temperature:g} C / RH {a.rh:g}, x{a.loss_multiplier:g} on patch "
          f"{patch} ({100 * patches.area[patch] / patches.area.sum():.1f} % of the skin)", flush=True)
    weights = [None if w == "auto" else float(w) for w in a.smoothness.split(",")]
    for seed, weight in ((int(s), w) for s in a.seeds.split(",") for w in weights):
        if not (tmp / f"t{seed}").exists():
            mst.write_targets(tmp / f"t{seed}", truth, times, mst.cameras(a.size, a.views), seed=seed, loss_multiplier=cut, **sim)
        cams, obs = fitting.load_manifest(tmp / f"t{seed}" / "manifest.json")
        t0 = time.perf_counter()
        fit = fitting.fit_silhouettes(model, mst.run_params(model, **sim), cams, obs, ("loss_multiplier",), patches=patches,
                                      loss=fitting.LossOptions(smoothness=weight), solver=fitting.SolverOptions(max_steps=a.max_steps))
        v = np.asarray(fit.report.values["loss_multiplier"])
        order = np.argsort(v)[::-1]
        x = jnp.asarray(fit.report.x)
        planted = jnp.zeros_like(x).at[patch].set(np.log(a.loss_multiplier))
        residuals = eqx.filter_jit(fit.objective.residuals)
        n_prior = fit.objective.n_extra

        def parts(z):
            r = np.asarray(residuals(z, fit.data))
            data, prior = r[: r.size - n_prior], r[r.size - n_prior :]
            return round(float(data @ data), 5), round(float(prior @ prior), 5)

        print(f"jitter seed {seed}, smoothness {fit.objective.smoothness:g}: BFGS {fit.report.stats['num_steps']} steps, {fit.report.stats['result']}, "
              f"{time.perf_counter() - t0:.0f} s; planted patch ranks {int(np.where(order == patch)[0][0]) + 1} of 32, "
              f"multiplier {v[patch]:.3f} (95 % interval {np.round(fit.report.ci95['loss_multiplier'][patch], 2).tolist()}; "
              f"truth {a.loss_multiplier:g}, goal within 20 %); top 3 "
              f"{[(int(i), round(float(v[i]), 3)) for i in order[:3]]}; median {np.median(v):.3f}")
        st = fit.report.stats
        print(f"  the cut's 95 % interval, {st['intervals']}: Gauss-Newton x/: {np.exp(1.96 * st['stderr_gauss_newton'][patch]):.3f}, "
              f"cluster-robust ({st['n_clusters']} {st['cluster_px']}-px tiles) x/: {np.exp(1.96 * st['stderr_cluster_robust'][patch]):.3f}")
        print("  sum of squares (silhouettes, prior) at the fit / the planted field / no cut:",
              {k: parts(z) for k, z in (("fit", x), ("planted", planted), ("no cut", 0 * x))}, flush=True)
        # The objective along the cut's own multiplier, the other patches at the fit: is the
        # fit at the bottom of that valley (or did BFGS stop short)?
        grid = sorted({1.0, 2.0, 3.0, 4.0, 5.0, 6.0, round(float(v[patch]), 3)})
        print("  along the cut's multiplier (others at the fit), silhouettes + prior:",
              {m: round(sum(parts(x.at[patch].set(np.log(m)))), 5) for m in grid}, flush=True)


if __name__ == "__main__":
    main()
