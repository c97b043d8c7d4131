"""Quasi-static relaxation of the skin shell: the energy's minimiser, by L-BFGS (optimistix)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, Float

from ._energy import Foundation, ShellMaterial, ShellRest, shell_energy


class RelaxInfo(eqx.Module):
    """How one relaxation went.

    Attributes:
        steps: L-BFGS iterations taken.
        energy: final energy, J. energy_start: energy of the starting guess, J.
        force_residual: largest residual force on a vertex, relative to the
            force that displacing it by one skin thickness against the flesh
            would need (``|∂E/∂d_v| / (A_v h Ē_f k₀ / 2)``).
        converged: the solver's own stopping test passed (and no NaN).
    """

    steps: Array
    energy: Array
    energy_start: Array
    force_residual: Array
    converged: Array


def force_residual(rest: ShellRest, foundation: Foundation, material: ShellMaterial, d, rest_scale) -> Float[Array, ""]:
    """Largest per-vertex residual force, in units of the flesh's push-back on a one-``h`` dent."""
    g = jax.grad(lambda dd: shell_energy(rest, foundation, material, dd, rest_scale))(d)
    return relative_force(g, foundation, material)


def relative_force(g, foundation: Foundation, material: ShellMaterial) -> Float[Array, ""]:
    """The largest of the forces ``g`` (V, 3), N, in units of the flesh's push-back on a one-``h`` dent at each vertex."""
    return jnp.max(jnp.linalg.norm(g, axis=-1) / (foundation.push_back * material.thickness))


@eqx.filter_jit
def relax(rest: ShellRest, foundation: Foundation, material: ShellMaterial, d0, rest_scale, *, max_steps: int = 4000,
          rtol: float = 1e-7, atol: float = 1e-9, history: int = 10):
    """Minimise the shell energy over the skin's displacement from its anchors.

    Arguments:
        rest, foundation, material: the shell (see `shell_energy`).
        d0: (V, 3) starting displacement, m (warm start: the previous row's).
        rest_scale: (F,) rest-length factor of each face.
        max_steps: iteration cap.
        rtol, atol: optimistix's Cauchy tolerances on the unknowns (displacements
            in units of h) and on the energy (in units of the flesh's work on a
            one-h dent over the skin).
        history: L-BFGS history length.

    Returns:
        ``(d, info)``: the relaxed displacement (V, 3) and a `RelaxInfo`.
    """
    h = material.thickness
    # Energies in units of the flesh's work on a one-h dent over the whole skin: O(1) numbers.
    e_unit = 0.5 * h * h * jnp.sum(foundation.push_back)

    def to_d(y):
        return y * h

    def f(y, _):
        return shell_energy(rest, foundation, material, to_d(y), rest_scale) / e_unit

    y0 = d0 / h
    solver = optx.LBFGS(rtol=rtol, atol=atol, history_length=history)
    sol = optx.minimise(f, solver, y0, max_steps=max_steps, throw=False)
    y = sol.value
    finite = jnp.all(jnp.isfinite(y))
    d = jnp.where(finite, to_d(y), d0)
    e_end = shell_energy(rest, foundation, material, d, rest_scale)
    e_start = shell_energy(rest, foundation, material, d0, rest_scale)
    info = RelaxInfo(steps=sol.stats["num_steps"], energy=e_end, energy_start=e_start,
                     force_residual=force_residual(rest, foundation, material, d, rest_scale),
                     converged=(sol.result == optx.RESULTS.successful) & finite)
    return d, info


def relax_until_stationary(rest: ShellRest, foundation: Foundation, material: ShellMaterial, d0, rest_scale, *,
                           chunk: int = 100, min_steps: int = 300, max_steps: int = 4000, force_tol: float = 1e-3,
                           energy_rtol: float = 2.5e-6):
    """`relax` in chunks until the skin is in equilibrium or its energy stops falling.

    L-BFGS's own Cauchy test is rarely met by a buckled skin (its patterns
    coarsen along nearly flat valleys), so this stops, after ``min_steps``,
    once the largest residual force falls below ``force_tol`` (in units of the
    flesh's push-back on a one-h dent, see `RelaxInfo`), or a chunk of ``chunk``
    iterations lowers the energy by less than ``energy_rtol`` of its value, or
    at ``max_steps``. ``min_steps`` keeps a row that has just passed onset from
    stopping on its unbuckled state, whose forces are as small as its seed's.

    Returns:
        ``(d, info, steps)``: the displacement, the last chunk's `RelaxInfo`
        (``converged``: one of the two tests passed, with no NaN) and the total iterations.
    """
    d, steps, e_start = d0, 0, None
    while True:
        d, info = relax(rest, foundation, material, d, rest_scale, max_steps=chunk)
        steps += int(info.steps)
        e_start = float(info.energy_start) if e_start is None else e_start
        drop = float(info.energy_start) - float(info.energy)
        settled = float(info.force_residual) < force_tol or abs(drop) <= energy_rtol * abs(float(info.energy))
        finite = bool(jnp.all(jnp.isfinite(d)))
        if (settled and steps >= min_steps) or steps >= max_steps or not finite:
            info = eqx.tree_at(lambda i: (i.converged, i.energy_start), info,
                               (jnp.asarray(settled and finite), jnp.asarray(e_start)))
            return d, info, steps
