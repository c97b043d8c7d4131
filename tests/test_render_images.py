"""Image-level checks of the pyrender skin (headless EGL/llvmpipe)."""

import numpy as np
import pytest

from wither_jax import WitherInputError, load_default_apple, tet_volumes
from wither_jax.skin import Cutaway, Renderer, Skin, choose_platform, frame_camera, load_surface_obj, skin_mesh, srgb_to_cielab
from wither_jax.skin._run import embedded_apple_surface
from wither_jax.skin._textures import default_textures

SIZE = 384


@pytest.fixture(scope="module")
def scene():
    model, _ = load_default_apple()
    skin = Skin.build(model.rest_nodes, model.tets, load_surface_obj(embedded_apple_surface()), default_textures(), texture_size=256)
    renderer = Renderer(SIZE)
    yield model, skin, renderer
    renderer.close()


def _mask_area(depth):
    from skimage.measure import label, regionprops

    regions = regionprops(label(depth > 0))
    return max(r.area for r in regions)


def test_silhouette_area_shrinks_as_volume_two_thirds(scene):
    model, skin, renderer = scene
    cam = frame_camera(skin.rest_vertices)  # framed once, at rest
    centre = model.rest_nodes.mean(0)
    phi = np.ones(model.n_tets)
    v0 = float(np.sum(np.asarray(tet_volumes(model.rest_nodes, model.tets))))
    a0 = None
    for s in (1.0, 0.95, 0.85, 0.7):
        x = centre + s * (model.rest_nodes - centre)
        _, depth = renderer.render([skin_mesh(skin.frame(x, phi, phi))], cam)
        area = _mask_area(depth)
        a0 = a0 or area
        v = float(np.sum(np.asarray(tet_volumes(x, model.tets))))
        expected = (v / v0) ** (2 / 3)
        assert area / a0 == pytest.approx(expected, rel=0.03), (s, area / a0, expected)


def test_colour_moves_steadily_with_drying(scene):
    # The packaged apple's textures follow measured colours (fruits.toml [apple.colour]): a stored
    # 'Golden Delicious' darkens only ~4 L* but turns from yellow-green to yellow-orange.
    model, skin, renderer = scene
    cam = frame_camera(skin.rest_vertices)
    ref = np.ones(model.n_tets)
    means = []
    for loss in (0.0, 0.04, 0.08, 0.12, 0.16, 0.2):  # withered_at = 0.2: fully withered at the end
        rgb, depth = renderer.render([skin_mesh(skin.frame(model.rest_nodes, ref * (1 - loss), ref))], cam)
        means.append(srgb_to_cielab(rgb[depth > 0]).mean(0))
    means = np.asarray(means)
    assert np.all(np.diff(means[:, 0]) < 0), means  # L* falls at every step
    assert np.all(np.diff(means[:, 1]) > 0), means  # a* (towards red) rises at every step
    assert np.linalg.norm(means[-1] - means[0]) > 10.0  # a visible change (CIE76 ΔE)


def test_cutaway_shows_water_colours(scene):
    model, skin, renderer = scene
    cam = frame_camera(skin.rest_vertices)
    towards = cam.pose[:3, 2] * [1, 1, 0]
    cut = Cutaway.build(model.rest_nodes, model.tets, cam.target, towards)
    assert 0.3 < cut.kept.mean() < 0.7
    wet, _ = renderer.render([cut.mesh(model.rest_nodes, np.ones(model.n_tets))], cam)
    dry, depth = renderer.render([cut.mesh(model.rest_nodes, np.zeros(model.n_tets))], cam)
    m = depth > 0
    assert wet[m][:, 2].mean() > wet[m][:, 0].mean() + 40  # 100 %: blue
    assert dry[m][:, 0].mean() > dry[m][:, 2].mean() + 40  # 0 %: red


def _staircase_mesh(rest_nodes, tets, point, normal, fraction):
    """The cut-away as it was before issue 15: whole tets kept by their centroid, one flat colour per tet."""
    import colour
    import pyrender

    from wither_jax.skin import water_colours

    faces_of_tet = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
    kept = np.nonzero((rest_nodes[tets].mean(1) - point) @ normal <= 0)[0]
    faces, owner = tets[kept][:, faces_of_tet].reshape(-1, 3), np.repeat(kept, 4)
    _, inverse, counts = np.unique(np.sort(faces, axis=1), axis=0, return_inverse=True, return_counts=True)
    once = counts[inverse.ravel()] == 1
    faces, owner = faces[once], owner[once]
    x = rest_nodes[faces]
    fn = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    linear = np.asarray(colour.models.eotf_sRGB(water_colours(fraction[owner])))
    colours = np.concatenate([np.repeat(linear, 3, axis=0), np.ones((3 * len(faces), 1))], 1)
    material = pyrender.MetallicRoughnessMaterial(baseColorFactor=np.ones(4), metallicFactor=0.0, roughnessFactor=0.9)
    return pyrender.Mesh([pyrender.Primitive(positions=x.reshape(-1, 3).astype(np.float32), normals=np.repeat(fn, 3, 0).astype(np.float32),
                                             color_0=colours.astype(np.float32), material=material)])


def _section_row(rgb, depth):
    """The image's middle row, cut to the middle 60 % of the run of covered pixels around the centre (the section)."""
    row = SIZE // 2
    covered = depth[row] > 0
    lo = hi = SIZE // 2
    while lo > 0 and covered[lo - 1]:
        lo -= 1
    while hi < SIZE - 1 and covered[hi + 1]:
        hi += 1
    w = hi - lo
    cols = np.arange(lo + int(0.2 * w), hi - int(0.2 * w))
    return rgb[row, cols].astype(np.int64), depth[row, cols].astype(np.float64), cols


def test_cutaway_section_is_flat_with_smooth_water_colours(scene):
    # Issue 15: the tets are sliced, so the cut face is one plane with the water field interpolated across it.
    model, skin, renderer = scene
    cam = frame_camera(skin.rest_vertices)
    towards = cam.pose[:3, 2] * [1, 1, 0]
    towards /= np.linalg.norm(towards)
    x, tets = np.asarray(model.rest_nodes, np.float64), np.asarray(model.tets)
    c = x[tets].mean(1)
    r = np.linalg.norm(c - c.mean(0), axis=1)
    frac = 1.0 - 0.8 * (r / r.max()) ** 2  # a wet core, a dry rim: 100 % -> 20 %
    new = renderer.render([Cutaway.build(x, tets, cam.target, towards).mesh(x, frac)], cam)
    old = renderer.render([_staircase_mesh(x, tets, np.asarray(cam.target), towards, frac)], cam)
    (rgb_n, z_n, cols_n), (rgb_o, z_o, cols_o) = _section_row(*new), _section_row(*old)
    assert len(cols_n) > 0.3 * SIZE  # the section spans the fruit's middle
    step_n, step_o = np.abs(np.diff(rgb_n, axis=0)).max(1), np.abs(np.diff(rgb_o, axis=0)).max(1)
    distinct_n, distinct_o = len(np.unique(rgb_n, axis=0)), len(np.unique(rgb_o, axis=0))
    # Measured (384 px, llvmpipe, 175 px of row): sliced max step 2, 92 distinct colours; staircase 62 and 25.
    assert step_n.max() <= 8, step_n.max()
    assert step_o.max() > 3 * step_n.max()
    assert distinct_n > 2 * distinct_o, (distinct_n, distinct_o)
    # Flat: 1/depth is affine along an image row on a plane (perspective); the staircase's is not.
    def residual(z, cols):
        fit = np.polyfit(cols, 1.0 / z, 1)
        return np.abs(np.polyval(fit, cols) - 1.0 / z).max() / np.abs(1.0 / z).mean()
    assert residual(z_n, cols_n) < 1e-3  # measured 1.4e-7 (float32 depth); the staircase 2.1e-2
    assert residual(z_o, cols_o) > 10 * residual(z_n, cols_n)


def test_cutaway_default_scale_is_the_thesis_one(scene):
    # 95 % of the initial water is blue on the thesis's 0-100 % scale (a run's own range made it red).
    model, skin, renderer = scene
    cam = frame_camera(skin.rest_vertices)
    towards = cam.pose[:3, 2] * [1, 1, 0]
    cut = Cutaway.build(model.rest_nodes, model.tets, cam.target, towards)
    rgb, depth = renderer.render([cut.mesh(model.rest_nodes, np.full(model.n_tets, 0.95))], cam)
    px, _, _ = _section_row(rgb, depth)
    assert np.all(px[:, 2] > px[:, 0] + 60), px[:, :3].mean(0)


def test_no_opengl_platform_names_what_to_install():
    with pytest.raises(WitherInputError, match="libegl1.*libosmesa6"):
        choose_platform("", loadable=lambda p: False)
    assert choose_platform("", loadable=lambda p: p == "osmesa") == "osmesa"
    assert choose_platform("osmesa", loadable=lambda p: True) == "osmesa"
    with pytest.raises(WitherInputError, match="image size"):
        Renderer(8)
