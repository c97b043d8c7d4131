"""The tet meshes that tests and notebooks use, committed: fTetWild is not deterministic.

    python data_synthetic/make_test_meshes.py [NAME ...] [--list]

fTetWild (pytetwild) gives a different mesh on every run, even on one thread, and
a test's measured numbers move with the mesh (test_image_offset missed a bound of
0.1 standard errors at 0.104 on a fresh clone's pear). So the meshes that tests
build are made once, here, and kept in git as TetGen ``.node``/``.ele`` files
(0-based, 17 significant digits: exact float64) under ``meshes/tests/``, named
by what made them. The helpers read them when they exist for exactly these
settings, and mesh (as before) otherwise:

* ``pear_<lat>x<lon>_e<edge>mm``: `make_silhouette_targets.fit_model` (the
  procedural pear re-sampled at lat x lon, fTetWild at that edge length);
* ``pear_surface_e<edge>mm``: `make_silhouette_targets.truth_model` (the
  committed ``fruits/pear/surface.obj``);
* ``sphere_r<radius>mm_ico<subdivisions>_f<edge_length_fac>``: data_synthetic/sphere_meshes.py's
  `sphere_mesh` (pytetwild on a trimesh icosphere; ``p`` for a decimal point).

Running this re-meshes (a new draw: tests whose numbers depend on the mesh may
need their measured values re-checked) and overwrites the files. Only the
meshing tests (tests/test_meshing.py, tests/test_tetgen.py, `wither mesh`) mesh.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
OUT = HERE / "meshes" / "tests"

import numpy as np  # noqa: E402

from data_synthetic import make_silhouette_targets as mst  # noqa: E402
from data_synthetic.sphere_meshes import sphere_mesh, sphere_mesh_name  # noqa: E402
from wither_jax._meshing import tetrahedralize_cached  # noqa: E402
from wither_jax._tetgen import write_tetgen  # noqa: E402

# (n_lat, n_lon, edge_length) of the fitted pears the tests and notebooks use:
# test_image_offset / test_registration (12 x 16, 12 mm), test_fit_silhouettes and
# notebooks/03 (24 x 32, 10 mm, `fit_model`'s defaults).
FIT_PEARS = ((12, 16, 0.012), (24, 32, 0.010))
TRUTH_EDGES = (0.006,)  # `truth_model`'s default
SPHERES = (dict(radius=0.035, subdivisions=2, edge_length_fac=0.2),)  # `sphere_mesh`'s defaults


def _fit_pear(n_lat, n_lon, edge, tmp):
    return tetrahedralize_cached(mst.fit_surface_path(tmp, n_lat, n_lon), tmp / "cache", edge_length=edge)


def _truth_pear(edge, tmp):
    return tetrahedralize_cached(mst.PEAR_OBJ, tmp / "cache", edge_length=edge)


def _sphere(kw, tmp):
    nodes, tets = sphere_mesh(**kw, committed=False)
    return nodes, tets, np.zeros(len(tets), np.int8)


def recipes():
    """``{name: make(tmp) -> (nodes, tets, material)}`` for every committed mesh."""
    out = {}
    for n_lat, n_lon, edge in FIT_PEARS:
        out[mst.fit_mesh_name(n_lat, n_lon, edge)] = lambda tmp, a=(n_lat, n_lon, edge): _fit_pear(*a, tmp)
    for edge in TRUTH_EDGES:
        out[mst.truth_mesh_name(edge)] = lambda tmp, e=edge: _truth_pear(e, tmp)
    for kw in SPHERES:
        out[sphere_mesh_name(**kw)] = lambda tmp, kw=kw: _sphere(kw, tmp)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("names", nargs="*", help="meshes to remake (default: all)")
    ap.add_argument("--list", action="store_true", help="list the meshes and stop")
    a = ap.parse_args(argv)
    made = recipes()
    if a.list:
        print("\n".join(made))
        return 0
    unknown = sorted(set(a.names) - set(made))
    if unknown:
        ap.error(f"unknown mesh {', '.join(unknown)}; known: {', '.join(made)}")
    OUT.mkdir(parents=True, exist_ok=True)
    for name in a.names or made:
        with tempfile.TemporaryDirectory() as tmp:
            nodes, tets, material = made[name](Path(tmp))
        write_tetgen(OUT / name, nodes, tets, tet_attributes=material if np.any(material) else None)
        size = sum((OUT / f"{name}{ext}").stat().st_size for ext in (".node", ".ele"))
        print(f"{name}: {len(nodes)} nodes, {len(tets)} tets, {size / 1e3:.0f} kB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
