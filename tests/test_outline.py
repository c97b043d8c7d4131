"""The contour silhouette on roughened skins, against the exact projected area (issue 29).

The exact silhouette is the union of the projected skin triangles, computed by shapely (not
by anything here); its area is what a coverage image integrates to. The soft contour
silhouette, read as a coverage (sum S over the pixels), is compared with it at every frame of
a thesis-contracted pear (the contraction that overshoots and folds the skin at the tet
scale) and on a sphere roughened by radial noise. Before the outline test (only contour
edges on the boundary of the projected union count), folds seen edge-on inside the
silhouette were taken as outline and dimmed it: -0.66 % / -0.69 % of the pear's area at
t = 600 (both views), -3.4 % ... -19 % on the noisy spheres.

The hard (point-sampled) mode is compared pixel for pixel with pyrender's depth masks of the
same pear frames, sampled where pyrender samples: (0.375, 0.875) px from each pixel's
top-left corner, i.e. our camera's principal point shifted by (+0.125, -0.375) px.
"""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest
import shapely  # a test dependency (pyproject's `test` extra): without it this fails, it does not skip
import trimesh

import wither_jax as wj
from data_synthetic import make_silhouette_targets as mst
from fitting.silhouettes import camera_from_description, edge_adjacency, hard_silhouette, project, soft_silhouette

SIZE = 160
FRAMES = (0, 150, 300, 450, 600)
SIGMA = 1.0


def _union(pix, faces):
    """The projected union as a shapely geometry, its float-rounding pinholes (rings of no
    area where triangles meet) dropped."""
    u = shapely.union_all(shapely.polygons(np.asarray(pix)[np.asarray(faces)]))
    parts = getattr(u, "geoms", [u])
    return shapely.MultiPolygon([shapely.Polygon(g.exterior, [r for r in g.interiors if shapely.Polygon(r).area > 1e-6])
                                 for g in parts])


@pytest.fixture(scope="module")
def thesis_pear():
    """The truth pear (its committed 6 mm mesh), ``constant`` mode, thesis contraction, k = 1e-3/s,
    dt = 1 s, no diffusion: 600 steps to V/V0 0.857, the skin folded at the tet scale."""
    model = mst.truth_model()
    p = wj.make_params(model, mst.PEAR, mode="constant", contraction="thesis", rate=1e-3, diffusivity=0.0, dt=1.0,
                       dtype=jnp.float64)
    _, curve = wj.rollout(model, p, wj.init_state(model, p), FRAMES[-1], 1, save_fields=True)
    assert int(np.max(curve.observables.inverted_tets)) == 0
    return np.asarray(model.boundary_faces), [np.asarray(curve.positions[k]) for k in FRAMES], mst.cameras(SIZE, 2)


def _areas(vertices, faces, cam):
    """(exact projected area, sum of the soft contour silhouette, the soft image, the union)."""
    pix = project(cam, jnp.asarray(vertices))[0]
    u = _union(pix, faces)
    soft = np.asarray(soft_silhouette(vertices, faces, cam, sigma=SIGMA))
    return u.area, soft.sum(), soft, u


def _oracle(u, shape):
    """The contour formula evaluated with the exact distance to the union's boundary."""
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]] + 0.5
    d = shapely.distance(u.boundary, shapely.points(xx.ravel(), yy.ravel())).reshape(shape)
    inside = shapely.contains_xy(u, xx.ravel(), yy.ravel()).reshape(shape)
    s = np.where(inside, 1.0, -1.0) * np.minimum(d * d, 20 * SIGMA) / SIGMA
    return np.where(d * d > 20 * SIGMA, inside.astype(float), 1 / (1 + np.exp(-s)))


def test_thesis_pear_area_at_every_frame(thesis_pear):
    """Sum S within 0.1 % of the exact area at every frame, both views (measured +0.066 ...
    +0.083 %, a bias that does not grow with the folding: +0.066 -> +0.074 % side view,
    +0.077 -> +0.083 % top view, t = 0 -> 600), and S equal to the same formula evaluated with
    the exact distance to the union's boundary, to 0.05 per pixel (measured <= 0.013: an
    outline edge partly hidden keeps its seen part to within half a probe cell)."""
    faces, frames, cams = thesis_pear
    for k, pos in zip(FRAMES, frames):
        for cam in cams:
            exact, total, soft, u = _areas(pos, faces, cam)
            assert abs(total / exact - 1) < 1e-3, (k, cam.name, total / exact - 1)
            gap = np.abs(soft - _oracle(u, soft.shape)).max()
            assert gap < 0.05, (k, cam.name, gap)


def test_noisy_sphere_area():
    """A sphere (icosphere, 5120 faces) roughened by radial noise of 0 ... 4 % of its radius,
    two views at 160^2: sum S within 0.1 % of the exact area (measured +0.005 ... +0.030 %;
    before the outline test -3.4 % at 1 %, -19 % at 4 %)."""
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.5)
    noise = np.random.default_rng(3).standard_normal(len(mesh.vertices))
    cams = [camera_from_description(2.0, 20.0, 30.0, 0.6, SIZE, SIZE, name="a"),
            camera_from_description(2.0, -40.0, 200.0, 0.6, SIZE, SIZE, name="b")]
    for amp in (0.0, 0.01, 0.02, 0.04):
        v = mesh.vertices * (1 + amp * noise)[:, None]
        for cam in cams:
            exact, total, _, _ = _areas(v, mesh.faces, cam)
            assert abs(total / exact - 1) < 1e-3, (amp, cam.name, total / exact - 1)


def test_hard_mode_is_pyrenders_depth_mask(thesis_pear):
    """pyrender's depth mask (``depth > 0``) of each pear frame against the hard mode sampled
    at pyrender's sample position, pixel for pixel: every pixel that differs has its sample
    point within 0.01 px of the exact outline (a tie that the GPU's fixed-point rasteriser
    and our float64 edge functions may break differently). Measured: 0 differing pixels in the
    side view and 1 in the top view at each of the five frames, each <= 0.0014 px from the
    outline; sampled at the pixel centres instead, 49 ... 61 pixels differ, up to 0.39 px off."""
    from data_synthetic.pyrender_masks import render_color

    faces, frames, cams = thesis_pear
    for k, pos in zip(FRAMES, frames):
        for cam in cams:
            _, depth = render_color([(trimesh.Trimesh(pos, faces, process=False), np.eye(4))], cam)
            ref = depth > 0
            ours = np.asarray(hard_silhouette(pos, faces, dataclasses.replace(cam, principal_offset=(0.125, -0.375))))
            rows, cols = np.nonzero(ref != ours)
            if len(rows):
                u = _union(project(cam, jnp.asarray(pos))[0], faces)
                d = shapely.distance(u.boundary, shapely.points(cols + 0.375, rows + 0.875))
                assert d.max() < 0.01, (k, cam.name, len(rows), d.max())
            assert ref.sum() > 4000


@pytest.mark.xla_optimise(False)  # compile-bound: three one-off programs
def test_gradient_on_the_folded_pear_matches_finite_differences(thesis_pear):
    """float64: d/ds of a weighted sum of S at the last pear frame scaled by s about its centre,
    reverse mode and forward mode against central differences (h = 1e-7). The outline spans
    are piecewise constant in the positions, so S is differentiable between their changes
    (measured: 5e-10 and 2e-10 relative to the differences, forward = reverse to 1e-15)."""
    import jax

    faces, frames, cams = thesis_pear
    pos = jnp.asarray(frames[-1])
    centre = pos.mean(axis=0)
    weights = jnp.asarray(np.random.default_rng(0).random((SIZE, SIZE)))
    adjacency = edge_adjacency(faces)

    def loss(s, cam, autodiff):
        img = soft_silhouette(centre + s * (pos - centre), faces, cam, sigma=SIGMA, autodiff=autodiff,
                              adjacency=adjacency)
        return jnp.sum(weights * img)

    # The camera an argument under one name (its name is static): both views run one compiled
    # program of each of the three, not one per view.
    rev_of = jax.jit(jax.grad(lambda s, cam: loss(s, cam, "reverse")))
    fwd_of = jax.jit(lambda s, cam: jax.jvp(lambda z: loss(z, cam, "forward"), (s,), (1.0,))[1])
    f = jax.jit(lambda s, cam: loss(s, cam, "reverse"))
    for cam in cams:
        view = dataclasses.replace(cam, name="view")
        rev = float(rev_of(1.0, view))
        fwd = float(fwd_of(1.0, view))
        h = 1e-7
        fd = (float(f(1.0 + h, view)) - float(f(1.0 - h, view))) / (2 * h)
        assert abs(fd) > 100, fd
        assert abs(rev - fd) <= 1e-7 * abs(fd), (cam.name, rev, fd)
        assert abs(fwd - rev) <= 1e-9 * abs(rev), (cam.name, fwd, rev)


@pytest.mark.xla_optimise(False)  # compile-bound: three one-off programs
def test_outline_paths_agree(monkeypatch):
    """The outline's three ways give one image: its contour edges compacted (the usual way),
    every edge probed (more contour edges than the compact pass holds), and every face against
    every probe (the pair list's overflow), on the 1 %-noise sphere (folds) at 96^2."""
    import jax

    import fitting.silhouettes._raster as raster
    import fitting.silhouettes._raster_outline as outline

    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.5)
    v = mesh.vertices * (1 + 0.01 * np.random.default_rng(3).standard_normal(len(mesh.vertices)))[:, None]
    cam = camera_from_description(2.0, 20.0, 30.0, 0.6, 96, 96)
    faces = jnp.asarray(mesh.faces)
    _, orient, valid = raster._face_data(*project(cam, jnp.asarray(v)), faces, cam.znear, cam.zfar, False)
    n_contour = int(raster._contour_edges(faces, jnp.asarray(edge_adjacency(mesh.faces)), orient, valid).sum())
    assert n_contour <= outline._contour_capacity(3 * len(mesh.faces)), n_contour  # the usual way is the compact one

    def image(**kw):
        jax.clear_caches()  # the compiled program holds the capacity it was traced with
        return np.asarray(soft_silhouette(v, mesh.faces, cam, sigma=SIGMA, **kw))

    compact = image()
    overflow = image(max_pairs=64)
    monkeypatch.setattr(outline, "_contour_capacity", lambda n: n_contour // 2)
    every = image()
    monkeypatch.undo()
    jax.clear_caches()
    np.testing.assert_array_equal(every, compact)
    np.testing.assert_array_equal(overflow, compact)
