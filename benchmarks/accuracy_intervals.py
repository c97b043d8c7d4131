"""Accuracy experiment (issue 3): do silhouette fits' 95 % intervals cover the truth?

Ks and D from two-view pear silhouettes over time, once per jitter seed (the seeds
are fixed here, before any fit). ``--mesh same``: masks rendered by pyrender from
the fitted mesh itself, so the only error is the mask noise (boundary jitter, and
pyrender's coverage against the soft rasteriser) -- the case where an interval's
coverage can be judged. ``--mesh cross``: masks from the finer truth mesh, so the
fit mesh's own error enters too.

For every seed both covariances are evaluated at the fit, the Gauss-Newton one
(pixels independent) and the cluster-robust one for several tile sizes; printed:
coverage of the truth, and the seed-to-seed spread of log(estimate) against the mean
standard error each claims (1.0 = honest). Minutes on 2 cores:

    python benchmarks/accuracy_intervals.py [--mesh same|cross] [--seeds 11,...] [--size 96]
"""

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import fitting  # noqa: E402
from fitting.solvers._uncertainty import Z95, cluster_meat, covariance, standard_errors  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
from data_synthetic import make_silhouette_targets as mst  # noqa: E402

DAY = 86400.0
SEEDS = "11,12,13,14,15,16,17,18,19,20"  # fixed before the first fit
NAMES = ("ks", "diffusivity")


def errors_by_covariance(fit, tiles):
    """{"gauss-newton": se, "tile N": se, ...} of the named parameters (`NAMES`), in log
    coordinates, at the fit (the image offsets' columns take part in the covariance, then are dropped)."""
    obj = dataclasses.replace(fit.objective, autodiff="forward")
    x = jnp.asarray(fit.report.x)
    r, jac = fitting.silhouettes.jacobian_by_columns(obj, x, fit.data)
    n, p = fit.report.stats["n_informative_pixels"], jac.shape[1]
    jtj = jac.T @ jac
    out = {"gauss-newton": standard_errors(covariance(jtj, float(r @ r) / (n - p)))}
    for t in tiles:
        meat, g = cluster_meat(jac, r, obj.row_clusters(fit.data, t))
        out[f"tile {t}"] = standard_errors(covariance(jtj, 1.0, meat)) if g >= 2 * p else np.full(p, np.nan)
    # What the fit reports: its intervals' kind (16-px tiles) with the outline's model error (issue 29).
    out["reported (16 px + outline)"] = np.asarray(fit.report.stderr_x, np.float64)
    return {k: v[: len(NAMES)] for k, v in out.items()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mesh", choices=("same", "cross"), default="same")
    ap.add_argument("--size", type=int, default=96)
    ap.add_argument("--views", type=int, default=2)
    ap.add_argument("--days", default="0,10,20,40")
    ap.add_argument("--seeds", default=SEEDS)
    ap.add_argument("--tiles", default="4,8,16,32")
    ap.add_argument("--json", type=Path, default=None, help="also write the per-seed numbers here")
    a = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp())
    model = mst.fit_model(tmp / "pear")
    truth = mst.truth_model() if a.mesh == "cross" else model
    times = [float(d) * DAY for d in a.days.split(",")]
    tiles = [int(t) for t in a.tiles.split(",")]
    cams = mst.cameras(a.size, a.views)
    print(f"{a.mesh} mesh: truth {truth.n_tets} tets, fit {model.n_tets} tets; {a.views} views x {len(times)} times at {a.size}^2")
    rows = []
    for seed in (int(s) for s in a.seeds.split(",")):
        man = mst.write_targets(tmp / f"t{seed}", truth, times, cams, seed=seed)
        c, obs = fitting.load_manifest(man)
        t0 = time.perf_counter()
        start = mst.run_params(model, ks=mst.TRUTH["ks"] * 1.5, diffusivity=mst.TRUTH["diffusivity"] * 0.5)
        fit = fitting.fit_silhouettes(model, start, c, obs, NAMES, solver=fitting.SolverOptions(max_steps=60))
        est = np.log([fit.report.values[k] for k in NAMES])
        se = errors_by_covariance(fit, tiles)
        rows.append({"seed": seed, "log_error": (est - np.log([mst.TRUTH[k] for k in NAMES])).tolist(),
                     "converged": fit.report.converged, "se": {k: v.tolist() for k, v in se.items()}})
        print(f"seed {seed}: {fit.report.stats['num_steps']} steps, {time.perf_counter() - t0:.0f} s; errors "
              + ", ".join(f"{k} {100 * np.expm1(e):+.1f} %" for k, e in zip(NAMES, rows[-1]["log_error"]))
              + "; se " + ", ".join(f"{k} [{', '.join(f'{s:.3f}' for s in v)}]" for k, v in se.items()), flush=True)
    err = np.array([r["log_error"] for r in rows])
    spread = np.sqrt(np.mean((err - err.mean(axis=0)) ** 2, axis=0) * len(err) / max(len(err) - 1, 1))
    print(f"\n{len(rows)} seeds; seed-to-seed std of log(estimate): " + ", ".join(f"{k} {s:.4f}" for k, s in zip(NAMES, spread)))
    print("| covariance | " + " | ".join(f"{k}: covers truth | {k}: std / mean se" for k in NAMES) + " |")
    for key in rows[0]["se"]:
        se = np.array([r["se"][key] for r in rows])
        cover = np.abs(err) <= Z95 * se
        cells = [f"{int(cover[:, j].sum())}/{len(rows)} | {spread[j] / np.nanmean(se[:, j]):.2f}" for j in range(len(NAMES))]
        print(f"| {key} | " + " | ".join(cells) + " |")
    if a.json:
        a.json.write_text(json.dumps({"args": vars(a) | {"json": str(a.json)}, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
