"""Polar rotation of 3x3 matrices by scaled Newton iteration (differentiable).

SVD-based polar decomposition has NaN gradients where singular values repeat
-- at the rest state F = I every singular value is 1. The Newton iteration
``X <- (zeta X + X^-T / zeta) / 2`` (Higham's scaling zeta) is smooth there.

The arithmetic works on the nine entries as separate arrays, so XLA fuses the
iteration into elementwise loops (batched (..., 3, 3) algebra is several times
slower on CPU).
"""

from __future__ import annotations

import functools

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


def _newton_polar(flat, iterations):
    tiny = jnp.finfo(flat.dtype).tiny

    def body(_, flat):
        x = [[flat[3 * i + j] for j in range(3)] for i in range(3)]
        return jnp.stack([e for row in _newton_step(x, tiny) for e in row])

    return jax.lax.fori_loop(0, iterations, body, flat)


@functools.partial(jax.custom_jvp, nondiff_argnums=(1,))
def _polar_flat(flat, iterations):
    """R of F = R S for F given as its 9 entries stacked row-major on axis 0."""
    return _newton_polar(flat, iterations)


@_polar_flat.defjvp
def _polar_flat_jvp(iterations, primals, tangents):
    # Differentiate the decomposition, not the iteration: with R^T dR = [w]x,
    # skew(R^T dF) gives (tr(S) I - S) w = axial(R^T dF - dF^T R), S = R^T F.
    # A closed form, so reverse mode stores no Newton iterates.
    (flat,), (dflat,) = primals, tangents
    rf = _newton_polar(flat, iterations)
    r = [[rf[3 * i + j] for j in range(3)] for i in range(3)]
    f = [[flat[3 * i + j] for j in range(3)] for i in range(3)]
    df = [[dflat[3 * i + j] for j in range(3)] for i in range(3)]

    def rt_times(m):
        return [[sum(r[k][i] * m[k][j] for k in range(3)) for j in range(3)] for i in range(3)]

    s, a = rt_times(f), rt_times(df)
    s = [[0.5 * (s[i][j] + s[j][i]) for j in range(3)] for i in range(3)]
    rhs = [a[2][1] - a[1][2], a[0][2] - a[2][0], a[1][0] - a[0][1]]
    trace = s[0][0] + s[1][1] + s[2][2]
    m = [[(trace if i == j else 0.0) - s[i][j] for j in range(3)] for i in range(3)]
    cof = _cofactor(m)
    det = m[0][0] * cof[0][0] + m[0][1] * cof[0][1] + m[0][2] * cof[0][2]
    # det = prod(s_i + s_j) of the singular values: zero only for a collapsed
    # tet (rank <= 1), where the rotation is undefined; double where, no move.
    ok = jnp.abs(det) > jnp.finfo(flat.dtype).tiny
    inv_det = jnp.where(ok, 1.0 / jnp.where(ok, det, 1.0), 0.0)
    w = [inv_det * sum(cof[j][i] * rhs[j] for j in range(3)) for i in range(3)]  # adj(M) = cof^T
    wx = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]]
    dr = [[sum(r[i][k] * wx[k][j] for k in range(3) if not (k == j)) for j in range(3)] for i in range(3)]
    return rf, jnp.stack([e for row in dr for e in row])


def polar_rotation_lists(f, iterations: int | None = None):
    """`polar_rotation` on a 3x3 nested list of same-shaped arrays (entry [i][j]).

    Every operation is elementwise on whole arrays, so XLA fuses each Newton step
    into a few loops over the batch; the steps run in a ``fori_loop`` so the
    program stays small to compile. Derivatives use the closed form of the
    polar decomposition's derivative (a custom JVP), not the iterations.
    """
    dtype = jnp.dtype(f[0][0].dtype)
    iterations = POLAR_ITERATIONS.get(dtype, 8) if iterations is None else iterations
    flat = _polar_flat(jnp.stack([e for row in f for e in row]), iterations)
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
