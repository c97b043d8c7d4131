"""Every fittable parameter: jax.grad / jax.jvp against central finite differences
(float64, <= 1e-4 relative), and finite gradients at rest, at the floor, at the clamp."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import wither_jax as wj
from conftest import slow_unless

# Compile-bound: XLA's optimisations off for this module (tests/conftest.py).
XLA_OPTIMISE = False

N_STEPS = 12


def _loss_fn(model, base, names):
    """A scalar that sees volume, mass and the distribution of water (skin water)."""

    @eqx.filter_jit
    def loss(theta, multiplier):
        p = base
        for i, name in enumerate(names):
            p = eqx.tree_at(lambda q, n=name: getattr(q, n), p, theta[i])
        p = eqx.tree_at(lambda q: q.loss_multiplier, p, multiplier)
        _, curve = wj.rollout(model, p, wj.init_state(model, p), N_STEPS, 3)
        o = curve.observables
        return jnp.sum(o.volume_m3 / o.volume_m3[0]) + jnp.sum(o.mass_kg / o.mass_kg[0]) + jnp.sum(o.skin_water)

    return loss


CASES = {
    # mode: (names, values, params kwargs)
    "physical": (("ks", "diffusivity", "shrinkage", "temperature", "rh"), (16.5, 5e-10, 0.7, 25.0, 0.4), dict(mode="physical", dt=12 * 3600.0)),
    "constant": (("rate", "diffusivity", "shrinkage"), (2e-6, 5e-10, 1.0), dict(mode="constant", dt=12 * 3600.0)),
}


# "shape+volume": the shape mean followed by volume-projection sweeps.
CONTRACTIONS = {"shape": dict(contraction="shape"), "solve": dict(contraction="solve"), "thesis": dict(contraction="thesis"),
                "shape+volume": dict(contraction="shape", volume_iterations=8)}
MODES = ("constant", "physical", "random")


def _pairs(modes):
    return [(m, c) for c in sorted(CONTRACTIONS) for m in modes]


# `make test` checks each parameter's derivative through each contraction's own derivative
# once: every physical-mode parameter through the three contractions, the constant mode's rate
# through one (it reaches the contraction only through the water content, as Ks does). The
# volume-projection sweeps compile into a program twice the others' size: their finite-difference
# check is in `make validate`, with the other pairs.
FD_IN_MAKE_TEST = {("physical", "shape"), ("physical", "solve"), ("physical", "thesis"), ("constant", "thesis")}
# No NaN: each mode's clamp with the shape contraction, each contraction's floor in physical mode.
NAN_IN_MAKE_TEST = {("physical", c) for c in CONTRACTIONS} | {("constant", "shape"), ("random", "shape")}


@pytest.mark.parametrize("mode, contraction", slow_unless(_pairs(sorted(CASES)), FD_IN_MAKE_TEST),
                         ids=[f"{c}-{m}" for m, c in _pairs(sorted(CASES))])
def test_gradients_match_finite_differences(sphere_1k, apple_fruit, mode, contraction):
    names, values, kw = CASES[mode]
    base = wj.make_params(sphere_1k, apple_fruit, **CONTRACTIONS[contraction], dtype=jnp.float64, **kw)
    loss = _loss_fn(sphere_1k, base, names)
    theta = jnp.asarray(values, jnp.float64)
    loss_multiplier = jnp.asarray(np.random.default_rng(0).uniform(0.5, 1.5, sphere_1k.n_faces))
    # One reverse pass for the named parameters and the loss-multiplier field; its program's value
    # is also the loss the finite differences take (two compilations: this and jacfwd's).
    value_and_grad = eqx.filter_jit(jax.value_and_grad(loss, argnums=(0, 1)))
    _, (g_rev, g_mult) = value_and_grad(theta, loss_multiplier)
    g_fwd = jax.jacfwd(loss)(theta, loss_multiplier)
    value = lambda th, m: value_and_grad(th, m)[0]  # noqa: E731
    for i, name in enumerate(names):
        h = 1e-4 * abs(values[i])
        e = np.zeros(len(names))
        e[i] = h
        fd = (value(theta + e, loss_multiplier) - value(theta - e, loss_multiplier)) / (2 * h)
        scale = max(abs(float(fd)), 1e-12)
        assert abs(float(g_rev[i]) - float(fd)) <= 1e-4 * scale, (name, g_rev[i], fd)
        assert abs(float(g_fwd[i]) - float(fd)) <= 1e-4 * scale, (name, g_fwd[i], fd)
    # The loss-multiplier field: reverse-mode gradient along a random direction.
    direction = jnp.asarray(np.random.default_rng(1).normal(size=sphere_1k.n_faces))
    eps = 1e-4
    fd = (value(theta, loss_multiplier + eps * direction) - value(theta, loss_multiplier - eps * direction)) / (2 * eps)
    assert abs(float(jnp.vdot(g_mult, direction)) - float(fd)) <= 1e-4 * abs(float(fd))


def _one_step_grads(model, params, state):
    def f(p):
        s = wj.step(model, p, state)
        o = wj.observe(model, p, s)
        return o.volume_m3 + o.mass_kg + o.skin_water + jnp.sum(s.positions)

    return jax.grad(f)(params)


@pytest.mark.parametrize("mode, contraction", slow_unless(_pairs(MODES), NAN_IN_MAKE_TEST),
                         ids=[f"{c}-{m}" for m, c in _pairs(MODES)])
def test_no_nan_gradients_at_rest_floor_and_clamp(sphere_1k, apple_fruit, mode, contraction):
    p = wj.make_params(sphere_1k, apple_fruit, mode=mode, **CONTRACTIONS[contraction], rate=1e-5, dt=3600.0, dtype=jnp.float64)
    rest = wj.init_state(sphere_1k, p)
    at_floor = eqx.tree_at(lambda s: s.phi, rest, jnp.full(sphere_1k.n_tets, float(p.phi_min)))
    # Skin tets just above the floor: this step's loss is clamped at phi_min.
    skin = np.zeros(sphere_1k.n_tets, bool)
    skin[sphere_1k.face_owner] = True
    at_clamp = eqx.tree_at(lambda s: s.phi, rest, jnp.where(skin, float(p.phi_min) + 1e-9, 1.0))
    for state in (rest, at_floor, at_clamp):
        grads = _one_step_grads(sphere_1k, p, state)
        for leaf in jax.tree.leaves(grads):
            assert np.all(np.isfinite(np.asarray(leaf)))
