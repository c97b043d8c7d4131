"""Contraction: rest is a fixed point; shape mode holds the water-implied volume
without inverting tets; thesis mode overshoots (why shape is the default)."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import wither_jax as wj
from wither_jax._contraction import contract


def _run(model, fruit, contraction, n_steps, **kw):
    p = wj.make_params(model, fruit, mode="constant", contraction=contraction, dtype=jnp.float64, **kw)
    _, curve = eqx.filter_jit(wj.rollout)(model, p, wj.init_state(model, p), n_steps, 50)
    o = curve.observables
    implied = model.rest_volume.sum() * (1 - float(p.shrinkage) * (1 - np.asarray(o.water_fraction)))
    return np.asarray(o.volume_m3) / implied - 1, np.asarray(o.inverted_tets), np.asarray(o.water_fraction)


def test_rest_state_is_a_fixed_point(sphere_1k, apple_fruit):
    for contraction in ("shape", "solve", "thesis"):
        p = wj.make_params(sphere_1k, apple_fruit, mode="constant", rate=0.0, contraction=contraction, dtype=jnp.float64)
        s = wj.step(sphere_1k, p, wj.init_state(sphere_1k, p))
        np.testing.assert_allclose(np.asarray(s.positions), sphere_1k.rest_nodes, atol=1e-15)


def test_shape_mode_tracks_water_implied_volume_over_a_long_run(sphere_5k, apple_fruit):
    """3000 steps of constant-mode drying down to ~72 % water (D = 5e-10, k = 2e-7/s,
    dt = 1 h: ~4 months): within 1 % of V0 (1 - beta (1 - water)), no inverted tet
    (measured 0.39 %).

    Where the skin collapses to the floor while the interior is still full the
    error is larger and depends on resolution (the mean of rest-shape targets
    cannot fully shrink a one-tet-thick skin layer against an unshrunk
    interior): k = 1e-3/s, dt = 1 s, 1500 steps gives 0.70 % (D = 0) and 0.85 %
    (D = 1e-9) on the 42k-tet sphere, but 3.9 % here for k = 2e-6/s (see
    benchmarks/RESULTS.md).
    """
    dev, inverted, water = _run(sphere_5k, apple_fruit, "shape", 3000, rate=2e-7, dt=3600.0, diffusivity=5e-10)
    assert water[-1] < 0.75
    assert np.max(np.abs(dev)) < 0.01, np.max(np.abs(dev))
    assert inverted.max() == 0


def test_thesis_mode_overshoots_where_shape_mode_does_not(sphere_5k, apple_fruit):
    kw = dict(rate=1e-3, dt=1.0, diffusivity=0.0)
    dev_thesis, inv_thesis, _ = _run(sphere_5k, apple_fruit, "thesis", 1500, **kw)
    dev_shape, inv_shape, _ = _run(sphere_5k, apple_fruit, "shape", 1500, **kw)
    assert dev_thesis[-1] < -0.05  # volume well below what the water implies
    assert abs(dev_shape[-1]) < abs(dev_thesis[-1]) / 3
    assert inv_shape.max() == 0


def test_volume_projection_holds_the_implied_volume_under_uneven_drying(sphere_5k, apple_fruit):
    """Skin-confined drying (k = 2e-6/s, dt = 1 h, D = 5e-10): the plain shape mean
    lags the water-implied volume by ~3.9 %; 8 projection sweeps bring it under 1 %
    (measured 0.35 %) without inverting a tet."""
    kw = dict(rate=2e-6, dt=3600.0, diffusivity=5e-10)
    dev0, _, _ = _run(sphere_5k, apple_fruit, "shape", 1500, **kw)
    dev8, inverted, _ = _run(sphere_5k, apple_fruit, "shape", 1500, volume_iterations=8, **kw)
    assert np.max(np.abs(dev0)) > 0.02
    assert np.max(np.abs(dev8)) < 0.01 and inverted.max() == 0


def test_solve_meets_uniform_targets_in_one_step(sphere_1k, apple_fruit):
    """Uniform water: the solved contraction lands on the similar rest shape
    (every tet at its implied volume, centre of volume kept) in a single step,
    where the one-sweep mean only starts moving the skin."""
    p = wj.make_params(sphere_1k, apple_fruit, mode="constant", rate=0.0, contraction="solve", dtype=jnp.float64)
    rest = wj.init_state(sphere_1k, p)
    phi = jnp.full(sphere_1k.n_tets, 0.7)
    x = contract(sphere_1k, p, rest.positions, phi)
    s = np.cbrt(1 - float(p.shrinkage) * 0.3)
    x0 = sphere_1k.rest_nodes
    m = np.bincount(sphere_1k.tets.ravel(), np.repeat(sphere_1k.rest_volume / 4, 4))
    centre = (m[:, None] * x0).sum(0) / m.sum()
    np.testing.assert_allclose(np.asarray(x), centre + s * (x0 - centre), rtol=0, atol=1e-9 * 0.035)
    p_shape = wj.make_params(sphere_1k, apple_fruit, mode="constant", rate=0.0, dtype=jnp.float64)
    v_shape = float(wj.tet_volumes(contract(sphere_1k, p_shape, rest.positions, phi), sphere_1k.tets).sum())
    assert v_shape > 1.05 * s**3 * sphere_1k.rest_volume.sum()


@pytest.mark.slow  # make validate: 3000 steps on two meshes (~20 s)
def test_solve_volume_does_not_depend_on_the_mesh(sphere_1k, sphere_5k, apple_fruit):
    """Skin-confined drying where the shape mean lags by a mesh-dependent amount
    (k = 2e-6/s, dt = 2 h, D = 5e-10, 750 steps): the solved contraction's
    volume follows the water on the 1k and on the 5k sphere alike (measured max
    deviation: shape 4.8 % / 7.7 %, solve 0.09 % / 0.03 %)."""
    kw = dict(rate=2e-6, dt=7200.0, diffusivity=5e-10)
    dev = {}
    for name, model in (("1k", sphere_1k), ("5k", sphere_5k)):
        for c in ("shape", "solve"):
            d, inverted, _ = _run(model, apple_fruit, c, 750, **kw)
            dev[name, c] = np.max(np.abs(d))
            assert inverted.max() == 0
    assert abs(dev["1k", "shape"] - dev["5k", "shape"]) > 0.01  # the mean's lag depends on the mesh
    assert dev["1k", "solve"] < 0.01 and dev["5k", "solve"] < 0.01, dev
