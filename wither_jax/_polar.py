"""Polar rotation of 3x3 matrices by scaled Newton iteration (differentiable).

SVD-based polar decomposition has NaN gradients where singular values repeat
-- at the rest state F = I every singular value is 1. The Newton iteration
``X <- (zeta X + X^-T / zeta) / 2`` (Higham's scaling zeta) is smooth there.

The arithmetic works on the nine entries as separate arrays, so XLA fuses the
iteration into elementwise loops (batched (..., 3, 3) algebra is several times
slower on CPU).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

# Newton steps: quadratic convergence; from stretches of up to ~10x, 5 reach
# float32 precision and 8 float64 precision.
POLAR_ITERATIONS = {jnp.dtype(jnp.float32): 5, jnp.dtype(jnp.float64): 8}


def _cofactor(m):
    """Cofactor matrix (inv(M)^T * det(M)) of a 3x3 nested list of arrays."""
    return [
        [m[1][1] * m[2][2] - m[1][2] * m[2][1], m[1][2] * m[2][0] - m[1][0] * m[2][2], m[1][0] * m[2][1] - m[1][1] * m[2][0]],
        [m[0][2] * m[2][1] - m[0][1] * m[2][2], m[0][0] * m[2][2] - m[0][2] * m[2][0], m[0][1] * m[2][0] - m[0][0] * m[2][1]],
        [m[0][1] * m[1][2] - m[0][2] * m[1][1], m[0][2] * m[1][0] - m[0][0] * m[1][2], m[0][0] * m[1][1] - m[0][1] * m[1][0]],
    ]


def _newton_step(x, tiny):
    cof = _cofactor(x)
    det = x[0][0] * cof[0][0] + x[0][1] * cof[0][1] + x[0][2] * cof[0][2]
    det = jnp.where(jnp.abs(det) > tiny, det, tiny)
    norm_x = sum(x[i][j] * x[i][j] for i in range(3) for j in range(3))
    norm_c = sum(cof[i][j] * cof[i][j] for i in range(3) for j in range(3))
    # zeta = sqrt(|X^-1| / |X|) balances the scale so convergence is fast from afar.
    zeta = jnp.sqrt(jnp.sqrt(norm_c / (det * det * norm_x)))
    a, b = 0.5 * zeta, 0.5 / (zeta * det)
    return [[a * x[i][j] + b * cof[i][j] for j in range(3)] for i in range(3)]


def polar_rotation_lists(f, iterations: int | None = None):
    """`polar_rotation` on a 3x3 nested list of same-shaped arrays (entry [i][j]).

    Every operation is elementwise on whole arrays, so XLA fuses each Newton step
    into a few loops over the batch; the steps run in a ``fori_loop`` so the
    program (and its derivative) stays small to compile.
    """
    dtype = jnp.dtype(f[0][0].dtype)
    iterations = POLAR_ITERATIONS.get(dtype, 8) if iterations is None else iterations
    tiny = jnp.finfo(dtype).tiny

    def body(_, flat):
        x = [[flat[3 * i + j] for j in range(3)] for i in range(3)]
        return jnp.stack([e for row in _newton_step(x, tiny) for e in row])

    flat = jax.lax.fori_loop(0, iterations, body, jnp.stack([e for row in f for e in row]))
    return [[flat[3 * i + j] for j in range(3)] for i in range(3)]


def polar_rotation(f: Float[Array, "... 3 3"], iterations: int | None = None) -> Float[Array, "... 3 3"]:
    """The orthogonal factor R of F = R S (S symmetric positive definite).

    Arguments:
        f: (..., 3, 3) matrices with positive determinant.
        iterations: Newton steps (default: 5 in float32, 8 in float64).

    Returns:
        (..., 3, 3) rotations.
    """
    r = polar_rotation_lists([[f[..., i, j] for j in range(3)] for i in range(3)], iterations)
    return jnp.stack([jnp.stack(row, axis=-1) for row in r], axis=-2)
