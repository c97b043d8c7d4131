"""Water diffusion between face-adjacent flesh tets: implicit, conservative, any dt.

Finite volumes on the rest geometry (Lagrangian coordinates): tet e holds water
proportional to V0_e * phi_e and exchanges ``D * A/h * (phi_f - phi_e)`` with each
neighbour f. Backward Euler, ``(diag(V0) + dt D L) phi' = diag(V0) phi``, is solved
by Jacobi-preconditioned conjugate gradients inside ``lax.custom_linear_solve``
(so gradients use the implicit-function theorem, not the CG iterations). The
fluxes of the solution are then applied in conservative form, so the total water
is conserved to rounding even where CG stopped early.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._topology import Model

CG_RTOL = {jnp.dtype(jnp.float32): 1e-6, jnp.dtype(jnp.float64): 1e-12}
CG_MAX_ITER = 100


def _exchange(phi, neighbors, conductance):
    """sum_f c_ef (phi_f - phi_e): the net inflow of each tet (a gather, no scatter)."""
    return jnp.sum(conductance * (phi[neighbors] - phi[:, None]), axis=1)


def _pcg(matvec, b, diag, rtol, max_iter):
    """Jacobi-preconditioned CG from x0 = b / diag, stopping at ||r|| <= rtol ||b||."""
    x = b / diag
    r = b - matvec(x)
    z = r / diag
    p = z
    rz = jnp.vdot(r, z)
    bound = (rtol * jnp.linalg.norm(b)) ** 2

    def cond(carry):
        _, r, _, _, it = carry
        return (jnp.vdot(r, r) > bound) & (it < max_iter)

    def body(carry):
        x, r, p, rz, it = carry
        ap = matvec(p)
        pap = jnp.vdot(p, ap)
        alpha = rz / jnp.where(pap > 0, pap, 1.0)
        x = x + alpha * p
        r = r - alpha * ap
        z = r / diag
        rz_new = jnp.vdot(r, z)
        p = z + (rz_new / jnp.where(rz > 0, rz, 1.0)) * p
        return x, r, p, rz_new, it + 1

    x, *_ = jax.lax.while_loop(cond, body, (x, r, p, rz, 0))
    return x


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
    v0 = jnp.asarray(model.rest_volume, dtype)
    neighbors = jnp.asarray(model.neighbors)
    conductance = dt * diffusivity * jnp.asarray(model.neighbor_geometry, dtype)
    diag = v0 + jnp.sum(conductance, axis=1)

    def matvec(x):
        return v0 * x - _exchange(x, neighbors, conductance)

    def solve(mv, b):
        return _pcg(mv, b, diag, CG_RTOL[jnp.dtype(dtype)], CG_MAX_ITER)

    implicit = jax.lax.custom_linear_solve(matvec, v0 * phi, solve, symmetric=True)
    return phi + _exchange(implicit, neighbors, conductance) / v0
