"""Accuracy experiment (issue 3): how much a silhouette's response to drying depends on the mesh.

D is fitted from how the outline changes as the pear dries, so the fit can be no
better than the forward model's outline change agrees between meshes. For meshes
of one surface (the committed pear, fTetWild at several edge lengths) this prints
the change of each view's hard-silhouette area (pixels at ``--size``²):

* ``full``: the 40-day run at the truth parameters, and what +12 % in D does to it
  (D's signal) on two of the meshes;
* ``field``: the ``solve`` contraction alone under one prescribed water field (an
  ``--layer``-deep drying skin layer, wetter at the bottom), given to every tet
  as its average over 64 random points (``--centroid``: its centroid value).

    python benchmarks/accuracy_mesh_response.py [--edges 12,10,6,4,3] [--size 512] [--centroid]
"""

import argparse
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

import fitting  # noqa: E402
import wither_jax as wj  # noqa: E402
from wither_jax._contraction import contract  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
from data_synthetic import make_silhouette_targets as mst  # noqa: E402


def areas(model, positions, cams):
    return np.array([float(fitting.silhouettes.hard_silhouette(positions, model.boundary_faces, c, max_faces_per_tile=256).sum())
                     for c in cams])


def final_areas(model, cams, **overrides):
    """Silhouette areas at the end of the 40-day run (20 steps of 2 days)."""
    p = mst.run_params(model, **overrides)
    _, curve = wj.rollout(model, p, wj.init_state(model, p), 20, 1, save_fields=True)
    return areas(model, np.asarray(curve.positions[-1]), cams)


def prescribed_phi(model, tree, layer, centroid):
    x = model.rest_nodes[model.tets]
    w = np.full((1, 4), 0.25) if centroid else np.random.default_rng(0).dirichlet(np.ones(4), size=64)
    pts = np.einsum("qk,tkd->tqd", w, x)
    depth = tree.query(pts.reshape(-1, 3))[0].reshape(len(x), -1)
    return (1 - 0.45 * np.exp(-depth / layer) * (1 + pts[..., 2] / 0.09)).mean(axis=1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--edges", default="12,10,6,4,3", help="fTetWild edge lengths, mm")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--layer", type=float, default=0.008, help="depth of the prescribed drying layer, m")
    ap.add_argument("--centroid", action="store_true", help="prescribed field at tet centroids instead of tet averages")
    a = ap.parse_args(argv)
    cams = mst.cameras(a.size, 2)
    surface = trimesh.load(mst.PEAR_OBJ, process=False)
    tree = cKDTree(trimesh.sample.sample_surface_even(surface, 200000, seed=0)[0])
    edges = [float(e) / 1000 for e in a.edges.split(",")]
    signal_at = {edges[1], edges[-2]} if len(edges) > 2 else {edges[0]}
    print(f"outline change (px at {a.size}^2, views 0 and 1), one surface, fTetWild at {a.edges} mm")
    for e in edges:
        model = mst.truth_model(e)
        rest = areas(model, model.rest_nodes, cams)
        full = final_areas(model, cams)
        line = f"{e * 1000:4.0f} mm, {model.n_tets:6d} tets: full run {full - rest}"
        if e in signal_at:
            line += f" (+12 % D: {final_areas(model, cams, diffusivity=1.12 * mst.TRUTH['diffusivity']) - full})"
        phi = jnp.asarray(prescribed_phi(model, tree, a.layer, a.centroid))
        moved = np.asarray(contract(model, mst.run_params(model), jnp.asarray(model.rest_nodes), phi))
        line += f"; prescribed field {areas(model, moved, cams) - rest}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
