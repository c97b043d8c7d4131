"""Jacobi-preconditioned conjugate gradients, for the implicit solves of a step
(diffusion, the global shape solve). Used inside ``lax.custom_linear_solve`` so
that gradients come from the implicit-function theorem, not the iterations."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def pcg(matvec, b, x0, diag, rtol, max_iter, precond=None, return_iterations=False, r0=None):
    """Preconditioned CG for ``matvec(x) = b`` from ``x0`` (Jacobi unless ``precond``).

    Arguments:
        matvec: the symmetric positive definite operator (a function of an array
            shaped like ``b``).
        b: right-hand side.
        x0: first iterate (None: zero, and no operator application for the
            first residual).
        diag: the operator's diagonal (the preconditioner), shaped like ``b``;
            ignored when ``precond`` is given.
        rtol: stop at ``||r|| <= rtol ||b||``.
        max_iter: at most this many iterations.
        precond: a symmetric positive definite linear map approximating the
            operator's inverse (e.g. a multigrid V-cycle), instead of ``1/diag``.
        return_iterations: also return the number of iterations taken.
        r0: ``b - matvec(x0)`` when the caller has it (saves one operator application).

    Returns:
        The last iterate (and the iteration count with ``return_iterations``).
    """
    if x0 is None:
        x, r = jnp.zeros_like(b), b
    else:
        x, r = x0, (b - matvec(x0)) if r0 is None else r0
    if precond is None:
        inv_diag = 1.0 / diag
        precond = lambda v: v * inv_diag  # noqa: E731
    z = precond(r)
    p = z
    rz, rr = jnp.vdot(r, z), jnp.vdot(r, r)
    bound = (rtol * jnp.linalg.norm(b)) ** 2

    def cond(carry):
        *_, rr, it = carry
        # "not converged" rather than "residual large": a NaN residual keeps
        # iterating, so NaN inputs give a NaN result instead of a silent no-op.
        return jnp.logical_not(rr <= bound) & (it < max_iter)

    def body(carry):
        # |r|^2 is carried from the body rather than reduced in the condition:
        # on CPU each reduction of a 43k-vector is a kernel of its own (~12 us).
        x, r, p, rz, _, it = carry
        ap = matvec(p)
        pap = jnp.vdot(p, ap)
        alpha = rz / jnp.where(pap > 0, pap, 1.0)
        x = x + alpha * p
        r = r - alpha * ap
        z = precond(r)
        rz_new = jnp.vdot(r, z)
        p = z + (rz_new / jnp.where(rz > 0, rz, 1.0)) * p
        return x, r, p, rz_new, jnp.vdot(r, r), it + 1

    x, *_, it = jax.lax.while_loop(cond, body, (x, r, p, rz, rr, 0))
    return (x, it) if return_iterations else x
