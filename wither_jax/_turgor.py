"""Flesh stiffness from water: turgor along the cells' pressure-volume line, and the tissue modulus it gives.

A parenchyma cell's turgor falls about linearly with its relative water
content at the cell's bulk elastic modulus ε_B (the Höfler diagram's
turgor branch), to zero at the turgor-loss point; the tissue's Young's
modulus rises with turgor (Falk, Hertz & Virgin 1958; Nilsson, Hertz & Falk
1958, potato parenchyma). With φ a tet's water relative to its water at
harvest (full turgor), P0 the turgor at harvest and E_wall the modulus of
the flaccid tissue (its walls alone):

    P(φ)   = max(P0 - ε_B (1 - φ), 0)                 (turgor, Pa)
    φ_tlp  = 1 - P0 / ε_B                              (turgor-loss point)
    E_f(φ) = E_wall + (E_full - E_wall) P(φ) / P0      (Young's modulus, Pa)

so E_f is ``E_full`` (``--flesh-modulus``) at harvest and ``E_wall`` past the
turgor-loss point. All functions are pure JAX, differentiable in every
argument (the clamp's derivative is 0 past φ_tlp, never NaN), and broadcast
over arrays of φ. docs/turgor.md gives the evidence and the limits.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float


def turgor(phi: ArrayLike, turgor_pa: ArrayLike, bulk_modulus_pa: ArrayLike) -> Float[Array, "..."]:
    """Cell turgor P(φ) = max(P0 - ε_B (1 - φ), 0), Pa."""
    return jnp.maximum(jnp.asarray(turgor_pa) - jnp.asarray(bulk_modulus_pa) * (1.0 - jnp.asarray(phi)), 0.0)


def turgor_loss_point(turgor_pa: ArrayLike, bulk_modulus_pa: ArrayLike) -> Float[Array, ""]:
    """φ_tlp = 1 - P0/ε_B: the relative water content at which turgor reaches zero."""
    return 1.0 - jnp.asarray(turgor_pa) / jnp.asarray(bulk_modulus_pa)


def flesh_modulus(phi: ArrayLike, full_modulus_pa: ArrayLike, wall_modulus_pa: ArrayLike, turgor_pa: ArrayLike,
                  bulk_modulus_pa: ArrayLike) -> Float[Array, "..."]:
    """The flesh's Young's modulus at relative water φ: E_wall + (E_full - E_wall) P(φ)/P0, Pa."""
    fraction = turgor(phi, turgor_pa, bulk_modulus_pa) / jnp.asarray(turgor_pa)
    return jnp.asarray(wall_modulus_pa) + (jnp.asarray(full_modulus_pa) - jnp.asarray(wall_modulus_pa)) * fraction
