"""Diffusion: conservation, unconditional stability, and Crank's sphere solution."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import wither_jax as wj
from _crank import sphere_evaporation
from conftest import MESHES
from wither_jax._diffusion import diffuse

# Compile-bound: XLA's optimisations off for this module (tests/conftest.py).
XLA_OPTIMISE = False


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
@pytest.mark.parametrize("dt", [1.0, 3600.0, 1e9])
def test_diffusion_conserves_water_and_is_bounded(sphere_1k, dtype, dt):
    rng = np.random.default_rng(1)
    phi = jnp.asarray(rng.uniform(0.1, 1.0, sphere_1k.n_tets), dtype)
    v0 = jnp.asarray(sphere_1k.rest_volume, dtype)
    out = diffuse(sphere_1k, phi, jnp.asarray(1e-9, dtype), jnp.asarray(dt, dtype))
    total0, total1 = float(jnp.sum(v0 * phi)), float(jnp.sum(v0 * out))
    assert abs(total1 - total0) / total0 < 1e-6
    # Backward Euler obeys the maximum principle: no new extremes, for any dt.
    eps = 1e-5 if dtype == jnp.float32 else 1e-10
    assert float(out.min()) >= 0.1 - eps and float(out.max()) <= 1.0 + eps
    if dt == 1e9 and dtype == jnp.float64:  # Fo >> 1: uniform at the mean (float32 CG stops at 100 iterations first)
        np.testing.assert_allclose(np.asarray(out), total0 / float(jnp.sum(v0)), rtol=1e-3)


def _robin_sphere_run(model, fruit, alpha, D, fo_end, n_steps):
    """Surface evaporation -D dC/dr = alpha C through the loss-multiplier field.

    In constant mode a skin face f of tet e removes rate*loss_multiplier_f of the tet's water
    per second; loss_multiplier_f = alpha_f A_f / (rate V0_e) makes that a flux alpha_f*C_e*A_f.
    C_e is the tet's mean, not the surface value: the finite-volume Robin condition
    puts the half-cell resistance d/D (d = 3 V0 / (4 A), centroid to face) in series,
    alpha_f = 1 / (1/alpha + d/D).
    """
    faces = model.boundary_faces
    x = model.rest_nodes[faces]
    area = 0.5 * np.linalg.norm(np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), axis=1)
    radius = (3 * model.rest_volume.sum() / (4 * np.pi)) ** (1 / 3)
    t_end = fo_end * radius**2 / D
    dt = t_end / n_steps
    rate = 1.0 / t_end
    v_owner = model.rest_volume[model.face_owner]
    alpha_f = 1.0 / (1.0 / alpha + (0.75 * v_owner / area) / D)
    loss_multiplier = alpha_f * area / (rate * v_owner)
    p = wj.make_params(model, fruit, mode="constant", rate=rate, diffusivity=D, dt=dt, phi_min=0.0, shrinkage=0.0, loss_multiplier=loss_multiplier, dtype=jnp.float64)
    _, curve = eqx.filter_jit(wj.rollout)(model, p, wj.init_state(model, p), n_steps, 1)
    fo = np.asarray(curve.observables.time_s) * D / radius**2
    return fo, 1.0 - np.asarray(curve.observables.water_fraction)


def test_diffusion_matches_crank_sphere_evaporation_and_converges(apple_fruit):
    """Crank (1975) eq. 6.23, L = a alpha / D = 2, at Fo = 0.05 ... 0.3: within 2 %,
    and the error shrinks from the 1k to the 5k sphere."""
    D, L = 1e-9, 2.0
    errors = []
    for name in ("sphere_r35mm_1k", "sphere_r35mm_5k"):
        model = wj.load_model(MESHES / f"{name}.node")
        radius = (3 * model.rest_volume.sum() / (4 * np.pi)) ** (1 / 3)
        fo, removed = _robin_sphere_run(model, apple_fruit, L * D / radius, D, 0.3, 300)
        sel = fo >= 0.05 - 1e-12
        exact = sphere_evaporation(fo[sel], L)
        errors.append(np.max(np.abs(removed[sel] / exact - 1)))
    assert errors[1] < 0.02, errors
    assert errors[1] < errors[0], errors
