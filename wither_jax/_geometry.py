"""Geometry of the current configuration, in JAX: tet volumes, skin areas."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float, Int


def tet_volumes(positions: Float[Array, "nodes 3"], tets: Int[Array, "tets 4"]) -> Float[Array, " tets"]:
    """Signed volumes of the tets (positive for the rest orientation)."""
    x = positions[tets]
    return tet_volumes_from_corners(x)


def tet_volumes_from_corners(x: Float[Array, "tets 4 3"]) -> Float[Array, " tets"]:
    """Signed volumes from the tets' corner positions."""
    e1, e2, e3 = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]
    return jnp.einsum("ti,ti->t", jnp.cross(e1, e2), e3) / 6.0


def face_areas(positions: Float[Array, "nodes 3"], faces: Int[Array, "faces 3"]) -> Float[Array, " faces"]:
    """Areas of triangles; the gradient is safe for degenerate (zero-area) ones."""
    x = positions[faces]
    n = jnp.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    sq = jnp.sum(n * n, axis=-1)
    # Double where: sqrt'(0) is inf, so feed it a safe value where the area is 0.
    positive = sq > 0
    return 0.5 * jnp.where(positive, jnp.sqrt(jnp.where(positive, sq, 1.0)), 0.0)
