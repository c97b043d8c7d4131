"""Skin embedding, crump values and UV baking (no OpenGL)."""

import numpy as np
import pytest

from wither_jax import WitherInputError, load_default_apple
from wither_jax.skin import crump_values, embed_points, load_surface_obj, rasterize_uv, spherical_uv_surface
from wither_jax.skin._embedding import embed_nodes, fit_to_mesh
from wither_jax.skin._run import embedded_apple_surface


@pytest.fixture(scope="module")
def apple():
    model, _ = load_default_apple()
    surface = load_surface_obj(embedded_apple_surface())
    return model, surface, embed_points(model.rest_nodes, model.tets, surface.vertices)


def test_embedding_reproduces_rest_surface(apple):
    model, surface, emb = apple
    assert emb.n_clamped == 0
    np.testing.assert_allclose(emb.deform(model.tets, model.rest_nodes), surface.vertices, rtol=0, atol=1e-15)
    # The skin bulges slightly past the coarse tet boundary: small extrapolation only.
    assert emb.bary.min() > -0.5
    np.testing.assert_allclose(emb.bary.sum(1), 1.0, atol=1e-12)


@pytest.mark.parametrize("s", [0.7, 0.93, 1.2])
def test_embedding_follows_uniform_scaling_and_affine_maps(apple, s):
    model, surface, emb = apple
    c = np.array([0.001, -0.002, 0.003])
    np.testing.assert_allclose(emb.deform(model.tets, c + s * model.rest_nodes), c + s * surface.vertices, atol=1e-15)
    a = np.array([[1.0, 0.1, 0.0], [0.0, s, 0.05], [0.02, 0.0, 0.9]])
    np.testing.assert_allclose(emb.deform(model.tets, model.rest_nodes @ a.T), surface.vertices @ a.T, atol=1e-15)


def test_far_outside_points_are_clamped(apple):
    model, _, _ = apple
    far = np.array([[0.2, 0.0, 0.0]])  # ~3 fruit radii outside
    emb = embed_points(model.rest_nodes, model.tets, far)
    assert emb.n_clamped == 1 and emb.bary.min() >= 0


def test_fallback_boundary_with_spherical_uvs_is_exact(apple):
    model, _, _ = apple
    surface, node = spherical_uv_surface(model.rest_nodes, model.boundary_faces)
    assert surface.generated_uv
    emb = embed_nodes(model.tets, node, model.n_nodes)
    np.testing.assert_array_equal(emb.deform(model.tets, model.rest_nodes), model.rest_nodes[node])
    # Faces across the u seam are cut (u may run past 1); only faces at the poles stay wide.
    fu = surface.uv[surface.faces, 0]
    wide = fu.max(1) - fu.min(1) > 0.5
    assert wide.mean() < 0.005
    v = surface.uv[surface.faces[wide], 1]
    assert np.all((v.min(1) < 0.05) | (v.max(1) > 0.95))


def test_crump_is_zero_at_rest_and_one_minus_scale():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(30, 3))
    f = rng.integers(0, 30, size=(40, 3))
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    np.testing.assert_array_equal(crump_values(v, v, f), 0.0)
    np.testing.assert_allclose(crump_values(v, 0.9 * v, f), 0.1, atol=1e-12)
    np.testing.assert_array_equal(crump_values(v, 1.1 * v, f), 0.0)  # stretching is no crumpling


def test_uv_raster_bakes_linear_fields_exactly():
    # Two triangles covering the unit square; a field linear in (u, v) is reproduced at texel centres.
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    r = rasterize_uv(uv, faces, 32)
    assert r.covered.all()
    vals = 2.0 * uv[:, 0] - 3.0 * uv[:, 1]
    c = (np.arange(32) + 0.5) / 32
    uu, vv = np.meshgrid(c, 1 - c)
    np.testing.assert_allclose(r.bake(vals), 2 * uu - 3 * vv, atol=1e-5)


def test_uv_raster_dilates_background(apple):
    _, surface, _ = apple
    r = rasterize_uv(surface.uv, surface.faces, 64)
    assert 0.5 < r.covered.mean() <= 1.0
    baked = r.bake(np.ones(len(surface.vertices)))
    np.testing.assert_allclose(baked, 1.0, atol=1e-5)  # background filled too: no dark seams


def test_fit_to_mesh_detects_rescaled_runs(apple):
    model, surface, _ = apple
    assert fit_to_mesh(surface, model.rest_nodes) is surface
    scaled = fit_to_mesh(surface, 0.5 * model.rest_nodes)
    np.testing.assert_allclose(scaled.vertices, 0.5 * surface.vertices, rtol=1e-3)
    squashed = model.rest_nodes * [1.0, 1.0, 0.5]
    assert fit_to_mesh(surface, squashed) is None


def test_bad_surfaces(tmp_path):
    with pytest.raises(WitherInputError, match="not found"):
        load_surface_obj(tmp_path / "nope.obj")
    bad = tmp_path / "bad.obj"
    bad.write_text("this is not an obj\n")
    with pytest.raises(WitherInputError):
        load_surface_obj(bad)
    no_uv = tmp_path / "no_uv.obj"
    no_uv.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    assert load_surface_obj(no_uv) is None
