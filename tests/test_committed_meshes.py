"""The committed tet meshes of data_synthetic/meshes/tests/ (issue 15: fTetWild is not deterministic).

Tests and notebooks get these meshes from the helpers, never a fresh fTetWild draw;
only the meshing tests (test_meshing.py, test_tetgen.py, `wither mesh`) mesh. The
meshes must still be meshes of what their names say (a changed surface or setting
needs ``python data_synthetic/make_test_meshes.py``).
"""

from pathlib import Path

import numpy as np
import pytest
import trimesh

ROOT = Path(__file__).resolve().parents[1]
from data_synthetic import make_silhouette_targets as mst  # noqa: E402
from data_synthetic import make_test_meshes as mtm  # noqa: E402
from data_synthetic.sphere_meshes import sphere_mesh  # noqa: E402
from wither_jax import _meshing  # noqa: E402
from wither_jax._meshing import load_surface  # noqa: E402
from wither_jax._topology import signed_volumes  # noqa: E402
from wither_jax._tetgen import read_tetgen  # noqa: E402


def _surfaces():
    """``{name: the closed surface the committed mesh fills}``."""
    out = {mst.fit_mesh_name(a, b, e): mst.pear_surface(a, b) for a, b, e in mtm.FIT_PEARS}
    out |= {mst.truth_mesh_name(e): load_surface(mst.PEAR_OBJ) for e in mtm.TRUTH_EDGES}
    out |= {mtm.sphere_mesh_name(**kw): trimesh.creation.icosphere(kw["subdivisions"], radius=kw["radius"])
            for kw in mtm.SPHERES}
    return out


def test_every_committed_mesh_has_a_recipe_and_a_file():
    on_disk = {p.stem for p in mtm.OUT.glob("*.node")} | {p.stem for p in mtm.OUT.glob("*.ele")}
    assert on_disk == set(mtm.recipes()) == set(_surfaces())


@pytest.mark.parametrize("name", sorted(mtm.recipes()))
def test_committed_mesh_fills_its_surface(name):
    """Volume within 0.5 % of the surface's and the bounding box within 1e-3 of its diagonal
    (measured: -0.16 ... 0 % and <= 4e-4; another pear resolution's surface is 3 % off)."""
    surface = _surfaces()[name]
    mesh = read_tetgen(mtm.OUT / f"{name}.node")
    vol = signed_volumes(mesh.nodes, mesh.tets)
    assert vol.min() > 0
    assert abs(vol.sum() / surface.volume - 1) < 5e-3, vol.sum() / surface.volume - 1
    diag = np.linalg.norm(surface.extents)
    box = np.stack([mesh.nodes.min(0), mesh.nodes.max(0)])
    assert np.abs(box - surface.bounds).max() < 1e-3 * diag


def test_the_helpers_read_the_committed_meshes_without_meshing(tmp_path, monkeypatch):
    import pytetwild

    def boom(*a, **k):
        raise AssertionError("fTetWild called")

    monkeypatch.setattr(_meshing, "_run_ftetwild", boom)
    monkeypatch.setattr(pytetwild, "tetrahedralize", boom)
    for a, b, e in mtm.FIT_PEARS:
        model = mst.fit_model(tmp_path, a, b, e)
        assert model.n_tets == len(read_tetgen(mtm.OUT / f"{mst.fit_mesh_name(a, b, e)}.node").tets)
    for e in mtm.TRUTH_EDGES:
        assert mst.truth_model(e).n_tets == len(read_tetgen(mtm.OUT / f"{mst.truth_mesh_name(e)}.node").tets)
    for kw in mtm.SPHERES:
        _, tets = sphere_mesh(**kw)
        assert len(tets) == len(read_tetgen(mtm.OUT / f"{mtm.sphere_mesh_name(**kw)}.node").tets)
    assert not list(tmp_path.iterdir())  # no surface written, nothing cached
    with pytest.raises(AssertionError, match="fTetWild called"):  # other settings still mesh
        mst.fit_model(tmp_path, 12, 16, 0.02)
