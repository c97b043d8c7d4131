"""Geometry of the current configuration, in JAX: tet volumes, skin areas."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float, Int


def tet_volumes(positions: Float[ArrayLike, "nodes 3"], tets: Int[ArrayLike, "tets 4"]) -> Float[Array, " tets"]:
    """Signed volumes of the tets (positive for the rest orientation)."""
    x = jnp.asarray(positions)[tets]
    return tet_volumes_from_corners(x)


def tet_volumes_from_corners(x: Float[Array, "tets 4 3"]) -> Float[Array, " tets"]:
    """Signed volumes from the tets' corner positions."""
    # Written out on (T,) columns: XLA's CPU kernels for cross/einsum over a minor
    # axis of 3 took 4x as long at 43k tets.
    (ax, ay, az), (bx, by, bz), (cx, cy, cz) = [[x[:, k, c] - x[:, 0, c] for c in range(3)] for k in (1, 2, 3)]
    return ((ay * bz - az * by) * cx + (az * bx - ax * bz) * cy + (ax * by - ay * bx) * cz) / 6.0


def tet_centroids_from_corners(x: Float[Array, "tets 4 3"]) -> Float[Array, "tets 3"]:
    """Centroids from the tets' corner positions (a sum of slices: a mean over the
    middle axis is a slow reduction kernel on CPU)."""
    return 0.25 * (x[:, 0] + x[:, 1] + x[:, 2] + x[:, 3])


def cube_root(x: Float[Array, "..."]) -> Float[Array, "..."]:
    """x^(1/3) for x > 0, as exp(log(x) / 3): 9x faster than ``jnp.cbrt`` on XLA's CPU
    backend (43k values: 0.05 vs 0.43 ms), within 1 ulp-ish (6e-8 in float32)."""
    return jnp.exp(jnp.log(x) / 3.0)


def face_areas(positions: Float[Array, "nodes 3"], faces: Int[Array, "faces 3"]) -> Float[Array, " faces"]:
    """Areas of triangles; the gradient is safe for degenerate (zero-area) ones."""
    x = positions[faces]
    n = jnp.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    sq = jnp.sum(n * n, axis=-1)
    # Double where: sqrt'(0) is inf, so feed it a safe value where the area is 0.
    positive = sq > 0
    return 0.5 * jnp.where(positive, jnp.sqrt(jnp.where(positive, sq, 1.0)), 0.0)
