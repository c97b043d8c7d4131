import jax
import jax.numpy as jnp
import numpy as np

from wither_jax import polar_rotation

# Compile-bound: XLA's optimisations off for this module (tests/conftest.py).
XLA_OPTIMISE = False


def _svd_polar(f):
    u, _, vt = np.linalg.svd(f)
    return u @ vt


def test_polar_matches_svd_for_distorted_matrices():
    rng = np.random.default_rng(0)
    # Rotations times stretches of up to ~5x, all with det > 0.
    q, _ = np.linalg.qr(rng.normal(size=(200, 3, 3)))
    q *= np.sign(np.linalg.det(q))[:, None, None]
    s = rng.normal(size=(200, 3, 3)) * 0.5
    sym = np.eye(3) + 0.5 * (s + np.swapaxes(s, 1, 2))
    sym = sym @ np.swapaxes(sym, 1, 2) * rng.uniform(0.2, 3.0, size=(200, 1, 1))
    f = q @ sym
    r = np.asarray(polar_rotation(jnp.asarray(f)))
    np.testing.assert_allclose(r, _svd_polar(f), atol=1e-10)
    np.testing.assert_allclose(r @ np.swapaxes(r, 1, 2), np.broadcast_to(np.eye(3), r.shape), atol=1e-10)


def test_polar_gradient_finite_at_identity_and_pure_scaling():
    # SVD gradients are NaN here (repeated singular values); Newton is smooth.
    for f0 in (jnp.eye(3), 0.7 * jnp.eye(3)):
        g = jax.grad(lambda f: jnp.sum(polar_rotation(f) * jnp.arange(9.0).reshape(3, 3)))(f0)
        assert np.all(np.isfinite(g))
    # d R / d F at F = I in the direction W (skew part) is skew(W).
    w = jnp.array([[0.0, 1.0, 2.0], [0.5, 0.0, -1.0], [0.3, 0.2, 0.0]])
    _, dr = jax.jvp(polar_rotation, (jnp.eye(3),), (w,))
    np.testing.assert_allclose(dr, 0.5 * (w - w.T), atol=1e-12)


def test_polar_derivative_matches_finite_differences_away_from_identity():
    # The closed-form JVP (and the reverse mode JAX transposes from it) against
    # central differences of the iteration itself, on rotated stretches.
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.normal(size=(50, 3, 3)))
    q *= np.sign(np.linalg.det(q))[:, None, None]
    f = jnp.asarray(q @ (np.eye(3) + 0.3 * rng.normal(size=(50, 3, 3))) * rng.uniform(0.3, 2.0, (50, 1, 1)))
    f = jnp.where(jnp.linalg.det(f)[:, None, None] > 0, f, -f)
    df = jnp.asarray(rng.normal(size=f.shape))
    _, jvp = jax.jvp(polar_rotation, (f,), (df,))
    h = 1e-6
    fd = (polar_rotation(f + h * df) - polar_rotation(f - h * df)) / (2 * h)
    np.testing.assert_allclose(jvp, fd, atol=1e-7)
    ct = jnp.asarray(rng.normal(size=f.shape))
    (vjp,) = jax.vjp(polar_rotation, f)[1](ct)
    np.testing.assert_allclose(jnp.sum(vjp * df), jnp.sum(ct * jvp), rtol=1e-10)
