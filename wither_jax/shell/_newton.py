"""Newton's method for the skin shell: element Hessians in JAX, a sparse Cholesky or a Krylov solve per iteration.

Each element's Hessian comes from the element energies of `_energy` (the same
functions `shell_energy` sums): `jax.hessian` of a face's, and for a hinge the
chain rule through its energy's function of the dihedral angle, whose gradient and Hessian are in
closed form (`hinge_hessians`),
summed into a CSR matrix whose
pattern is built once per mesh (`HessianPattern`); the volume term's dense
rank-one part is applied by Sherman–Morrison. The direction solves that
matrix by CHOLMOD's supernodal Cholesky (through CVXOPT, its symbolic analysis
reused, `CholeskyFactor`); where the Hessian is indefinite, a Levenberg–Marquardt
shift H + μ K̄ I with the smallest μ that factorises. Where the previous
iteration's Hessian factorised unshifted, that factor first preconditions
conjugate gradients on the new system (an inexact Newton step; a factorisation
only where CG meets negative curvature or runs out of iterations, or where its
step finds no descent). The factor is the solver's one `CholeskyFactor`, so it
stays the preconditioner only until the next factorisation, which resets it.
A backtracking line search
on the energy (bounded by continuous collision detection when the skin has
`contact`) takes the step.

A relaxation is converged only when both hold: the largest vertex force is
below ``force_tol`` of the flesh's push-back on a one-``h`` dent, and the state
is stable: the lowest eigenvalue of the exact Hessian, found by shift-invert
Lanczos on its factor, is not below ``-stability_tol`` K̄. A force balance on a
saddle (the flat skin past onset) is pushed along that eigenvector and relaxed
again. (Per-element PSD projection, as in Teran et al. 2005, was measured and
not kept: benchmarks/RESULTS.md, "Skin shell: Newton against L-BFGS".)
"""

from __future__ import annotations

import functools
import math
import time
import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import ArpackNoConvergence

from .._errors import WitherInputError
from ._energy import (Foundation, ShellMaterial, ShellRest, dihedral_angle, dihedral_angle_derivatives,
                      face_corners, hinge_angle_energy,
                      hinge_corners, lame_h, membrane_element, shear_element, shell_energy)
from ._cholesky import CholeskyFactor, NotPositiveDefinite, RankOneUpdate, eigenvalue_near, preconditioned_cg
from ._relax import relative_force


@dataclass(frozen=True)
class NewtonSolver:
    """How a skin row is relaxed by projected Newton.

    Attributes:
        force_tol: the largest vertex force at a solution, in units of the flesh's
            push-back on a one-``h`` dent (`relative_force`).
        max_iterations: Newton iterations per relaxation (escapes included).
        max_step_h: the largest vertex move of one step, in skin thicknesses
            (pattern formation takes a few steps, not one blind jump).
        stability_tol: the lowest Hessian eigenvalue allowed at a solution, in
            units of the flesh's springs (K A_v, the unstressed skin's softest mode):
            above ``-stability_tol`` the state is stable.
        max_escapes: pushes off saddles per relaxation.
        escape_h: the push, as the largest vertex move, in skin thicknesses.
        chord_steps: after each Newton step, up to this many more steps with the same factor
            (each on the new gradient, kept only while it halves the force residual).
        krylov_iterations: where the last iteration's Hessian factorised unshifted, first solve this
            one's Newton system by conjugate gradients preconditioned by that factor, to a relative
            residual of min(0.1, force residual) (an inexact Newton step whose forcing term keeps the
            tail quadratic), in at most this many iterations; a factorisation only where that fails
            (negative curvature met, or the iterations spent). 0: factorise every iteration. A CG
            iteration costs a solve with the factor: a twentieth of a factorisation at 5k triangles, a
            tenth at 20k (the factor no longer in cache), so the budget is small (benchmarks/RESULTS.md).
        check_stability: compute the lowest eigenvalue at the solution (False:
            ``stable`` is reported as unknown, None, and the row cannot count as converged).
    """

    force_tol: float = 1e-4
    max_iterations: int = 500
    max_step_h: float = 1.0
    stability_tol: float = 1e-6
    max_escapes: int = 8
    escape_h: float = 0.25
    chord_steps: int = 4
    krylov_iterations: int = 8
    check_stability: bool = True

    def __post_init__(self):
        if not (self.force_tol > 0 and self.max_iterations >= 1 and self.max_step_h > 0 and self.stability_tol >= 0
                and self.max_escapes >= 0 and self.escape_h > 0 and self.chord_steps >= 0
                and self.krylov_iterations >= 0):
            raise WitherInputError(f"invalid Newton settings: {self}")


@dataclass
class NewtonInfo:
    """How one Newton relaxation went (plain Python numbers).

    Attributes:
        iterations: Newton iterations (each one factorisation, or one conjugate-gradient solve).
        energy, energy_start: final and starting energy, J.
        force_residual: the final largest relative vertex force (`relative_force`).
        lowest_eigenvalue: the true Hessian's lowest eigenvalue at the end, in units
            of the flesh's springs (K A_v); NaN if not computed.
        stable: lowest_eigenvalue >= -stability_tol (None: not checked).
        escapes: saddles left along their negative eigenvector.
        chord_steps: steps taken with an earlier iteration's factor (not counted in ``iterations``).
        converged: force_residual < force_tol and stable, with finite values.
        contact_pairs: barrier pairs active at the end (0 without contact).
        seconds: wall time.
        factor_seconds: of which sparse Cholesky (analysis and factorisation).
        factorisations: Cholesky factorisations tried (the shift search's failed ones included).
        krylov_solves: iterations whose step came from conjugate gradients on a lagged factor, not a factorisation.
        cg_iterations: conjugate-gradient iterations, those of solves that failed included.
        history: per step, Newton's and chord steps' alike, (force residual, shift μ, step length α, energy,
            the direction's largest vertex move in h) before it.
    """

    iterations: int
    energy: float
    energy_start: float
    force_residual: float
    lowest_eigenvalue: float
    stable: bool | None
    escapes: int
    converged: bool
    chord_steps: int = 0
    contact_pairs: int = 0
    seconds: float = 0.0
    factor_seconds: float = 0.0
    factorisations: int = 0
    krylov_solves: int = 0
    cg_iterations: int = 0
    history: list = dataclasses.field(default_factory=list)


class HessianPattern:
    """The fixed sparsity of the shell's Hessian on one mesh, and where each element entry goes.

    Built once per mesh (NumPy): DOF 3 v + c for vertex v, component c (ipctk's
    order). ``slot`` maps the flattened per-face (F, 9, 9), per-hinge (4, 4, 3, 3, H)
    (hinges last: `hinge_hessians`' layout) and per-vertex-diagonal (3 V) entries to the CSR data array.
    """

    def __init__(self, rest: ShellRest, n_vertices: int):
        faces = np.asarray(rest.faces, np.int64)
        hinges = np.asarray(rest.hinges, np.int64)
        comp = np.arange(3)
        face_dofs = (3 * faces[:, :, None] + comp).reshape(len(faces), 9)
        hinge_dofs = (3 * hinges[:, :, None] + comp).reshape(len(hinges), 12)
        diag = np.arange(3 * n_vertices)
        rows = np.concatenate([np.repeat(face_dofs, 9, axis=1).ravel(), np.repeat(hinge_dofs, 12, axis=1).ravel(), diag])
        cols = np.concatenate([np.tile(face_dofs, (1, 9)).ravel(), np.tile(hinge_dofs, (1, 12)).ravel(), diag])
        n = 3 * n_vertices
        keys, slot = np.unique(rows * n + cols, return_inverse=True)
        self.n = n
        self.nnz = len(keys)
        self.indices = (keys % n).astype(np.int32)
        self.indptr = np.searchsorted(keys // n, np.arange(n + 1)).astype(np.int32)
        slot = slot.reshape(-1)
        n_face, n_hinge = 81 * len(faces), 144 * len(hinges)
        slot[n_face:n_face + n_hinge] = (slot[n_face:n_face + n_hinge].reshape(len(hinges), 4, 3, 4, 3)
                                         .transpose(1, 3, 2, 4, 0).ravel())
        self.slot = jnp.asarray(slot.astype(np.int32))

    def matrix(self, data) -> sp.csr_matrix:
        """The CSR matrix of ``data`` (nnz,)."""
        return sp.csr_matrix((np.asarray(data, np.float64), self.indices, self.indptr), shape=(self.n, self.n))


@functools.partial(jax.jit, static_argnames=("nnz",))
def _derivatives(rest: ShellRest, foundation: Foundation, material: ShellMaterial, d, rest_scale, slot, *, nnz: int):
    """Energy, gradient (V, 3) and the exact Hessian's CSR data (element Hessians summed into the pattern's slots).

    The hinges' Gauss-Newton part B w ∇θ∇θᵀ alone would be 12x cheaper to build, but it is indefinite
    near wrinkled minima: every step then needs a shift and the tail converges linearly (measured:
    benchmarks/RESULTS.md, "Skin shell: Newton against L-BFGS"), so the Hessian is the exact one.
    """
    energy, grad = jax.value_and_grad(lambda dd: shell_energy(rest, foundation, material, dd, rest_scale))(d)
    lam = lame_h(material)

    def face_hessian(c, dd, inv_metric, area, scale, inv_metric_anchor, area_anchor, shear):
        hm = jax.hessian(lambda x: membrane_element(x, inv_metric, area, scale, lam))(c)
        hs = jax.hessian(lambda x: shear_element(x, inv_metric_anchor, area_anchor, shear))(dd)
        return (hm + hs).reshape(9, 9)

    bending = material.theory.bending_stiffness
    hf = jax.vmap(face_hessian)(face_corners(rest, foundation, d), d[rest.faces], rest.inv_metric, rest.area, rest_scale,
                                foundation.inv_metric, foundation.area, foundation.shear)
    hh = hinge_hessians(hinge_corners(rest, foundation, d), rest.hinge_weight, rest.rest_angle, bending)
    springs = jnp.repeat(foundation.winkler * foundation.vertex_area, 3)
    # The barrier keeps XLA from fusing the element Hessians into the scatter, a serial loop on CPU (measured at
    # 20k triangles: the scatter 172 ms fused against 11 ms alone); each part is scattered by itself (one
    # concatenation of them all was another copy of every entry).
    data = jnp.zeros(nnz, d.dtype)
    start = 0
    for part in jax.lax.optimization_barrier((hf.reshape(-1), hh.reshape(-1), springs)):
        data = data.at[slot[start:start + part.size]].add(part)
        start += part.size
    return energy, grad, data


def hinge_hessians(corners, weight, rest_angle, bending) -> jax.Array:
    """(4, 4, 3, 3, H) the Hessians of the hinges' bending energies (`hinge_angle_energy` of `dihedral_angle`)
    at ``corners`` (H, 4, 3), by the chain rule: e''(θ) ∇θ ∇θᵀ + e'(θ) ∇²θ. Entry [a, b, r, c, h] is
    ∂²E_h/∂x_{a,r}∂x_{b,c} for corners a, b of hinge h's [i, j, k, l] and components r, c.

    e' and e'' are `jax.grad` of the energy's own function of θ; ∇θ and ∇²θ are the dihedral angle's
    closed forms (`dihedral_angle_derivatives`, one pass for both), laid out structure-of-arrays
    and combined block by block into one array, corner blocks outermost (XLA's CPU concatenation of the
    blocks into a (12, 12, H) layout cost more than computing them); 3–4x faster than forward-mode
    passes through the gradient (benchmarks/RESULTS.md), and equal to `jax.hessian` of each hinge's
    energy (tests/test_shell_newton.py).
    """
    x = corners.reshape(-1, 12).T
    theta = jax.vmap(dihedral_angle)(corners)
    e1 = jax.vmap(jax.grad(hinge_angle_energy), (0, 0, 0, None))(theta, weight, rest_angle, bending)
    e2 = jax.vmap(jax.grad(jax.grad(hinge_angle_energy)), (0, 0, 0, None))(theta, weight, rest_angle, bending)
    g, blocks = dihedral_angle_derivatives(x)
    g = g.reshape(4, 3, -1)
    return jnp.stack([jnp.stack([e2 * (g[a][:, None] * g[b][None, :]) + e1 * blocks[a][b] for b in range(4)])
                      for a in range(4)])


@jax.jit
def _energy(rest, foundation, material, d, rest_scale):
    return shell_energy(rest, foundation, material, d, rest_scale)


@jax.jit
def _hinge_angles(rest, foundation, d):
    return jax.vmap(dihedral_angle)(hinge_corners(rest, foundation, d))


@jax.jit
def _energy_gradient(rest, foundation, material, d, rest_scale):
    return jax.grad(shell_energy, argnums=3)(rest, foundation, material, d, rest_scale)


def newton_relax(rest: ShellRest, foundation: Foundation, material: ShellMaterial, d0, rest_scale, pattern: HessianPattern,
                 solver: NewtonSolver = NewtonSolver(), contact=None, factor: CholeskyFactor | None = None,
                 start_positions=None, monitor=None):
    """Minimise the shell energy over the skin's displacement by Newton's method.

    Each iteration factorises the Hessian H (its sparse part; the volume term's
    rank-one part by Sherman–Morrison); where H is not positive definite
    it factorises H + μ K̄ I instead, with the smallest μ of a growing search
    (Levenberg-Marquardt's shift; K̄ the mean spring K A_v), so that directions
    of negative curvature get long steps rather than none. Steps are capped at
    ``max_step_h`` skin thicknesses per vertex and taken by Armijo backtracking
    (and no farther than continuous collision detection allows, with contact).
    Near a stable minimum μ = 0: pure Newton, quadratic convergence.

    At a force balance the lowest eigenvalue of H is found by shift-invert
    Lanczos on the last factor; a saddle (below ``-stability_tol``) is left
    along its eigenvector, to whichever side is lower, and relaxed again.

    Arguments:
        rest, foundation, material, rest_scale: the shell (see `shell_energy`), float64.
        d0: (V, 3) starting displacement, m (a warm start, or a seeded perturbation).
        pattern: the mesh's `HessianPattern`.
        solver: `NewtonSolver` settings.
        contact: a `SkinContact` (barrier and collision-free steps), or None.
        factor: a `CholeskyFactor` to reuse (its symbolic analysis) across rows.
        start_positions: (V, 3) where the skin was before this relaxation's anchors
            moved (with ``contact``): the skin then moves from there to ``anchors + d0``
            only as far as continuous collision detection allows, so a change of the
            flesh under it cannot carry it through itself.
        monitor: called as ``monitor(iterations, force_residual)`` at every iteration's start (a
            progress display), or None.

    Returns:
        ``(d (V, 3) NumPy, NewtonInfo)``.
    """
    if rest.area.dtype != jnp.float64:
        raise WitherInputError("the Newton shell solver needs float64 (jax_enable_x64)")
    t_start = time.perf_counter()
    factor = CholeskyFactor() if factor is None else factor
    factor_start, count_start = factor.seconds, factor.count
    h = float(material.thickness)
    unit = float(np.mean(np.asarray(foundation.winkler * foundation.vertex_area)))  # K̄: eigenvalues in these units
    d = np.asarray(d0, np.float64)
    v = d.shape[0]
    anchors = np.asarray(foundation.anchors)
    if contact is not None and start_positions is not None:
        x0 = np.asarray(start_positions, np.float64)
        free = contact.max_step(x0, anchors + d)
        if free < 1.0:
            d = x0 + 0.9 * free * (anchors + d - x0) - anchors
    eye = sp.identity(3 * v, format="csr")
    u = np.asarray(foundation.volume_weights, np.float64).reshape(-1)
    c_volume = float(foundation.volume_stiffness)  # the volume term's Hessian c u uᵀ (dense: not in the pattern)

    def full_operator(a):
        from scipy.sparse.linalg import LinearOperator

        return LinearOperator(a.shape, matvec=lambda x: a @ np.ravel(x) + c_volume * u * float(u @ np.ravel(x)),
                              dtype=np.float64)

    def total(dd):
        e = float(_energy(rest, foundation, material, jnp.asarray(dd), rest_scale))
        if contact is not None:
            e += contact.energy(anchors + dd)
        return e

    last_derivs = [None, None]  # (d, its derivatives): a failed inexact step factorises at the same d

    def derivs(dd):
        if last_derivs[0] is dd:
            return last_derivs[1]
        e, g, data = _derivatives(rest, foundation, material, jnp.asarray(dd), rest_scale, pattern.slot, nnz=pattern.nnz)
        e, g, a = float(e), np.asarray(g, np.float64).reshape(-1), pattern.matrix(data)
        if contact is not None:
            x = anchors + dd
            e += contact.energy(x)
            g = g + contact.gradient(x)
            a = (a + contact.hessian(x)).tocsr()
        last_derivs[:] = dd, (e, g, a)
        return e, g, a

    def gradient(dd):
        g = np.asarray(_energy_gradient(rest, foundation, material, jnp.asarray(dd), rest_scale), np.float64).reshape(-1)
        return g if contact is None else g + contact.gradient(anchors + dd)

    def residual(g):
        return float(relative_force(jnp.asarray(g.reshape(v, 3)), foundation, material))

    def factor_shifted(a, mu):
        """Factor a + μ K̄ I for the smallest μ tried of {0} (when μ < 1e-2) ∪ {μ_start · 4^k},
        μ_start = max(μ, 1e-2) (a failed factorisation costs as much as one that succeeds: the search starts
        near where shifts are needed, not at 1e-4); returns μ."""
        if mu < 1e-2:
            try:
                factor.factor(a)
                return 0.0
            except NotPositiveDefinite:
                pass
        mu = max(mu, 1e-2)
        while True:
            try:
                factor.factor(a + (mu * unit) * eye)
                return mu
            except NotPositiveDefinite:
                mu *= 4.0
                if mu > 1e12:
                    raise

    def hinge_angles(dd):
        return np.asarray(_hinge_angles(rest, foundation, jnp.asarray(dd)))

    accepted = [None, None]  # the last accepted trial and its hinge angles: the next search starts there

    def line_search(e, g, p, alpha):
        """Armijo backtracking along p from step alpha: (d, energy), or None.

        A trial that turns any hinge by more than a right angle is refused: that is a hinge
        folding through flat (θ = ±π, where the signed angle wraps round), which the bending
        energy's barrier at ±π cannot see from the far side.
        """
        if contact is not None:
            free = contact.max_step(anchors + d, anchors + d + alpha * p)
            alpha *= 1.0 if free >= 1.0 else 0.9 * free  # stop short of first contact
        slope = min(float(g @ p.reshape(-1)), 0.0)
        theta = accepted[1] if accepted[0] is d else hinge_angles(d)
        for _ in range(40):
            trial = d + alpha * p
            et = total(trial)
            if math.isfinite(et) and et <= e + 1e-4 * alpha * slope:
                theta_trial = hinge_angles(trial)
                if float(np.max(np.abs(theta_trial - theta))) <= 0.5 * math.pi:
                    accepted[:] = trial, theta_trial
                    return trial, et, alpha
            alpha *= 0.5
        return None

    e_start = total(d)
    history = []
    iterations = escapes = chords = krylov_solves = cg_iterations = 0
    lagged = None  # a factor to precondition the next Newton system with (`NewtonSolver.krylov_iterations`)
    mu = 0.0
    lowest, stable, finite = float("nan"), None, True
    while True:
        e, g, a = derivs(d)
        res = residual(g)
        if monitor is not None:
            monitor(iterations, res)
        if not (math.isfinite(e) and math.isfinite(res)):
            finite = False
            break
        if res < solver.force_tol:  # a force balance: is it stable?
            if not solver.check_stability:
                break
            lagged = None  # the factor is refactorised here
            try:
                mu = factor_shifted(a, 0.0)
                inverse = RankOneUpdate(factor, u, c_volume)
                lam, vec = eigenvalue_near(full_operator(a), inverse, -mu * unit)
            except (NotPositiveDefinite, ArpackNoConvergence):
                stable = None  # stability unknown: not converged
                break
            lowest = lam / unit
            stable = bool(lowest >= -solver.stability_tol)
            if stable or escapes >= solver.max_escapes:
                break
            # A saddle: leave it along its negative eigenvector, to whichever side is lower.
            vec = vec.reshape(v, 3) * (solver.escape_h * h / np.max(np.linalg.norm(vec.reshape(v, 3), axis=1)))
            pushes = [r for r in (line_search(e, g, s * vec, 1.0) for s in (1.0, -1.0)) if r is not None]
            if not pushes:
                break
            d = min(pushes, key=lambda r: r[1])[0]
            escapes += 1
            stable = None
            continue
        if iterations >= solver.max_iterations:
            break
        krylov_step = None
        if lagged is not None:  # the last factor (of an unshifted Hessian) as the preconditioner
            krylov_step, k = preconditioned_cg(full_operator(a), -g, lagged, min(0.1, res), solver.krylov_iterations)
            cg_iterations += k
        if krylov_step is None:
            try:
                mu = factor_shifted(a, mu / 8.0)
            except NotPositiveDefinite:  # no shift up to 1e12 K̄ factorises: give up, unconverged
                break
            inverse = RankOneUpdate(factor, u, c_volume)
            lagged = inverse if mu == 0.0 and solver.krylov_iterations else None
        else:
            krylov_solves += 1
        iterations += 1
        stuck = False
        for chord in range(solver.chord_steps + 1 if krylov_step is None else 1):
            # chord > 0: the same factor again, on the new gradient (Shamanskii's lagged Newton), while
            # each such step at least halves the force residual: a gradient and a solve instead of a
            # Hessian and a factorisation.
            if chord:
                g = gradient(d)
                res_chord = residual(g)
                if not (math.isfinite(res_chord) and solver.force_tol <= res_chord <= 0.5 * res):
                    break
                res = res_chord
                chords += 1
            p = (-inverse.solve(g) if krylov_step is None else krylov_step).reshape(v, 3)
            alpha = min(1.0, solver.max_step_h * h / max(float(np.max(np.linalg.norm(p, axis=1))), 1e-300))
            step = line_search(e, g, p, alpha)
            history.append((res, mu, step[2] if step is not None else 0.0, e,
                            float(np.max(np.linalg.norm(p, axis=1))) / h))
            if step is None:
                stuck = not chord and krylov_step is None  # an inexact step that fails: factorise instead
                lagged = None
                break
            d, e = step[0], step[1]
        if stuck:
            break  # no descent at machine precision: the residual decides convergence below
    e_end = total(d)
    res_end = residual(gradient(d)) if finite else float("inf")
    finite = finite and bool(np.all(np.isfinite(d)))
    converged = bool(finite and res_end < solver.force_tol and stable is True)
    info = NewtonInfo(iterations=iterations, energy=e_end, energy_start=e_start, force_residual=res_end,
                      lowest_eigenvalue=lowest, stable=stable, escapes=escapes, converged=converged, chord_steps=chords,
                      contact_pairs=contact.active_pairs(anchors + d) if contact is not None else 0,
                      seconds=time.perf_counter() - t_start, factor_seconds=factor.seconds - factor_start,
                      factorisations=factor.count - count_start, krylov_solves=krylov_solves,
                      cg_iterations=cg_iterations,
                      history=history)
    return d, info
