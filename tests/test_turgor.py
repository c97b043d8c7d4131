"""The turgor model (`wither_jax._turgor`) against its closed form, and its float64 gradients against finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wither_jax._turgor import flesh_modulus, turgor, turgor_loss_point

P0, EPS_B, E_FULL, E_WALL = 0.25e6, 5e6, 1.5e6, 60e3


def test_turgor_is_the_pressure_volume_line_clamped_at_zero():
    phi = np.array([1.0, 0.99, 0.96, 0.95, 0.9, 0.5])
    expected = np.maximum(P0 - EPS_B * (1 - phi), 0.0)  # 0.25, 0.20, 0.05, 0, 0, 0 MPa
    assert np.allclose(turgor(phi, P0, EPS_B), expected, rtol=1e-6, atol=1e-3)
    assert float(turgor_loss_point(P0, EPS_B)) == pytest.approx(0.95)
    assert float(turgor(0.95, P0, EPS_B)) == pytest.approx(0.0, abs=1e-6)


def test_modulus_runs_from_full_turgor_to_the_walls_alone():
    assert float(flesh_modulus(1.0, E_FULL, E_WALL, P0, EPS_B)) == pytest.approx(E_FULL)
    assert float(flesh_modulus(0.9, E_FULL, E_WALL, P0, EPS_B)) == pytest.approx(E_WALL)
    half = 1.0 - 0.5 * P0 / EPS_B  # half the turgor left: half-way between
    assert float(flesh_modulus(half, E_FULL, E_WALL, P0, EPS_B)) == pytest.approx(0.5 * (E_FULL + E_WALL), rel=1e-6)
    phi = np.linspace(0.3, 1.0, 50)
    e = np.asarray(flesh_modulus(phi, E_FULL, E_WALL, P0, EPS_B))
    assert np.all(np.diff(e) >= 0) and e.min() == pytest.approx(E_WALL)  # monotone: drier is never stiffer


@pytest.mark.parametrize("phi", [1.0, 0.97, 0.9], ids=["at-rest", "turgid", "past-the-clamp"])
def test_gradients_match_finite_differences_and_are_finite(phi):
    args = jnp.array([phi, E_FULL, E_WALL, P0, EPS_B], jnp.float64)  # the tests run in float64 (conftest)
    assert args.dtype == jnp.float64

    def f(a):
        return flesh_modulus(*a)

    g = np.asarray(jax.grad(f)(args))
    assert np.all(np.isfinite(g))
    for i in range(len(args)):
        step = 1e-6 * abs(float(args[i]))
        e = np.zeros(len(args))
        e[i] = step
        fd = (float(f(args + e)) - float(f(args - e))) / (2 * step)
        scale = abs(float(f(args))) / abs(float(args[i]))  # the size a non-zero derivative would have
        assert abs(g[i] - fd) <= 1e-6 * scale, (i, g[i], fd)
    if phi == 0.9:  # flaccid: only the walls count, and the water's derivative is exactly 0 (no NaN at the clamp)
        assert g[0] == 0.0 and g[2] == pytest.approx(1.0) and g[1] == 0.0
