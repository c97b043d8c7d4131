"""Synthetic silhouette targets for the silhouette fits, made honestly.

    python data_synthetic/make_silhouette_targets.py [--out data_synthetic/targets/pear_silhouettes]

* the ground truth runs on a *finer and differently tetrahedralised* mesh than
  the one fitted: the committed pear surface (32 x 44 samples) tetrahedralised
  by fTetWild at a 6 mm edge length (6.8k tets, 2.3k skin faces), while fits use
  the same procedural pear re-sampled at a coarser surface resolution
  (`pear_surface`, default 24 x 32) and meshed at 10 mm (3.4k tets, 1.4k faces);
  fTetWild is not deterministic, so both are committed (``meshes/tests/``, written
  by make_test_meshes.py) and `truth_model` / `fit_model` read them (the stored
  targets were made before that, on a draw of 7.2k tets: ``truth.json``);
* masks are rendered with **pyrender** (`data_synthetic/pyrender_masks.py`'s
  coverage-resolved white-on-black render), not with the JAX rasteriser;
* boundary jitter: every pixel within 1 px of the mask's boundary flips with
  probability `jitter` (seeded), i.e. a random 1 px erosion/dilation.

The manifest follows `fitting.silhouettes._manifest` (cameras in pyrender's convention,
masks as PNGs relative to it); ``truth.json`` beside it records the truth.
Only the small default target (2 views x 4 times at 96^2) is stored in git;
tests regenerate what they need.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402
from scipy import ndimage  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

from data_synthetic import make_fruits as mf  # noqa: E402
import wither_jax as wj  # noqa: E402
from fitting import Observation  # noqa: E402
from fitting.silhouettes import camera_from_description, write_manifest, write_mask  # noqa: E402

PEAR_OBJ = wj.fruit_files("pear").surface  # the packaged pear
TEST_MESHES = HERE / "meshes" / "tests"  # committed tet meshes of `fit_model` / `truth_model` (make_test_meshes.py)
PEAR = wj.load_fruit("pear")
# A warm, dry store so that silhouettes change by several pixels in 40 days
# (V/V0 0.60), without the skin reaching phi_min (min phi 0.24): at the floor the
# loss becomes limited by the skin tets' thickness, i.e. by the mesh.
MODE = dict(mode="physical")
CLIMATE = dict(temperature=25.0, rh=0.4)
# The contraction solved to its fixed point each step: the volume a mesh reaches
# does not depend on its resolution (the one-sweep "shape" mean lags by a
# mesh-dependent amount: V/V0 0.87 on the truth mesh vs 0.75 on a 1k-tet one).
SETTINGS = dict(contraction="solve")
TRUTH = dict(ks=80.0, diffusivity=1e-10)
DAY = 86400.0


def pear_surface(n_lat: int = 12, n_lon: int = 16) -> trimesh.Trimesh:
    """The procedural pear of `make_fruits.py` re-sampled at another resolution (same seed, same
    placement and scale as the committed 32 x 44 surface)."""
    rng = mf.rng_of("pear")
    shape = mf.pear_shape(rng)
    vh, *_ = mf.revolve(shape, 32, 44)
    centre = (vh.max(0) + vh.min(0)) / 2
    scale = 0.09 / (vh.max(0) - vh.min(0))[2]
    v, f, _, _ = mf.revolve(shape, n_lat, n_lon)
    m = trimesh.Trimesh((v - centre) * scale, f, process=False)
    if m.volume < 0:
        m = trimesh.Trimesh(m.vertices, f[:, ::-1], process=False)
    assert m.is_watertight and m.volume > 0
    return m


def fit_surface_path(cache_dir: str | os.PathLike, n_lat: int = 24, n_lon: int = 32) -> Path:
    """``cache_dir/pear_<n_lat>x<n_lon>.obj``: the `pear_surface` that fits mesh, written there once."""
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    path = cache_dir / f"pear_{n_lat}x{n_lon}.obj"
    if not path.exists():
        pear_surface(n_lat, n_lon).export(path)
    return path


def _mm(length_m: float) -> str:
    return f"{length_m * 1e3:g}".replace(".", "p")


def fit_mesh_name(n_lat: int = 24, n_lon: int = 32, edge_length: float = 0.010) -> str:
    """The committed mesh of `fit_model`'s settings: ``pear_24x32_e10mm`` (``.node``/``.ele`` in `TEST_MESHES`)."""
    return f"pear_{n_lat}x{n_lon}_e{_mm(edge_length)}mm"


def truth_mesh_name(edge_length: float = 0.006) -> str:
    """The committed mesh of `truth_model`'s settings: ``pear_surface_e6mm`` (the committed surface.obj)."""
    return f"pear_surface_e{_mm(edge_length)}mm"


def committed_model(name: str) -> wj.Model | None:
    """The committed tet mesh ``TEST_MESHES/<name>.node`` as a `Model` (no re-meshing), or None if there is none."""
    path = TEST_MESHES / f"{name}.node"
    return wj.load_model(path) if path.is_file() else None


def fit_model(cache_dir: str | os.PathLike, n_lat: int = 24, n_lon: int = 32, edge_length: float = 0.010, *,
              committed: bool = True) -> wj.Model:
    """The coarse model that fits use: the committed mesh of these settings if there is one
    (`TEST_MESHES`, written by make_test_meshes.py: fTetWild is not deterministic, so tests and
    notebooks get one mesh, always); else (or with ``committed=False``) the surface written to
    ``cache_dir``, tetrahedralised by fTetWild, cached there."""
    if committed and (model := committed_model(fit_mesh_name(n_lat, n_lon, edge_length))) is not None:
        return model
    return wj.load_model(fit_surface_path(cache_dir, n_lat, n_lon), edge_length=edge_length)


def add_fit_mesh_arguments(ap) -> None:
    """The benchmarks' flags for the fitted mesh: ``--fit-surface``, ``--fit-edge``, ``--same-mesh``."""
    ap.add_argument("--fit-surface", default="24x32",
                    help="latitude x longitude samples of the fitted mesh's surface (32x44: the truth's own surface)")
    ap.add_argument("--fit-edge", type=float, default=0.010, help="tet edge length of the fitted mesh, m")
    ap.add_argument("--same-mesh", action="store_true",
                    help="diagnostic: fit on the truth mesh itself (an inverse crime: what the silhouettes can identify)")


def fit_model_from_arguments(args, cache_dir: str | os.PathLike, truth: wj.Model) -> wj.Model:
    """The fitted model that `add_fit_mesh_arguments`' flags ask for."""
    if args.same_mesh:
        return truth
    n_lat, n_lon = (int(v) for v in args.fit_surface.split("x"))
    return fit_model(cache_dir, n_lat, n_lon, edge_length=args.fit_edge)


def truth_model(edge_length: float = 0.006, *, committed: bool = True) -> wj.Model:
    """The fine ground-truth model: the committed pear surface, fTetWild at ``edge_length`` (the
    committed mesh of that edge length if there is one, unless ``committed=False``; see `fit_model`)."""
    if committed and (model := committed_model(truth_mesh_name(edge_length))) is not None:
        return model
    return wj.load_model(PEAR_OBJ, edge_length=edge_length, cache_dir=ROOT / "build" / "wither-cache")  # not in the package


def cameras(size: int = 96, n_views: int = 2, distance: float = 0.2, yfov: float = 0.55):
    """``n_views`` cameras around the upright (z-up) pear, alternating elevations 0 and 35 degrees."""
    out = []
    for i in range(n_views):
        out.append(camera_from_description(distance, 35.0 * (i % 2), 360.0 * i / n_views + 20.0, yfov, size, size,
                                           name=f"view{i}", up=(0.0, 0.0, 1.0)))
    return out


def render_mask(vertices, faces, camera):
    """pyrender's mask of a triangle mesh (coverage >= 1/2)."""
    from data_synthetic.pyrender_masks import render_mask as _render

    return _render(trimesh.Trimesh(np.asarray(vertices, np.float64), np.asarray(faces), process=False), camera)


def jitter_boundary(mask, rng, p: float = 0.3):
    """Flip each pixel within 1 px of the boundary with probability ``p`` (random 1 px erosion/dilation)."""
    m = np.asarray(mask, bool)
    ring = ndimage.binary_dilation(m) & ~ndimage.binary_erosion(m)
    flip = ring & (rng.random(m.shape) < p)
    out = m ^ flip
    lab, n = ndimage.label(out)
    if n > 1:  # keep the fruit one piece, as a photo mask would be
        out = lab == (1 + np.argmax(ndimage.sum(out, lab, range(1, n + 1))))
    return ndimage.binary_fill_holes(out)


def constant_rate_params(model, rate: float, dt: float):
    """The pear in the constant-rate mode (``rate`` 1/s, D 1e-10, step ``dt`` s), float64: the small
    silhouette-fit cases of the tests."""
    return wj.make_params(model, PEAR, mode="constant", rate=rate, diffusivity=1e-10, dt=dt, dtype=jnp.float64)


def run_params(model, *, dt: float = 2 * DAY, loss_multiplier=None, **overrides):
    """`wither_jax.Params` of the pear run: mode, climate, settings and truth, with ``overrides``."""
    import jax.numpy as jnp

    kw = dict(MODE, **CLIMATE, **SETTINGS, **TRUTH)
    kw.update(overrides)
    return wj.make_params(model, PEAR, dt=dt, dtype=jnp.float64, loss_multiplier=loss_multiplier, **kw)


def simulate_truth(model, times_s, *, dt: float = 2 * DAY, loss_multiplier=None, **overrides):
    """Skin positions of the ground-truth run at ``times_s`` (each a multiple of ``dt``)."""
    params = run_params(model, dt=dt, loss_multiplier=loss_multiplier, **overrides)
    n = int(round(max(times_s) / dt))
    _, curve = wj.rollout(model, params, wj.init_state(model, params), n, 1, save_fields=True)
    idx = [int(round(t / dt)) for t in times_s]
    return [np.asarray(curve.positions[i]) for i in idx], curve


def write_targets(out: str | os.PathLike, model, times_s, cams, *, seed: int = 0, jitter: float = 0.3, truth: dict | None = None,
                  **sim) -> Path:
    """Render the truth at ``times_s`` from ``cams``, jitter, write masks + ``manifest.json`` + ``truth.json``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    positions, curve = simulate_truth(model, times_s, **sim)
    rng = np.random.default_rng(seed)
    faces = np.asarray(model.boundary_faces)
    obs = []
    for t, pos in zip(times_s, positions):
        for cam in cams:
            m = render_mask(pos, faces, cam)
            if jitter > 0:
                m = jitter_boundary(m, rng, jitter)
            name = f"{cam.name}_t{int(round(t / DAY)):03d}d.png"
            write_mask(out / name, m)
            obs.append(Observation(float(t), cam.name, m, name))
    write_manifest(out / "manifest.json", cams, obs)
    doc = {"fruit": "pear", "truth_mesh": {"surface": str(PEAR_OBJ.relative_to(ROOT)) if PEAR_OBJ.is_relative_to(ROOT) else str(PEAR_OBJ), "tets": model.n_tets,
                                           "skin_faces": int(len(faces))},
           "climate": {k: sim.get(k, v) for k, v in CLIMATE.items()}, "settings": {**MODE, **SETTINGS},
           "params": {**TRUTH, **{k: v for k, v in sim.items() if k != "loss_multiplier" and k not in CLIMATE}},
           "times_s": [float(t) for t in times_s], "jitter": jitter, "seed": seed,
           "volume_m3": [float(v) for v in np.asarray(curve.observables.volume_m3)]}
    if truth:
        doc.update(truth)
    (out / "truth.json").write_text(json.dumps(doc, indent=1) + "\n")
    return out / "manifest.json"


def side_patch(patches) -> int:
    """The patch on the pear's body facing +x (seen edge-on by several cameras): where to plant a cut."""
    c = np.asarray(patches.centroids)
    return int(np.argmax(c[:, 0] / np.linalg.norm(c, axis=1) - np.abs(c[:, 2]) / 0.045))


def plant_cut(truth: wj.Model, patches, patch: int, multiplier: float = 5.0) -> np.ndarray:
    """Per-face multipliers of the fine mesh: ``multiplier`` on the faces nearest the fit mesh's ``patch``
    centroid (Voronoi cells of the fit mesh's patch centroids), 1 elsewhere."""
    x = np.asarray(truth.rest_nodes)[np.asarray(truth.boundary_faces)].mean(axis=1)
    d = ((x[:, None, :] - np.asarray(patches.centroids)[None]) ** 2).sum(-1)
    return np.where(np.argmin(d, axis=1) == patch, multiplier, 1.0)


def main(argv=None):
    import jax

    jax.config.update("jax_enable_x64", True)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(HERE / "targets" / "pear_silhouettes"))
    ap.add_argument("--size", type=int, default=96)
    ap.add_argument("--views", type=int, default=2)
    ap.add_argument("--days", default="0,10,20,40")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    times = [float(d) * DAY for d in a.days.split(",")]
    path = write_targets(a.out, truth_model(), times, cameras(a.size, a.views), seed=a.seed)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
