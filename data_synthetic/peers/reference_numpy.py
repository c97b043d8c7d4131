"""Independent NumPy/SciPy reference of one wither-jax step (validation only).

Written from the step specification, not from the JAX core, so that the two
can check each other.  Everything is vectorised over tets; float64 throughout.

The step, for state (positions ``x`` (N,3), water fraction ``phi`` (T,)):

1. water loss on flesh tets with boundary faces (constant mode)::

       phi_e <- where(phi_e > phi_min,
                      max(phi_min, phi_e * prod_f (1 - k loss_multiplier_f dt)), phi_e)

2. backward-Euler finite-volume diffusion over face-adjacent flesh pairs::

       (diag(V0) + dt L) phi' = diag(V0) phi,   L = sum_pairs D A_ef / h_ef (e_e - e_f)(e_e - e_f)^T

   solved exactly (sparse LU, factorised once per rollout);
3. target volumes ``V* = V0 (1 - beta (1 - phi))`` (flesh), ``V0`` (core);
4. per-tet target node positions (``"thesis"`` or ``"shape"`` contraction; or,
   for ``"solve"``, the sparse least-squares fit of the targets' gradients);
5. every node moves to the mean of its tets' targets (simultaneous update;
   plain mean for ``"thesis"``, rest-volume-weighted mean for ``"shape"``).

Public functions: :func:`build_topology`, :func:`boundary_faces`,
:func:`signed_volumes`, :func:`water_loss`, :func:`diffusion_operator`,
:func:`reference_step`, :func:`reference_rollout`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

# Local faces of a tet (v0, v1, v2, v3), one per opposite vertex, ordered so
# that the normal (b - a) x (c - a) points outward for a positive tet.
LOCAL_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])


@dataclass(frozen=True)
class Topology:
    """Static mesh data of the reference (all NumPy, float64 / int64)."""

    nodes: np.ndarray  # (N, 3) rest positions X
    tets: np.ndarray  # (T, 4)
    material: np.ndarray  # (T,) 0 flesh, 1 core
    V0: np.ndarray  # (T,) rest signed volumes
    C0: np.ndarray  # (T, 3) rest centroids
    Dm_inv: np.ndarray  # (T, 3, 3) inverse rest edge matrices
    bfaces: np.ndarray  # (B, 3) boundary faces, outward oriented
    bface_tet: np.ndarray  # (B,) owning tet of each boundary face
    n_boundary: np.ndarray  # (T,) number of boundary faces per tet
    pairs: np.ndarray  # (P, 2) face-adjacent tet pairs (e < f not implied)
    pair_area: np.ndarray  # (P,) rest area of the shared triangle
    pair_dist: np.ndarray  # (P,) distance between the rest centroids


def signed_volumes(x: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """det([x1-x0, x2-x0, x3-x0]) / 6 per tet."""
    p = x[tets]
    e1, e2, e3 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
    return np.einsum("ij,ij->i", e1, np.cross(e2, e3)) / 6.0


def _edge_matrices(x: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """(T, 3, 3) with columns x1-x0, x2-x0, x3-x0."""
    p = x[tets]
    return np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]], axis=-1)


def _triangle_areas(x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    a, b, c = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def build_topology(nodes, tets, material=None) -> Topology:
    """Boundary faces and face adjacency by sorting the 4T face triples."""
    X = np.asarray(nodes, dtype=np.float64)
    tets = np.asarray(tets, dtype=np.int64)
    T = tets.shape[0]
    material = np.zeros(T, np.int64) if material is None else np.asarray(material, np.int64)

    faces = tets[:, LOCAL_FACES].reshape(-1, 3)  # (4T, 3), face i belongs to tet i // 4
    key = np.sort(faces, axis=1)
    order = np.lexsort((key[:, 2], key[:, 1], key[:, 0]))
    ks = key[order]
    eq_next = np.all(ks[1:] == ks[:-1], axis=1)  # row i equals row i+1
    if np.any(eq_next[1:] & eq_next[:-1]):
        raise ValueError("non-manifold mesh: a face is shared by more than two tets")
    first = np.flatnonzero(eq_next)  # shared faces: rows first, first + 1
    pairs = np.stack([order[first] // 4, order[first + 1] // 4], axis=1)

    shared = np.zeros(len(ks), bool)
    shared[first] = True
    shared[first + 1] = True
    bidx = np.sort(order[~shared])  # boundary faces, in tet order
    bfaces = faces[bidx]
    bface_tet = bidx // 4

    V0 = signed_volumes(X, tets)
    C0 = X[tets].mean(axis=1)
    return Topology(
        nodes=X,
        tets=tets,
        material=material,
        V0=V0,
        C0=C0,
        Dm_inv=np.linalg.inv(_edge_matrices(X, tets)),
        bfaces=bfaces,
        bface_tet=bface_tet,
        n_boundary=np.bincount(bface_tet, minlength=T),
        pairs=pairs,
        pair_area=_triangle_areas(X, key[order[first]]),
        pair_dist=np.linalg.norm(C0[pairs[:, 0]] - C0[pairs[:, 1]], axis=1),
    )


def boundary_faces(nodes, tets):
    """(faces (B,3) outward oriented, owner tet (B,)): the order ``loss_multiplier`` uses."""
    topo = build_topology(nodes, tets)
    return topo.bfaces, topo.bface_tet


def water_loss(topo: Topology, phi, *, k, dt, phi_min=0.1, loss_multiplier=None):
    """Step 1 (constant mode).  ``loss_multiplier`` is per boundary face, order of ``topo.bfaces``."""
    loss_multiplier = np.ones(len(topo.bface_tet)) if loss_multiplier is None else np.asarray(loss_multiplier, np.float64)
    factor = np.ones(len(phi))
    np.multiply.at(factor, topo.bface_tet, 1.0 - k * loss_multiplier * dt)
    flesh = topo.material == 0
    new = np.where(phi > phi_min, np.maximum(phi_min, phi * factor), phi)
    return np.where(flesh, new, phi)


def diffusion_operator(topo: Topology, *, D, dt) -> sp.csc_matrix:
    """diag(V0) + dt * L over flesh-flesh pairs (SPD, columns sum to V0)."""
    T = len(topo.V0)
    both_flesh = (topo.material[topo.pairs[:, 0]] == 0) & (topo.material[topo.pairs[:, 1]] == 0)
    p = topo.pairs[both_flesh]
    w = dt * D * topo.pair_area[both_flesh] / topo.pair_dist[both_flesh]
    e, f = p[:, 0], p[:, 1]
    rows = np.concatenate([e, f, e, f, np.arange(T)])
    cols = np.concatenate([e, f, f, e, np.arange(T)])
    vals = np.concatenate([w, w, -w, -w, topo.V0])
    return sp.csc_matrix((vals, (rows, cols)), shape=(T, T))


def _polar_rotation_svd(F: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(F)
    d = np.linalg.det(U @ Vt)
    U = U.copy()
    U[:, :, 2] *= d[:, None]  # U diag(1, 1, det(U V^T))
    return U @ Vt


def _shape_solve_move(topo: Topology, x, s):
    """The ``solve`` contraction's move u: minimise sum_t V0_t |F_t(x + u) - s_t R_t|^2
    (R_t from the SVD of F_t(x)) with sum_i m_i u_i = 0 (m: node share of the
    rest volume). Assembled sparse P1 stiffness, bordered system, direct solve."""
    F = _edge_matrices(x, topo.tets) @ topo.Dm_inv
    G = s[:, None, None] * _polar_rotation_svd(F)
    grad_n = np.concatenate([-topo.Dm_inv.sum(axis=1, keepdims=True), topo.Dm_inv], axis=1)  # (T, 4, 3)
    N = len(x)
    a = np.repeat(topo.tets, 4, axis=1).ravel()
    b = np.tile(topo.tets, (1, 4)).ravel()
    vals = (topo.V0[:, None, None] * np.einsum("tki,tli->tkl", grad_n, grad_n)).ravel()
    K = sp.csc_matrix((vals, (a, b)), shape=(N, N))
    rhs = np.zeros((N, 3))
    np.add.at(rhs, topo.tets.ravel(), np.einsum("tij,tkj->tki", topo.V0[:, None, None] * (G - F), grad_n).reshape(-1, 3))
    m = np.bincount(topo.tets.ravel(), weights=np.repeat(topo.V0 / 4.0, 4), minlength=N)
    bordered = sp.bmat([[K, sp.csc_matrix(m[:, None])], [sp.csc_matrix(m[None, :]), None]], format="csc")
    sol = spla.splu(bordered).solve(np.vstack([rhs, np.zeros((1, 3))]))
    return sol[:N]


def reference_step(topo: Topology, x, phi, *, k, D, beta=1.0, phi_min=0.1, dt,
                   contraction="shape", loss_multiplier=None, solve=None):
    """One step; returns (x_new, phi_new).  ``solve`` solves the diffusion system."""
    flesh = topo.material == 0
    # 1. water loss
    phi = water_loss(topo, phi, k=k, dt=dt, phi_min=phi_min, loss_multiplier=loss_multiplier)
    # 2. diffusion (backward Euler, exact)
    if D != 0.0:
        if solve is None:
            solve = spla.factorized(diffusion_operator(topo, D=D, dt=dt))
        phi = solve(topo.V0 * phi)
    # 3. target volumes
    Vstar = np.where(flesh, topo.V0 * (1.0 - beta * (1.0 - phi)), topo.V0)
    # 4. per-tet targets, kept as displacements d_ek = s_ek - x_ek (same
    #    arithmetic as the targets, but a tet that does not move gives exact zeros)
    p = x[topo.tets]  # (T, 4, 3)
    c = p.mean(axis=1)
    def rotated_rest(s):
        F = _edge_matrices(x, topo.tets) @ topo.Dm_inv
        R = _polar_rotation_svd(F)
        rest_rel = topo.nodes[topo.tets] - topo.C0[:, None, :]  # (T, 4, 3)
        return c[:, None, :] + s[:, None, None] * np.einsum("eij,ekj->eki", R, rest_rel)

    if contraction == "thesis":
        V = signed_volumes(x, topo.tets)
        # Spec, step 6: core tets target their rotated rest shape (scale 1) in both
        # contractions. An inverted tet (V <= 0) proposes no shrink, t = 1, as the
        # thesis's C++ skips tets that do not shrink (the bare formula would give a
        # negative t, a point reflection).
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(V > 0, np.cbrt(np.minimum(1.0, Vstar / V)), 1.0)
        disp = (t - 1.0)[:, None, None] * (p - c[:, None, :])  # s_ek = c + t (x_ek - c)
        if not flesh.all():
            disp = np.where(flesh[:, None, None], disp, rotated_rest(np.ones(len(V))) - p)
        w = np.ones(len(V))
    elif contraction == "shape":
        disp = rotated_rest(np.where(flesh, np.cbrt(Vstar / topo.V0), 1.0)) - p
        w = topo.V0
    elif contraction == "solve":
        return x + _shape_solve_move(topo, x, np.where(flesh, np.cbrt(Vstar / topo.V0), 1.0)), phi
    else:
        raise ValueError(f"unknown contraction {contraction!r}")
    # 5. node = weighted mean of its tets' targets = x_i + weighted mean of d_ek
    N = len(x)
    idx = topo.tets.ravel()
    wsum = np.bincount(idx, weights=np.repeat(w, 4), minlength=N)
    wd = (disp * w[:, None, None]).reshape(-1, 3)
    dsum = np.stack([np.bincount(idx, weights=wd[:, j], minlength=N) for j in range(3)], axis=1)
    used = wsum > 0  # nodes in no tet keep their position
    x_new = x.copy()
    x_new[used] += dsum[used] / wsum[used, None]
    return x_new, phi


def reference_rollout(nodes, tets, *, k, D, beta=1.0, phi_min=0.1, dt, n_steps,
                      contraction="shape", material=None, loss_multiplier=None, phi0=None):
    """Roll the reference out from rest (phi = 1 unless ``phi0``).

    Returns a dict of NumPy arrays: ``volume`` (n_steps+1,) total signed
    volume, ``water_fraction`` (n_steps+1,), ``inverted`` (n_steps+1,) count of
    tets with V <= 0, ``positions_final`` (N,3), ``phi_final`` (T,).  Row 0 is
    the rest state.  ``loss_multiplier`` is per boundary face in the order of
    :func:`boundary_faces`.
    """
    topo = build_topology(nodes, tets, material)
    flesh = topo.material == 0
    x = topo.nodes.copy()
    phi = np.ones(len(topo.V0)) if phi0 is None else np.asarray(phi0, np.float64).copy()
    solve = spla.factorized(diffusion_operator(topo, D=D, dt=dt)) if D != 0.0 else None
    Vf = topo.V0[flesh].sum()

    def observe(x, phi):
        V = signed_volumes(x, topo.tets)
        wf = (topo.V0[flesh] * phi[flesh]).sum() / Vf if Vf > 0 else np.nan
        return V.sum(), wf, int(np.count_nonzero(V <= 0))

    obs = [observe(x, phi)]
    for _ in range(n_steps):
        x, phi = reference_step(topo, x, phi, k=k, D=D, beta=beta, phi_min=phi_min, dt=dt,
                                contraction=contraction, loss_multiplier=loss_multiplier, solve=solve)
        obs.append(observe(x, phi))
    vol, wf, inv = (np.array(a) for a in zip(*obs))
    return {
        "volume": vol,
        "water_fraction": wf,
        "inverted": inv.astype(np.int64),
        "positions_final": x,
        "phi_final": phi,
    }
