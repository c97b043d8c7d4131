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


def test_no_opengl_platform_names_what_to_install():
    with pytest.raises(WitherInputError, match="libegl1.*libosmesa6"):
        choose_platform("", loadable=lambda p: False)
    assert choose_platform("", loadable=lambda p: p == "osmesa") == "osmesa"
    assert choose_platform("osmesa", loadable=lambda p: True) == "osmesa"
    with pytest.raises(WitherInputError, match="image size"):
        Renderer(8)
