"""The renderer is exposed photometrically: lit pixels have the albedo's colour, not a darker one.

`wither_jax.skin._renderer` sets the key/fill/rim intensities so that a matte
surface facing the camera receives the irradiance that pyrender's shader turns
back into its albedo (the derivation is beside ``DIFFUSE_GAIN``), and hands
pyrender the skin's glTF metallic-roughness texture as a "GB" texture (an "RGB"
one made pyrender read the roughness as metalness: dark, mirror-like skins).

Colour difference: CIE 1976 ΔE*ab (D65), as in ``test_withered_colour.py``.
Before these changes (intensity 3 key, "RGB" roughness texture), the tests
here measured: grey quads at ΔE 12-49 (grey 0.5: 25.6 at roughness 0.85,
33.7 at roughness 1); the withered skins' central discs at ΔE 47.4 (apple),
16.1 (grape), 39.8 (orange), 11.2 (plum).
"""

from types import SimpleNamespace

import numpy as np
import pytest

from wither_jax import load_default_apple
from wither_jax._fruits import builtin_fruits
from wither_jax.skin import Renderer, Skin, frame_camera, fruit_textures, load_surface_obj, skin_mesh, srgb_to_cielab
from wither_jax.skin._renderer import RenderCamera, look_at_z_up
from wither_jax.skin._run import embedded_apple_surface

SIZE = 256  # image side; render_run bakes textures at the image side (256..1024)
QUAD_TOLERANCE = 3.5  # sRGB greys 0.35-0.8
MID_TOLERANCE = 2.0  # greys 0.5-0.8, where pyrender's sheen hardly shows
SKIN_TOLERANCE = 10.0  # issue 13
DISC = 0.5  # the averaged disc's radius, as a fraction of the silhouette's equivalent radius


def _delta_e(lab, ref):
    import colour

    return float(colour.delta_E(np.asarray(lab, float), np.asarray(ref, float), method="CIE 1976"))


def _quad(grey: float, roughness: float):
    """A 2 x 2 m square in z = 0 facing +z, textured like a `SkinFrame` (flat normal map, metallic 0)."""
    n = 8
    mr = np.zeros((n, n, 3), np.uint8)
    mr[..., 1] = round(255 * roughness)  # glTF: G roughness, B metallic
    return SimpleNamespace(
        base_color=np.full((n, n, 3), round(255 * grey), np.uint8),
        normal_map=np.broadcast_to(np.array([128, 128, 255], np.uint8), (n, n, 3)).copy(),
        metallic_roughness=mr,
        vertices=np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32),
        normals=np.tile(np.float32([0, 0, 1]), (4, 1)),
        uv=np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32),
        faces=np.array([[0, 1, 2], [0, 2, 3]]),
    )


@pytest.mark.parametrize("ambient", [0.12, 0.3])
def test_a_matte_grey_facing_the_camera_renders_at_its_albedo(ambient):
    """Matte greys (roughness 1 and the dried skin's 0.85, metallic 0) facing the camera, centre pixels.

    Tolerances ΔE 3.5 for sRGB greys 0.35-0.8 and 2.0 for 0.5-0.8: measured
    at most 2.9 and 1.6 (grey 0.5: 0.8 at roughness 1, 1.6 at 0.85). What is
    left is pyrender's own shading, not the exposure: its 4 % Fresnel sheen
    adds a constant ~0.01-0.02 to the linear value, which matters most for
    dark greys (sRGB 0.2 comes out at ~0.25, ΔE ~5-6, hence 0.35 as the
    darkest grey here), and it writes pow(x, 1/2.2) where the texture was
    decoded with the sRGB curve. The ambient share must not move the
    exposure: the lights make up the rest.
    """
    camera = RenderCamera(look_at_z_up([0.0, 0.0, 5.0], [0.0, 0.0, 0.0], up=(0.0, 1.0, 0.0)), np.radians(15.0), 1.0, 10.0, np.zeros(3))
    worst, worst_mid = 0.0, 0.0
    with Renderer(64, ambient=ambient) as renderer:
        for roughness in (1.0, 0.85):
            for grey in (0.35, 0.5, 0.65, 0.8):
                rgb, depth = renderer.render([skin_mesh(_quad(grey, roughness))], camera)
                centre = rgb[24:40, 24:40].reshape(-1, 3)
                assert np.all(depth[24:40, 24:40] > 0)
                albedo = srgb_to_cielab(np.full((1, 3), round(255 * grey), np.uint8))[0]
                e = _delta_e(srgb_to_cielab(centre).mean(0), albedo)
                print(f"ambient {ambient} roughness {roughness} grey {grey}: pixel {centre.mean() / 255:.3f}, dE76 {e:.2f}")
                worst = max(worst, e)
                worst_mid = max(worst_mid, e) if grey >= 0.5 else worst_mid
    assert worst <= QUAD_TOLERANCE, worst
    assert worst_mid <= MID_TOLERANCE, worst_mid


@pytest.fixture(scope="module")
def apple_model():
    model, _ = load_default_apple()
    return model, load_surface_obj(embedded_apple_surface())


@pytest.fixture(scope="module")
def renderer():
    with Renderer(SIZE) as r:
        yield r


def _central_disc(depth: np.ndarray) -> np.ndarray:
    mask = depth > 0
    yy, xx = np.nonzero(mask)
    radius = np.sqrt(mask.sum() / np.pi)
    y, x = np.mgrid[: mask.shape[0], : mask.shape[1]]
    return mask & ((y - yy.mean()) ** 2 + (x - xx.mean()) ** 2 <= (DISC * radius) ** 2)


@pytest.mark.parametrize("name", ["apple", "grape", "orange", "plum"])
def test_rendered_withered_skin_has_the_cited_colour(apple_model, renderer, name):
    """A fully withered skin, rendered as `render_run` does, shows the cited withered L*a*b*.

    Pixels averaged: those of the fruit's silhouette (depth > 0) within half
    its equivalent radius (sqrt(area / pi)) of its centroid, the mean of their
    CIELAB values. On a sphere that disc is where the skin's normal is within
    30° of the view direction: the lit, camera-facing skin a colorimeter is held
    against, without the limb (grazing light and view) and the rim light's
    edge, which no measurement of the skin's colour sees. Same embedded-apple
    surface for every fruit as in ``test_withered_colour.py`` (all fruits' UVs
    cover their textures alike), default `render_run` camera (azimuth -60°,
    elevation 20°) and lights, textures baked at the image side.

    Measured ΔE*ab (256 px): apple 7.6, grape 4.4, orange 6.9, plum 4.9; of it
    the unlit albedo in the same disc is ~1 from the cited value, the rest
    is shading: the disc's normals tilt from the light (-2 to -3 L*) and the
    sheen lifts dark skins and desaturates bright ones (b* -4 on the apple).
    """
    fruit = builtin_fruits()[name]
    textures = fruit_textures(name)
    model, surface = apple_model
    skin = Skin.build(model.rest_nodes, model.tets, surface, textures, texture_size=SIZE)
    phi_ref = np.ones(model.n_tets)
    frame = skin.frame(model.rest_nodes, 0.0 * phi_ref, phi_ref)  # all water lost
    assert frame.dryness.min() > 0.9999
    camera = frame_camera(skin.rest_vertices)
    mesh = skin_mesh(frame)
    rgb, depth = renderer.render([mesh], camera)
    disc = _central_disc(depth)
    assert disc.sum() > 0.2 * (depth > 0).sum()
    lab = srgb_to_cielab(rgb[disc]).mean(0)
    unlit = srgb_to_cielab(renderer.render([mesh], camera, flat=True)[0][disc]).mean(0)
    e = _delta_e(lab, fruit.colour_withered_lab)
    print(f"{name}: lit disc L*a*b* {np.round(lab, 1)} vs cited {fruit.colour_withered_lab}: dE76 {e:.1f} "
          f"(unlit albedo there {np.round(unlit, 1)}, dE76 {_delta_e(unlit, fruit.colour_withered_lab):.1f})")
    assert e <= SKIN_TOLERANCE, (name, lab, fruit.colour_withered_lab)
