"""Water diffusion between face-adjacent flesh tets: implicit, conservative, any dt.

Finite volumes on the rest geometry (Lagrangian coordinates): tet e holds water
proportional to V0_e * phi_e and exchanges ``D * A/h * (phi_f - phi_e)`` with each
neighbour f. Backward Euler, ``(diag(V0) + dt D L) phi' = diag(V0) phi``, is solved
by Jacobi-preconditioned conjugate gradients inside ``lax.custom_linear_solve``
(so gradients use the implicit-function theorem, not the CG iterations). What CG
leaves of the total water's residual is handed back evenly, so the total water is
conserved to rounding even where CG stopped early.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._cg import pcg
from ._topology import FLESH, Model

DIFFUSION_CG_RTOL = {jnp.dtype(jnp.float32): 1e-6, jnp.dtype(jnp.float64): 1e-12}
DIFFUSION_CG_MAX_ITER = 100


def _exchange(phi, neighbors, conductance):
    """sum_f c_ef (phi_f - phi_e): the net inflow of each tet. Four 1-D gathers
    (no scatter; 1-D gathers are ~5x faster on CPU than one (T, 4) gather)."""
    return sum(c * (phi[n] - phi) for n, c in zip(neighbors, conductance))


def backward_euler_system(model: Model, diffusivity, dt, dtype):
    """The backward-Euler diffusion operator ``diag(V0) + dt D L`` of ``model``'s tets.

    Arguments:
        model: the static `Model` (neighbour table and rest geometry).
        diffusivity: D, m^2/s (may be traced).
        dt: time step, s.
        dtype: floating dtype of the arrays.

    Returns:
        ``(v0, diag, matvec)``: (T,) rest volumes, the operator's (T,) diagonal (the
        Jacobi preconditioner) and the operator as a function of a (T,) array.
    """
    v0 = jnp.asarray(model.rest_volume, dtype)
    neighbors = [jnp.asarray(model.neighbors[:, k]) for k in range(4)]
    conductance = [dt * diffusivity * jnp.asarray(model.neighbor_geometry[:, k], dtype) for k in range(4)]

    def matvec(x):
        return v0 * x - _exchange(x, neighbors, conductance)

    return v0, v0 + sum(conductance), matvec


def diffuse(model: Model, phi: Float[Array, " tets"], diffusivity, dt) -> Float[Array, " tets"]:
    """One backward-Euler diffusion step of the water fraction.

    Arguments:
        model: the static `Model` (neighbour table and rest geometry).
        phi: (T,) water fractions.
        diffusivity: D, m^2/s (a traced scalar: differentiable).
        dt: time step, s.

    Returns:
        (T,) water fractions after diffusion; sum(V0 * phi) is unchanged.
    """
    dtype = phi.dtype
    v0, diag, matvec = backward_euler_system(model, diffusivity, dt, dtype)

    def solve(mv, b):
        # Start from b / V0: that is phi itself for the forward solve.
        return pcg(mv, b, b / v0, diag, DIFFUSION_CG_RTOL[jnp.dtype(dtype)], DIFFUSION_CG_MAX_ITER)

    implicit = jax.lax.custom_linear_solve(matvec, v0 * phi, solve, symmetric=True)
    # Conservation to rounding, whatever CG's residual: hand the (tiny) deficit back
    # evenly to the flesh. (Applying the solution's fluxes instead would amplify the
    # residual by dt*D*A/h/V0, which is huge for huge dt.)
    flesh = jnp.asarray(model.material == FLESH)
    deficit = jnp.sum(v0 * phi) - jnp.sum(v0 * implicit)
    return implicit + jnp.where(flesh, deficit / jnp.sum(jnp.where(flesh, v0, 0.0)), 0.0)
