import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh
from conftest import slow_unless

from data_synthetic.pyrender_masks import iou, render_mask
from fitting.silhouettes import camera_from_description, hard_silhouette, soft_iou_loss, soft_silhouette, tile_occupancy
from fitting.silhouettes._raster import AGGREGATES, CUTOFF, _soft_silhouette_dense
from wither_jax._errors import WitherInputError

# Compile-bound: XLA's optimisations off for this module (tests/conftest.py).
XLA_OPTIMISE = False


def _meshes():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.6)
    a = trimesh.creation.icosphere(subdivisions=3, radius=0.45)
    a.apply_translation([-0.35, 0.0, 0.0])
    b = trimesh.creation.icosphere(subdivisions=3, radius=0.35)
    b.apply_translation([0.4, 0.1, 0.05])
    # Two overlapping spheres (not a closed manifold union, but every triangle
    # is wound outward, which is all pyrender's depth pass needs).
    blob = trimesh.util.concatenate([a, b])
    torus = trimesh.creation.torus(major_radius=0.55, minor_radius=0.18, major_sections=48, minor_sections=16)
    torus.apply_transform(trimesh.transformations.rotation_matrix(0.9, [1, 0, 0]))
    return {"sphere": sphere, "blob": blob, "torus": torus}


MESHES = _meshes()
CAMERAS = [camera_from_description(3.0, 20.0, 30.0, 0.8, 256, 256, name="a"),
           camera_from_description(2.6, -35.0, 200.0, 0.7, 256, 256, target=(0.05, 0.0, 0.0), name="b")]


# The blob (two overlapping spheres) and the torus in make validate; the sphere in make test.
@pytest.mark.parametrize("name", slow_unless(sorted(MESHES), {"sphere"}))
def test_matches_pyrender(name):
    mesh = MESHES[name]
    for cam in CAMERAS:
        ref = render_mask(mesh, cam)
        # Ours see the camera under one name (its name is static in the rasteriser's compiled
        # program): both views of one size run one compilation of each of the four, not one each.
        view = dataclasses.replace(cam, name="view")
        hard = np.asarray(hard_silhouette(mesh.vertices, mesh.faces, view))
        soft = np.asarray(soft_silhouette(mesh.vertices, mesh.faces, view, sigma=0.02, aggregate="softras")) > 0.5
        assert iou(hard, ref) >= 0.99, (name, cam.name, iou(hard, ref))
        assert iou(soft, ref) >= 0.99, (name, cam.name, iou(soft, ref))
        # The contour aggregation's 0.5 level set is the hard silhouette at any sigma.
        contour = np.asarray(soft_silhouette(mesh.vertices, mesh.faces, view, sigma=2.0)) > 0.5
        np.testing.assert_array_equal(contour, hard)
        # Culling back faces leaves a closed outward-wound mesh's silhouette unchanged.
        if name != "blob":
            culled = np.asarray(hard_silhouette(mesh.vertices, mesh.faces, view, cull_backfaces=True))
            assert iou(culled, hard) >= 0.999


def _small_case():
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=0.5)
    cam = camera_from_description(2.0, 15.0, 25.0, 0.6, 40, 32)
    return jnp.asarray(mesh.vertices), jnp.asarray(mesh.faces), cam


def test_single_triangle_formula():
    # Independent NumPy evaluation of the SoftRas formula for one triangle.
    cam = camera_from_description(2.0, 0.0, 0.0, 0.6, 24, 20)
    v = jnp.asarray([[-0.2, -0.15, 0.0], [0.25, -0.1, 0.0], [0.0, 0.2, 0.0]])
    f = jnp.asarray([[0, 1, 2]])
    sigma = 0.7
    out = np.asarray(soft_silhouette(v, f, cam, sigma=sigma))
    from fitting.silhouettes import project
    tri = np.asarray(project(cam, v)[0])
    ys, xs = np.mgrid[0:20, 0:24] + 0.5
    p = np.stack([xs, ys], -1)
    d2 = np.full(xs.shape, np.inf)
    for k in range(3):
        a, b = tri[k], tri[(k + 1) % 3]
        t = np.clip(((p - a) @ (b - a)) / ((b - a) @ (b - a)), 0, 1)
        d2 = np.minimum(d2, np.sum((p - a - t[..., None] * (b - a)) ** 2, -1))
    def cross(a, b):
        return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]

    cross = [cross(tri[(k + 1) % 3] - tri[k], p - tri[k]) for k in range(3)]
    inside = np.all(np.stack(cross) >= 0, 0) | np.all(np.stack(cross) <= 0, 0)
    expected = 1 / (1 + np.exp(-np.where(inside, d2, -d2) / sigma))
    expected[~inside & (d2 > CUTOFF * sigma)] = 0.0
    np.testing.assert_allclose(out, expected, atol=1e-12)


# The fits' own aggregation (the contour) in make test, SoftRas's in make validate.
AGGREGATE_CASES = slow_unless(AGGREGATES, {"contour"})


# The tiles and the fallback are the same code for both aggregations.
@pytest.mark.parametrize("aggregate", AGGREGATE_CASES)
def test_tiling_is_exact_and_overflow_falls_back(aggregate):
    v, f, cam = _small_case()
    dense = np.asarray(_soft_silhouette_dense(v, f, cam, sigma=0.8, aggregate=aggregate))
    occ = tile_occupancy(v, f, cam, sigma=0.8, tile_size=8)
    kw = dict(sigma=0.8, aggregate=aggregate, tile_size=8)
    tiled = np.asarray(soft_silhouette(v, f, cam, max_faces_per_tile=occ, **kw))
    np.testing.assert_allclose(tiled, dense, atol=1e-6, rtol=0)
    assert 0.3 < dense.mean() < 0.9
    # Capacity exceeded: still exact (slow path), value and gradient.
    small = np.asarray(soft_silhouette(v, f, cam, max_faces_per_tile=2, **kw))
    np.testing.assert_allclose(small, dense, atol=1e-6, rtol=0)
    tgt = dense > 0.5
    g = lambda k: jax.jit(jax.grad(
        lambda x: soft_iou_loss(soft_silhouette(x, f, cam, max_faces_per_tile=k, **kw), tgt)))(v * 1.05)
    np.testing.assert_allclose(np.asarray(g(2)), np.asarray(g(occ + 8)), atol=1e-9)


@pytest.mark.slow  # make validate (~18 s); the contour level set against pyrender stays in make test
def test_contour_aggregation_is_unbiased_where_softras_is_fat():
    """Area of the soft silhouette against the hard one (a fine sphere at 96^2,
    edge-on faces at the rim): the contour sum stays within 0.5 % at sigma = 0.5
    and 2 px^2; SoftRas's product is several per cent larger."""
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.5)
    cam = camera_from_description(3.0, 10.0, 20.0, 0.5, 96, 96)
    hard = float(np.asarray(hard_silhouette(mesh.vertices, mesh.faces, cam)).sum())
    for sigma in (0.5, 2.0):
        contour = float(np.asarray(soft_silhouette(mesh.vertices, mesh.faces, cam, sigma=sigma)).sum())
        softras = float(np.asarray(soft_silhouette(mesh.vertices, mesh.faces, cam, sigma=sigma, aggregate="softras")).sum())
        assert abs(contour / hard - 1) < 0.005, (sigma, contour, hard)
        assert softras / hard - 1 > 0.02, (sigma, softras, hard)


def test_contour_forward_and_reverse_modes_agree():
    v, f, cam = _small_case()
    target = np.asarray(hard_silhouette(v * 0.9, f, cam))

    def loss(x, autodiff):
        return soft_iou_loss(soft_silhouette(x, f, cam, sigma=0.8, autodiff=autodiff), target)

    d = jnp.asarray(np.random.default_rng(0).normal(size=v.shape))
    rev = jnp.vdot(jax.grad(loss)(v, "reverse"), d)
    fwd = jax.jvp(lambda x: loss(x, "forward"), (v,), (d,))[1]
    assert abs(float(rev)) > 1e-3
    assert float(fwd) == pytest.approx(float(rev), rel=1e-9)


# Culled (as every fit rasterises) in make test; unculled in make validate.
@pytest.mark.parametrize("cull", slow_unless([True, False], {True}))
def test_contour_forward_rule_is_jax_own_jvp(cull, monkeypatch):
    """The contour aggregation's hand-written JVP (each pixel's winning pair's gradient) equals
    JAX's JVP of the plain expression, pixel by pixel, for several tangents at once (float64,
    a perturbed sphere at 48 x 40 px; culled: one face per outline edge; not: two)."""
    import fitting.silhouettes._raster_pairs as raster

    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.5)
    rng = np.random.default_rng(1)
    v = jnp.asarray(mesh.vertices * (1 + 0.08 * rng.standard_normal((len(mesh.vertices), 1))))
    f = jnp.asarray(mesh.faces)
    cam = camera_from_description(2.0, 15.0, 25.0, 0.6, 48, 40)
    tangents = jnp.asarray(rng.standard_normal((6,) + v.shape))

    def jvps():
        jax.clear_caches()  # the rasteriser's compiled program holds the pair function it was traced with
        sil = lambda x: soft_silhouette(x, f, cam, sigma=0.8, cull_backfaces=cull, autodiff="forward")  # noqa: E731
        return np.asarray(jax.vmap(lambda t: jax.jvp(sil, (v,), (t,))[1])(tangents))

    rule = jvps()
    monkeypatch.setattr(raster, "_contour_pairs_forward", raster._contour_pairs_plain)
    plain = jvps()
    assert plain.dtype == np.float64 and np.abs(plain).max() > 1 and np.count_nonzero(plain) > 100
    np.testing.assert_allclose(rule, plain, rtol=0, atol=1e-12 * np.abs(plain).max())


def test_jit_loss_rebins_moving_vertices():
    v, f, cam = _small_case()
    target = np.asarray(hard_silhouette(v, f, cam))
    loss = jax.jit(lambda x: soft_iou_loss(soft_silhouette(x, f, cam, sigma=0.8, max_faces_per_tile=64), target))
    for shift in (0.0, 0.15, -0.3):  # faces move across tiles; same compiled function
        x = v + jnp.asarray([shift, 0.5 * shift, 0.0])
        ref = soft_iou_loss(_soft_silhouette_dense(x, f, cam, sigma=0.8), target)
        assert float(loss(x)) == pytest.approx(float(ref), abs=1e-9)
    assert float(loss(v)) < float(loss(v + jnp.asarray([0.1, 0.0, 0.0])))


@pytest.mark.parametrize("aggregate", AGGREGATE_CASES)
def test_gradient_matches_finite_differences(aggregate):
    v, f, cam = _small_case()
    target = np.asarray(hard_silhouette(v * 0.8, f, cam))

    def loss(scale):
        return soft_iou_loss(soft_silhouette(v * scale, f, cam, sigma=2.0, aggregate=aggregate), target)

    s0, h = 1.1, 1e-6
    g = float(jax.jit(jax.grad(loss))(s0))
    loss = jax.jit(loss)
    fd = (float(loss(s0 + h)) - float(loss(s0 - h))) / (2 * h)
    assert abs(g) > 1e-2
    assert abs(g - fd) <= 1e-4 * abs(fd)


@pytest.mark.parametrize("aggregate", AGGREGATE_CASES)
def test_gradient_is_finite_in_edge_cases(aggregate):
    cam = camera_from_description(2.0, 0.0, 0.0, 0.6, 32, 32)
    f_px = 16.0 / np.tan(0.3)  # focal length in pixels
    # Vertex 0 projects exactly onto a pixel centre (16.5, 16.5); edge 0-1 runs through pixel centres.
    c = lambda x, y: [(x - 16.0) * 2.0 / f_px, -(y - 16.0) * 2.0 / f_px, 0.0]
    verts = [c(16.5, 16.5), c(24.5, 16.5), c(16.5, 24.5),
             [40.0, 40.0, 0.0], [41.0, 40.0, 0.0], [40.0, 41.0, 0.0],  # far outside the image
             c(5.5, 5.5), c(5.5, 5.5), c(5.5, 5.5),  # zero-area (a point)
             c(8.0, 20.0), c(10.0, 22.0), c(12.0, 24.0),  # zero-area (a segment)
             [0.0, 0.0, 1.9], [0.1, 0.0, 1.9], [0.0, 0.1, 2.5]]  # in front of / behind the eye
    v = jnp.asarray(verts)
    f = jnp.arange(15).reshape(5, 3)
    target = np.zeros((32, 32), bool)
    target[10:20, 10:20] = True
    value_and_grad = jax.jit(jax.value_and_grad(
        lambda x, sigma: soft_iou_loss(soft_silhouette(x, f, cam, sigma=sigma, aggregate=aggregate), target)))
    for sigma in (1e-4, 0.5, 50.0):
        loss, g = value_and_grad(v, sigma)
        assert np.isfinite(float(loss))
        assert np.all(np.isfinite(np.asarray(g)))
        if sigma == 0.5:
            assert np.abs(np.asarray(g[:3])).sum() > 0
        sil = soft_silhouette(v, f, cam, sigma=0.5, aggregate=aggregate)
    assert float(sil[16, 16]) == pytest.approx(0.5)  # on the vertex


@pytest.mark.parametrize(
    "kwargs",
    [dict(faces=np.array([[0, 1, 99]])), dict(faces=np.array([[0.0, 1.0, 2.0]])), dict(vertices=np.zeros((3, 2))),
     dict(sigma=0.0), dict(max_faces_per_tile=0), dict(faces=np.zeros((0, 3), int)), dict(camera="front"),
     dict(aggregate="max"), dict(adjacency=np.zeros((2, 3), int))],
)
def test_bad_inputs(kwargs, without_typecheck):
    base = dict(vertices=np.eye(3), faces=np.array([[0, 1, 2]]),
                camera=camera_from_description(2.0, 0.0, 0.0, 0.6, 16, 16))
    args = {**base, **kwargs}
    with pytest.raises(WitherInputError):
        soft_silhouette(args.pop("vertices"), args.pop("faces"), args.pop("camera"), **args)


def test_pair_binning_matches_the_tile_by_face_rule():
    """`_bin_pairs` against the rule written out in NumPy: a face reaches a tile when its grown
    bounding box holds one of the tile's pixel centres along each axis; the pairs are listed
    tile by tile, faces ascending within a tile, then padded with (last tile, dummy face)."""
    from fitting.silhouettes._raster import _bin_pairs

    rng = np.random.default_rng(3)
    n_faces, tile, nty, ntx, radius = 60, 8, 5, 7, 1.3
    tri = rng.uniform(-10.0, 66.0, (n_faces, 6))
    tri[:5] = rng.uniform(20.0, 22.0, (5, 6))  # tiny faces inside one tile
    tri[5] = [-1e6, -1e6, 1e6, -1e6, 0.0, 1e6]  # a face over the whole image
    tri[6] = [100.0, 100.0, 101.0, 100.0, 100.0, 101.0]  # off screen
    tri[7, 0] = np.nan  # a NaN vertex reaches nothing
    tri[8] = [7.5 - radius, 8.5, 7.5 - radius, 9.0, 7.0 - radius, 9.0]  # x reaches the first tile's last centre exactly
    valid = rng.uniform(size=n_faces) > 0.2
    valid[:9] = True
    xs, ys = tri[:, 0::2], tri[:, 1::2]
    with np.errstate(invalid="ignore"):
        lox, hix = xs.min(1) - radius, xs.max(1) + radius
        loy, hiy = ys.min(1) - radius, ys.max(1) + radius
        expect = []
        for ty in range(nty):
            for tx in range(ntx):
                cx, cy = tx * tile + 0.5, ty * tile + 0.5
                reach = (hix >= cx) & (lox <= cx + tile - 1) & (hiy >= cy) & (loy <= cy + tile - 1) & valid
                expect += [(ty * ntx + tx, f) for f in np.flatnonzero(reach)]
    assert (0, 8) in expect and all(f != 7 and f != 6 for _, f in expect)
    capacity = len(expect) + 17
    tile_id, face_id, total = (np.asarray(a) for a in
                               _bin_pairs(jnp.asarray(tri), jnp.asarray(valid), radius, nty, ntx, tile, capacity))
    assert int(total) == len(expect)
    assert list(zip(tile_id[: len(expect)].tolist(), face_id[: len(expect)].tolist())) == expect
    assert (tile_id[len(expect):] == nty * ntx - 1).all() and (face_id[len(expect):] == n_faces).all()
    # Too small a list: the total still counts every pair (the caller's overflow test), the list only some.
    tile_id, face_id, total = _bin_pairs(jnp.asarray(tri), jnp.asarray(valid), radius, nty, ntx, tile, 10)
    assert int(total) == len(expect) and int(np.sum(np.asarray(face_id) < n_faces)) <= 10
