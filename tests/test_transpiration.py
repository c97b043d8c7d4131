"""Becker & Fricke transpiration: the formula, its integral, and published losses."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import wither_jax as wj


def test_saturation_vapour_pressure_worked_example():
    # physics notes: 21 C -> 2.49 kPa (Tetens); 0 C -> 610.78 Pa by definition.
    assert abs(float(wj.saturation_vapour_pressure(jnp.asarray(21.0))) - 2487.0) < 5.0
    assert abs(float(wj.saturation_vapour_pressure(jnp.asarray(0.0))) - 610.78) < 1e-9


def test_rate_worked_example(sphere_1k, apple_fruit):
    # 21 C, VPL 0.98, RH 0.5: deficit 1.19 kPa; Ks 16.5 -> 0.0197 mg/(kg s).
    p = wj.make_params(sphere_1k, apple_fruit, temperature=21.0, rh=0.5, vpl=0.98, dtype=jnp.float64)
    assert abs(float(wj.transpiration_rate(p)) * 1e6 - 0.0197) < 0.0003


def test_total_loss_equals_integral_of_rate(sphere_1k, apple_fruit):
    """Mass lost per step = m_dot(T, RH) * current fruit mass * dt, step by step."""
    p = wj.make_params(sphere_1k, apple_fruit, temperature=25.0, rh=0.3, dt=6 * 3600.0, dtype=jnp.float64)
    _, curve = eqx.filter_jit(wj.rollout)(sphere_1k, p, wj.init_state(sphere_1k, p), 40, 1)
    mass = np.asarray(curve.observables.mass_kg)
    expected = float(wj.transpiration_rate(p)) * mass[:-1] * float(p.dt)
    np.testing.assert_allclose(-np.diff(mass), expected, rtol=1e-9)
    # The water that left is the water the tets lost.
    water = np.asarray(curve.observables.water_mass_kg)
    np.testing.assert_allclose(np.diff(water), np.diff(mass), rtol=1e-9)


def test_apple_loses_mass_at_published_rate(apple_fruit):
    """Stored apples at ~21 C lose on the order of 0.1-0.3 % of their mass a day.

    Source: 'Delicious' apples lost 1.8 % in a week on display at 21 C (0.26 %/day);
    Becker & Fricke's worked example (Ks 16.5, 21 C, RH 0.5) gives 1.2 %/week
    (see shared/notes/physics.md).
    """
    model, fruit = wj.load_default_apple()
    p = wj.make_params(model, fruit, temperature=21.0, rh=0.5)
    _, curve = eqx.filter_jit(wj.rollout)(model, p, wj.init_state(model, p), 24 * 14, 24)
    mass = np.asarray(curve.observables.mass_kg, np.float64)
    per_day = 100 * (1 - mass[1:] / mass[:-1])
    assert np.all((per_day > 0.1) & (per_day < 0.3)), per_day
    # Weight loss is linear in time (Kassebi et al. 2023): the daily loss varies little.
    assert per_day.max() / per_day.min() < 1.05


def test_humid_air_stops_loss(sphere_1k, apple_fruit):
    p = wj.make_params(sphere_1k, apple_fruit, rh=0.99, vpl=0.98)
    assert float(wj.transpiration_rate(p)) == 0.0
