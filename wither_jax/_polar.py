"""Polar rotation of 3x3 matrices by scaled Newton iteration (differentiable).

SVD-based polar decomposition has NaN gradients where singular values repeat
-- at the rest state F = I every singular value is 1. The Newton iteration
``X <- (zeta X + X^-T / zeta) / 2`` (Higham's scaling zeta) is smooth there.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

POLAR_ITERATIONS = 8


def det3(m: Float[Array, "... 3 3"]) -> Float[Array, "..."]:
    """Determinants of 3x3 matrices."""
    return jnp.einsum("...i,...i->...", m[..., 0, :], jnp.cross(m[..., 1, :], m[..., 2, :]))


def inv_transpose3(m: Float[Array, "... 3 3"]) -> Float[Array, "... 3 3"]:
    """Inverse-transposes of 3x3 matrices by the cofactor formula, safe at det = 0."""
    r0, r1, r2 = m[..., 0, :], m[..., 1, :], m[..., 2, :]
    cof = jnp.stack([jnp.cross(r1, r2), jnp.cross(r2, r0), jnp.cross(r0, r1)], axis=-2)
    det = jnp.einsum("...i,...i->...", r0, cof[..., 0, :])
    tiny = jnp.finfo(m.dtype).tiny
    det = jnp.where(jnp.abs(det) > tiny, det, tiny)
    return cof / det[..., None, None]


def polar_rotation(f: Float[Array, "... 3 3"], iterations: int = POLAR_ITERATIONS) -> Float[Array, "... 3 3"]:
    """The orthogonal factor R of F = R S (S symmetric positive definite).

    Arguments:
        f: (..., 3, 3) matrices with positive determinant.
        iterations: Newton steps (quadratic convergence; 8 reach float64 precision
            for stretches up to ~10x).

    Returns:
        (..., 3, 3) rotations.
    """
    x = f
    for _ in range(iterations):
        y = inv_transpose3(x)
        # zeta = sqrt(|X^-1| / |X|) balances the scale so convergence is fast from afar.
        zeta = jnp.sqrt(jnp.sqrt(jnp.sum(y * y, axis=(-2, -1)) / jnp.sum(x * x, axis=(-2, -1))))
        x = 0.5 * (zeta[..., None, None] * x + y / zeta[..., None, None])
    return x
