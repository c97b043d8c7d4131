"""Accuracy experiment (issue 3): a planted high-loss skin patch ("cut") from multi-view silhouettes.

Truth: the fine pear (7.2k tets) with one of the fit mesh's 32 k-means skin
patches (its Voronoi cell on the fine skin) losing ``--mult`` x as much water;
pyrender masks from ``--views`` cameras at days 0, 10, 20, 40 with 1 px boundary
jitter. Fit: the coarse pear (3.1k tets), Ks and D known, the 32 log
multipliers by BFGS (reverse mode) with a weak smoothness prior. Goal: the
planted patch ranks first and its multiplier is within 20 %. The objective is
also evaluated at the planted field itself and at no cut, which tells an
optimiser that stopped short from a field the silhouettes do not single out.

    python benchmarks/accuracy_planted_cut.py [--diffusivity 2e-11] [--temperature 20 --rh 0.6]
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import fitting  # noqa: E402
from fitting._solve import _loss  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "data_synthetic"))
import make_silhouette_targets as mst  # noqa: E402

DAY = 86400.0


def side_patch(patches) -> int:
    """The patch on the pear's body facing +x (seen edge-on by several cameras)."""
    c = np.asarray(patches.centroids)
    return int(np.argmax(c[:, 0] / np.linalg.norm(c, axis=1) - np.abs(c[:, 2]) / 0.045))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--views", type=int, default=6)
    ap.add_argument("--mult", type=float, default=5.0)
    ap.add_argument("--diffusivity", type=float, default=2e-11)
    ap.add_argument("--temperature", type=float, default=20.0)
    ap.add_argument("--rh", type=float, default=0.6)
    ap.add_argument("--smoothness", type=float, default=0.01)
    a = ap.parse_args(argv)
    mst.CLIMATE = dict(temperature=a.temperature, rh=a.rh)
    tmp = Path(tempfile.mkdtemp())
    truth, model = mst.truth_model(), mst.fit_model(tmp / "pear")
    patches = fitting.make_patches(model, 32, seed=0)
    patch = side_patch(patches)
    cut = mst.plant_cut(truth, patches, patch, a.mult)
    times = [0.0, 10 * DAY, 20 * DAY, 40 * DAY]
    man = mst.write_targets(tmp / "t", truth, times, mst.cameras(a.size, a.views), seed=3, loss_multiplier=cut,
                            diffusivity=a.diffusivity)
    cams, obs = fitting.load_manifest(man)
    t0 = time.perf_counter()
    fit = fitting.fit_silhouettes(model, mst.run_params(model, diffusivity=a.diffusivity), cams, obs, ("loss_field",),
                                  patches=patches, smoothness=a.smoothness, max_steps=100)
    v = np.asarray(fit.report.values["loss_field"])
    top = np.argsort(v)[::-1][:3]
    x = jnp.asarray(fit.report.x)
    planted = jnp.zeros_like(x).at[patch].set(np.log(a.mult))
    loss = {k: float(_loss(z, fit.objective, fit.data)) for k, z in (("fit", x), ("planted", planted), ("no cut", 0 * x))}
    print(f"{a.views} views at {a.size}^2, D {a.diffusivity:g}, {a.temperature:g} C / RH {a.rh:g}, x{a.mult:g} on patch "
          f"{patch} ({100 * patches.area[patch] / patches.area.sum():.1f} % of the skin)")
    print(f"BFGS: {fit.report.stats['num_steps']} steps, {fit.report.stats['result']}, {time.perf_counter() - t0:.0f} s")
    print(f"planted patch ranks {int(np.where(np.argsort(v)[::-1] == patch)[0][0]) + 1} of 32; multiplier {v[patch]:.3f} "
          f"(truth {a.mult:g}, goal within 20 %); top 3 {[(int(i), round(float(v[i]), 3)) for i in top]}; median {np.median(v):.3f}")
    print("objective at the fit / at the planted field / with no cut:", {k: round(l, 5) for k, l in loss.items()})


if __name__ == "__main__":
    main()
