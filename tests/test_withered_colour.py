"""A fully withered skin has the colour measured on dried/stored fruit, not black.

The reference colours and their sources are the ``[<fruit>.colour]`` tables of
``wither_jax/data/fruits.toml`` (``measured = false`` marks an estimate; the
source says why). ``data_synthetic/make_fruits.py`` calibrates the textures to
them; here the *baked* skin (`Skin.frame` with all water lost) is measured.

Colour difference: CIE 1976 ΔE*ab (Euclidean in CIELAB, D65), tolerance 10 as
issue 13 asks; CIEDE2000 is printed beside it. The old (uncalibrated) textures
were 13-56 ΔE*ab away (docs/fruit_presets.md), so this fails on them.
"""


import numpy as np
import pytest

from wither_jax import load_default_apple
from wither_jax._fruits import builtin_fruits
from wither_jax.skin import Skin, SkinLook, fruit_textures, load_surface_obj, srgb_to_cielab
from wither_jax.skin._run import embedded_apple_surface

NAMES = ("apple", "grape", "orange", "plum")
TOLERANCE = 10.0


def _delta_e(lab, ref):
    import colour

    return float(colour.delta_E(lab, ref, method="CIE 1976")), float(colour.delta_E(lab, ref, method="CIE 2000"))


@pytest.fixture(scope="module")
def apple_model():
    model, _ = load_default_apple()
    return model, load_surface_obj(embedded_apple_surface())


def _skin(apple_model, name):
    # Every fruit's UVs cover its texture the same way (latitude-longitude), so the embedded
    # apple's skin carries any fruit's textures; the mean colour is what is tested.
    model, surface = apple_model
    return Skin.build(model.rest_nodes, model.tets, surface, fruit_textures(name), texture_size=128)


def _baked_lab(skin, model, water):
    phi_ref = np.ones(model.n_tets)
    frame = skin.frame(model.rest_nodes, phi_ref * water, phi_ref)
    return frame, srgb_to_cielab(frame.base_color.reshape(-1, 3)).mean(0)


def test_spots_are_off_by_default():
    assert SkinLook().spots is False


@pytest.mark.parametrize("name", NAMES)
def test_fully_withered_skin_has_the_reference_colour(apple_model, name):
    fruit = builtin_fruits()[name]
    skin = _skin(apple_model, name)
    model = apple_model[0]
    frame, lab = _baked_lab(skin, model, 0.0)  # all water lost
    assert frame.dryness.min() > 0.9999  # float32 weights
    e76, e00 = _delta_e(lab, fruit.colour_withered_lab)
    kind = "measured" if fruit.colour_withered_measured else "estimate"
    print(f"{name} withered: L*a*b* {np.round(lab, 2)} vs {fruit.colour_withered_lab} ({kind}): dE76 {e76:.2f}, dE00 {e00:.2f}")
    assert e76 <= TOLERANCE, (name, lab, fruit.colour_withered_lab)
    if fruit.colour_fresh_lab is not None:
        _, lab0 = _baked_lab(skin, model, 1.0)
        e76, e00 = _delta_e(lab0, fruit.colour_fresh_lab)
        print(f"{name} fresh: L*a*b* {np.round(lab0, 2)} vs {fruit.colour_fresh_lab}: dE76 {e76:.2f}, dE00 {e00:.2f}")
        assert e76 <= TOLERANCE, (name, lab0, fruit.colour_fresh_lab)


def test_lighting_offset_of_the_rendered_withered_skin(apple_model):
    """What pyrender's lights do to the albedo (printed; run with -s): the lit pixels' mean vs the texture's.

    Same lights and camera for every fruit, so the lit means keep the albedos' order in L*.
    """
    from wither_jax.skin import Renderer, frame_camera, skin_mesh

    model = apple_model[0]
    renderer = Renderer(160)
    try:
        albedo_l, lit_l = [], []
        for name in NAMES:
            skin = _skin(apple_model, name)
            frame, albedo = _baked_lab(skin, model, 0.0)
            rgb, depth = renderer.render([skin_mesh(frame)], frame_camera(skin.rest_vertices))
            lit = srgb_to_cielab(rgb[depth > 0]).mean(0)
            e76, e00 = _delta_e(lit, albedo)
            print(f"{name}: albedo L*a*b* {np.round(albedo, 1)}, lit pixels {np.round(lit, 1)}: dL* {lit[0] - albedo[0]:+.1f}, dE76 {e76:.1f}, dE00 {e00:.1f}")
            albedo_l.append(albedo[0])
            lit_l.append(lit[0])
    finally:
        renderer.close()
    assert np.array_equal(np.argsort(albedo_l), np.argsort(lit_l)), (albedo_l, lit_l)
