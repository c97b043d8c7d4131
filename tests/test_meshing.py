"""Surface loading and tetrahedralisation (fTetWild via pytetwild)."""

from pathlib import Path

import numpy as np
import pytest
import trimesh

import wither_jax as wj
from wither_jax import _meshing
from wither_jax._errors import WitherInputError
from wither_jax._meshing import load_surface, tetrahedralize, tetrahedralize_cached
from wither_jax._topology import signed_volumes
from wither_jax._tetgen import boundary_faces


def _surface(name):
    """A preset's packaged surface, or the torus of data_synthetic/fruits."""
    files = wj.fruit_files(name)
    return files.surface if files else Path(__file__).resolve().parents[1] / "data_synthetic" / "fruits" / name / "surface.obj"


@pytest.fixture(scope="module")
def sphere():
    return trimesh.creation.icosphere(subdivisions=3, radius=1.0)


@pytest.fixture(scope="module")
def sphere_tets(sphere):
    return tetrahedralize(sphere, edge_length=0.3)


def test_sphere_positive_volume_and_boundary(sphere, sphere_tets):
    nodes, tets, material = sphere_tets
    assert nodes.dtype == np.float64 and tets.dtype == np.int64 and material.dtype == np.int8
    vol = signed_volumes(nodes, tets)
    assert np.all(vol > 0)
    assert abs(vol.sum() / sphere.volume - 1) < 0.02
    assert np.array_equal(np.unique(tets), np.arange(len(nodes)))  # no unreferenced nodes
    assert np.all(material == 0)
    # The boundary is a closed surface lying on the input sphere.
    bnd = trimesh.Trimesh(nodes, boundary_faces(tets), process=True)
    assert bnd.is_watertight and bnd.volume > 0
    r = np.linalg.norm(bnd.vertices, axis=1)
    assert np.all(np.abs(r - 1) < 0.02)
    assert abs(bnd.area / sphere.area - 1) < 0.02


def test_halving_edge_length_grows_count(sphere, sphere_tets):
    _, fine, _ = tetrahedralize(sphere, edge_length=0.15)
    ratio = len(fine) / len(sphere_tets[1])
    assert 3 < ratio < 16, ratio


def test_core_classification():
    outer = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    inner = trimesh.creation.icosphere(subdivisions=2, radius=0.5)
    nodes, tets, material = tetrahedralize(outer, edge_length=0.3, core=inner)
    vol = signed_volumes(nodes, tets)
    assert np.all(vol > 0)
    assert set(np.unique(material)) == {0, 1}
    # The core boundary is embedded, so the core volume is recovered closely.
    assert abs(vol[material == 1].sum() / inner.volume - 1) < 0.03
    r = np.linalg.norm(nodes[tets].mean(1), axis=1)
    assert np.all(r[material == 1] < 0.5) and np.all(r[material == 0] > 0.45)


def test_core_outside_raises(sphere):
    far = trimesh.creation.icosphere(subdivisions=1, radius=0.2).apply_translation([3, 0, 0])
    with pytest.raises(WitherInputError, match="core surface is not inside"):
        tetrahedralize(sphere, core=far)


def test_winding_number(sphere):
    w = _meshing.winding_number(sphere, np.array([[0, 0, 0], [0.5, 0.2, 0.1], [2, 0, 0], [0, 0, -1.5]]))
    np.testing.assert_allclose(w, [1, 1, 0, 0], atol=1e-9)


def test_bad_edge_length(sphere):
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(WitherInputError, match="edge_length must be positive"):
            tetrahedralize(sphere, edge_length=bad)
    with pytest.raises(WitherInputError, match="exceeds the bounding-box"):
        tetrahedralize(sphere, edge_length=10.0)


def _obj(tmp_path, mesh, name="s.obj"):
    path = tmp_path / name
    mesh.export(path)
    return path


def test_load_surface_scale_size_and_errors(tmp_path, sphere):
    path = _obj(tmp_path, sphere)
    m = load_surface(path, size=0.05)
    assert m.is_watertight and np.isclose(m.extents.max(), 0.05)
    assert np.isclose(load_surface(path, scale=0.01).extents.max(), 0.02)
    with pytest.raises(WitherInputError, match="not both"):
        load_surface(path, scale=1.0, size=1.0)
    with pytest.raises(WitherInputError, match="size must be a positive"):
        load_surface(path, size=0.0)
    with pytest.raises(WitherInputError, match="not found"):
        load_surface(tmp_path / "missing.obj")
    (tmp_path / "empty.obj").write_text("# nothing\n")
    with pytest.raises(WitherInputError, match="no triangles|cannot read"):
        load_surface(tmp_path / "empty.obj")


def test_non_watertight_raises(tmp_path, sphere):
    holed = trimesh.Trimesh(sphere.vertices, sphere.faces[5:], process=False)
    with pytest.raises(WitherInputError, match="not watertight.*fill_holes"):
        load_surface(_obj(tmp_path, holed))


def test_inside_out_is_flipped(tmp_path, sphere):
    inv = trimesh.Trimesh(sphere.vertices, sphere.faces[:, ::-1], process=False)
    assert load_surface(_obj(tmp_path, inv)).volume > 0


@pytest.mark.parametrize("name", ["apple", "pear", "plum", "grape", "orange", "torus"])
def test_synthetic_fruit_surfaces_load_closed(name):
    """UV seams are split on load; merging them must give a closed surface."""
    raw = trimesh.load(_surface(name), force="mesh", process=True)
    assert raw.visual.uv is not None and len(raw.visual.uv) == len(raw.vertices)
    m = load_surface(_surface(name))
    assert m.is_watertight and m.volume > 0 and len(m.faces) <= 3000


def test_cache_hit_skips_ftetwild(tmp_path, monkeypatch):
    outer = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    inner = trimesh.creation.icosphere(subdivisions=1, radius=0.4)
    obj, core = _obj(tmp_path, outer, "o.obj"), _obj(tmp_path, inner, "c.obj")
    cache = tmp_path / "cache"
    first = tetrahedralize_cached(obj, cache, size=0.05, edge_length=0.01, core_path=core)
    (npz,) = cache.glob("tets-*.npz")
    assert len(npz.stem) == len("tets-") + 16
    assert np.isclose(np.ptp(first[0][:, 0]), 0.05, rtol=0.02)  # core scaled with the outer
    assert first[2].sum() > 0

    def boom(*args, **kwargs):
        raise AssertionError("fTetWild called on a cache hit")

    monkeypatch.setattr(_meshing, "_run_ftetwild", boom)
    again = tetrahedralize_cached(obj, cache, size=0.05, edge_length=0.01, core_path=core)
    for a, b in zip(first, again):
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)
    # Different settings -> different key -> recompute (here: the patched call).
    with pytest.raises(AssertionError, match="cache hit"):
        tetrahedralize_cached(obj, cache, size=0.05, edge_length=0.02, core_path=core)
