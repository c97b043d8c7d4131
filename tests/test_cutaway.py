"""The cut-away's slicing (marching tets), its water interpolation and its scale caption (no rendering)."""

import itertools

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from data_synthetic.sphere_meshes import orient_positive, sphere_mesh
from wither_jax.skin._cutaway import Cutaway, annotate, scale_caption, water_colours
from wither_jax.skin._skin_water import tet_to_node_matrix

_EDGES = list(itertools.combinations(range(4), 2))


def _box(shape=(4, 3, 2), size=(0.04, 0.03, 0.02)):
    """A box of shape[0] x shape[1] x shape[2] cubes, each split into 6 tets (Kuhn), positively oriented."""
    axes = [np.linspace(0, s, k + 1) for s, k in zip(size, shape)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    ids = np.arange(len(nodes)).reshape([k + 1 for k in shape])
    tets = []
    for i, j, k in itertools.product(*(range(n) for n in shape)):
        for perm in itertools.permutations(range(3)):
            c, path = np.array([i, j, k]), [ids[i, j, k]]
            for ax in perm:
                c[ax] += 1
                path.append(ids[tuple(c)])
            tets.append(path)
    tets = np.array(tets)
    return nodes, orient_positive(nodes, tets)


def _area(cut, x, tris):
    p = cut.vertices(x)[tris]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def _enclosed_volume(cut, x):
    """Volume inside section + clipped surface (divergence theorem; needs both consistently outward)."""
    p = cut.vertices(x)[np.concatenate([cut.section, cut.surface])]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def _check_on_plane_and_oriented(cut, x, point, n):
    n = np.asarray(n, float) / np.linalg.norm(n)
    v = cut.vertices(x)
    assert np.abs((v[np.unique(cut.section)] - point) @ n).max() < 1e-12  # every section vertex on the plane
    assert ((v[np.unique(cut.surface)] - point) @ n).max() < 1e-12  # the surface is on the kept side
    p = v[cut.section]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.all(fn @ n > 0)  # wound towards the removed side (the camera)
    scale = np.ptp(x, axis=0).max()
    tris = cut.section
    assert np.all((tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 2] != tris[:, 0]))
    assert _area(cut, x, tris).min() > 1e-12 * scale**2  # no degenerate triangle (above rounding)


@pytest.mark.parametrize("seed", range(20))
def test_single_tet_section_is_the_exact_polygon(seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(4, 3))
    tets = orient_positive(x, np.array([[0, 1, 2, 3]]))
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    d = np.sort(x @ n)
    point = n * rng.uniform(d[0] + 0.05 * (d[3] - d[0]), d[3] - 0.05 * (d[3] - d[0]))  # the plane crosses the tet
    cut = Cutaway.build(x, tets, point, n)
    _check_on_plane_and_oriented(cut, x, point, n)
    assert len(cut.section) in (1, 2)  # a triangle or a quad
    # The section polygon, brute force: the plane's crossings of the 6 edges, their convex hull in the plane.
    s = (x - point) @ n
    hits = np.array([x[a] + s[a] / (s[a] - s[b]) * (x[b] - x[a]) for a, b in _EDGES if (s[a] > 0) != (s[b] > 0)])
    assert len(hits) == 2 + len(cut.section)
    u = np.linalg.svd(np.eye(3) - np.outer(n, n))[0][:, :2]  # a basis of the plane
    assert _area(cut, x, cut.section).sum() == pytest.approx(ConvexHull((hits - point) @ u).volume, rel=1e-12)
    # The kept piece is closed: its volume is the tet's volume below the plane.
    below = ConvexHull(np.concatenate([x[s <= 0], hits])).volume
    assert _enclosed_volume(cut, x) == pytest.approx(below, rel=1e-10)


@pytest.mark.parametrize("plane", ["oblique", "through_nodes"])
def test_box_section_area_and_kept_volume_are_exact(plane):
    size = (0.04, 0.03, 0.02)
    x, tets = _box(size=size)
    a, b, c = size
    if plane == "oblique":  # x + 0.3 y = k, crossing both y faces: a slanted rectangle
        n, point = np.array([1.0, 0.3, 0.0]), np.array([0.021, 0.0, 0.0])
        area, volume = c * b * np.sqrt(1.09), (0.021 - 0.3 * b / 2) * b * c
    else:  # x = 0.02, through a layer of nodes: every tie goes to the kept side, nothing is counted twice
        n, point = np.array([1.0, 0.0, 0.0]), np.array([0.02, 0.0, 0.0])
        area, volume = b * c, 0.02 * b * c
    cut = Cutaway.build(x, tets, point, n)
    _check_on_plane_and_oriented(cut, x, point, n)
    assert _area(cut, x, cut.section).sum() == pytest.approx(area, rel=1e-12)
    assert _enclosed_volume(cut, x) == pytest.approx(volume, rel=1e-12)
    if plane == "oblique":
        # Section and clipped surface meet edge to edge: a closed, consistently wound surface.
        tris = np.concatenate([cut.section, cut.surface])
        directed = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
        _, counts = np.unique(directed, axis=0, return_counts=True)
        assert counts.max() == 1  # no directed edge twice
        undirected = np.sort(directed, axis=1)
        _, counts = np.unique(undirected, axis=0, return_counts=True)
        assert np.all(counts == 2)  # each edge in exactly two triangles


def _icosphere_section_area(radius, subdivisions, n):
    """Area of the icosphere polyhedron's section through its centre (the surface the sphere mesh was built from)."""
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    v, d = ico.vertices, ico.vertices @ n
    area = 0.0
    for f in ico.faces:
        hits = [v[a] + d[a] / (d[a] - d[b]) * (v[b] - v[a]) for a, b in zip(f, np.roll(f, -1)) if (d[a] > 0) != (d[b] > 0)]
        if len(hits) == 2:  # a chord of the convex section: the triangle it makes with the centre
            area += 0.5 * np.linalg.norm(np.cross(hits[0], hits[1]))
    return area


def test_sphere_section_area_is_pi_r_squared():
    radius = 0.035
    x, tets = sphere_mesh(radius=radius, subdivisions=2)  # committed (fTetWild from an icosphere, ~1.6k tets)
    centre = np.zeros(3)
    for n in np.eye(3):
        cut = Cutaway.build(x, tets, centre, n)
        _check_on_plane_and_oriented(cut, x, centre, n)
        area = _area(cut, x, cut.section).sum()
        # The icosphere polyhedron's own section (measured: 0.97996 pi R^2, its facets lie inside the
        # sphere); the tet mesh's section matches it to 1.5e-4 (fTetWild moves its surface within an envelope).
        assert area == pytest.approx(_icosphere_section_area(radius, 2, n), rel=1e-3)
        assert 0.975 * np.pi * radius**2 < area < np.pi * radius**2


def test_water_is_interpolated_along_the_cut_edges():
    x, tets = _box()
    rng = np.random.default_rng(0)
    frac = rng.uniform(0.5, 1.0, len(tets))
    point, n = np.array([0.0213, 0.011, 0.0]), np.array([1.0, 0.4, 0.7]) / np.linalg.norm([1.0, 0.4, 0.7])
    cut = Cutaway.build(x, tets, point, n)
    # Node values, by a loop: the rest-volume-weighted mean of the tets at each node.
    p = x[tets]
    vol = np.abs(np.einsum("ij,ij->i", p[:, 1] - p[:, 0], np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]))) / 6
    nv = np.array([np.average(frac[np.any(tets == i, 1)], weights=vol[np.any(tets == i, 1)]) for i in range(len(x))])
    np.testing.assert_allclose(tet_to_node_matrix(x, tets) @ frac, nv, rtol=1e-12)
    w = cut.vertex_water(frac)
    s = (x - point) @ n
    for (a, b), value in zip(cut.edges[np.unique(cut.section)], w[np.unique(cut.section)]):
        if a == b:
            assert value == pytest.approx(nv[a], rel=1e-12)
            continue
        t = s[a] / (s[a] - s[b])  # where the plane crosses edge a-b
        assert value == pytest.approx((1 - t) * nv[a] + t * nv[b], rel=1e-12)
    # A field linear in space stays linear: the section's values are the field at the section's points.
    lin = lambda q: 0.6 + 3.0 * q[..., 0] - 2.0 * q[..., 2]  # noqa: E731
    node_lin = lin(x)
    a, b = cut.edges.T
    at = (1 - cut.t) * node_lin[a] + cut.t * node_lin[b]
    np.testing.assert_allclose(at, lin(cut.vertices(x)), rtol=1e-12)


def test_deformed_section_follows_the_nodes():
    x, tets = _box()
    n, point = np.array([1.0, 0.3, 0.0]), np.array([0.021, 0.0, 0.0])
    cut = Cutaway.build(x, tets, point, n)
    centre = x.mean(0)
    y = centre + 0.8 * (x - centre)  # uniform shrink: the section shrinks with it, area x 0.64
    assert _area(cut, y, cut.section).sum() == pytest.approx(0.64 * _area(cut, x, cut.section).sum(), rel=1e-12)


def test_default_scale_is_the_thesis_one_and_other_ranges_are_said():
    c = water_colours(np.array(0.95))  # 95 % on the default scale: blue, not red
    assert c[2] > c[0] + 0.5
    assert "thesis scale" in scale_caption()
    assert scale_caption(0.8, 1.0) == "water, % of initial (range 80-100 %, not the thesis's 0-100 %)"
    img = np.zeros((96, 96, 3), np.uint8)
    out = annotate(img, 0.8, 1.0)
    assert out.shape[0] > 96 and out.shape[1] > 96  # colour bar at the side, caption below
    strip = out[96:]
    assert (strip < 128).any()  # the caption's text is drawn
