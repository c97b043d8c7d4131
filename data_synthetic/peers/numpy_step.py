"""A fast vectorised NumPy step (float32 by default), the "NumPy" column of the benchmarks.

Same step as data_synthetic/peers/reference_numpy.py, arranged for speed rather than
clarity: everything that does not change between steps (per-tet water-loss
factor, diffusion matrix and its Jacobi preconditioner, node-averaging matrix)
is built once; the diffusion is solved by the same Jacobi-PCG as the Warp peer
(start from phi, stop at ||r||_2 <= 1e-6 ||b||_2 or 100 iterations).

    sim = NumpyStep(nodes, tets, k=1e-3, D=1e-9, dt=1.0, contraction="shape")
    sim.step()          # advances sim.x, sim.phi
"""

from __future__ import annotations


import numpy as np
import scipy.sparse as sp

from data_synthetic.peers.reference_numpy import build_topology, diffusion_operator, signed_volumes  # noqa: E402

CG_RTOL = 1e-6
CG_MAXITER = 100


def jacobi_pcg(A, inv_diag, b, x0, rtol=CG_RTOL, maxiter=CG_MAXITER):
    """Jacobi-preconditioned CG; returns (x, iterations)."""
    x = x0.copy()
    r = b - A @ x
    z = inv_diag * r
    p = z.copy()
    rz = r @ z
    tol2 = rtol**2 * (b @ b)
    it = 0
    while r @ r > tol2 and it < maxiter:
        Ap = A @ p
        alpha = rz / (p @ Ap)
        x += alpha * p
        r -= alpha * Ap
        z = inv_diag * r
        rz_new = r @ z
        p = z + (rz_new / rz) * p
        rz = rz_new
        it += 1
    return x, it


def record_rollout(sim, n_steps):
    """Step a peer (``step``, ``observe``, ``fields``) ``n_steps`` times, observing every
    state: the dict the tests compare (volume, water_fraction, inverted, final fields)."""
    obs = [sim.observe()]
    for _ in range(n_steps):
        sim.step()
        obs.append(sim.observe())
    vol, wf, inv = (np.array(a) for a in zip(*obs))
    x, phi = sim.fields()
    return {"volume": vol, "water_fraction": wf, "inverted": inv.astype(np.int64),
            "positions_final": x, "phi_final": phi}


class NumpyStep:
    def __init__(self, nodes, tets, *, k, D, dt, beta=1.0, phi_min=0.1, contraction="shape",
                 material=None, loss_multiplier=None, dtype=np.float32):
        if contraction not in ("shape", "thesis"):
            raise ValueError(f"unknown contraction {contraction!r}")
        topo = build_topology(nodes, tets, material)
        self.topo, self.contraction, self.dtype = topo, contraction, dtype
        self.beta, self.phi_min, self.D = dtype(beta), dtype(phi_min), float(D)
        T, N = len(topo.tets), len(topo.nodes)
        loss_multiplier = np.ones(len(topo.bface_tet)) if loss_multiplier is None else np.asarray(loss_multiplier, np.float64)
        factor = np.ones(T)
        np.multiply.at(factor, topo.bface_tet, 1.0 - k * loss_multiplier * dt)
        self.factor = factor.astype(dtype)
        self.flesh = topo.material == 0
        self.tets = topo.tets
        self.V0 = topo.V0.astype(dtype)
        self.X_rel = (topo.nodes[topo.tets] - topo.C0[:, None, :]).astype(dtype)  # (T,4,3)
        self.Dm_inv = topo.Dm_inv.astype(dtype)
        A = diffusion_operator(topo, D=D, dt=dt).tocsr().astype(dtype)
        self.A = A
        self.inv_diag = (1.0 / A.diagonal()).astype(dtype)
        w = topo.V0 if contraction == "shape" else np.ones(T)
        idx = topo.tets.ravel()
        wsum = np.bincount(idx, weights=np.repeat(w, 4), minlength=N)
        vals = np.repeat(w, 4) / wsum[idx]
        self.S = sp.csr_matrix((vals.astype(dtype), (idx, np.arange(4 * T))), shape=(N, 4 * T))
        self.x = topo.nodes.astype(dtype)
        self.phi = np.ones(T, dtype)
        self.last_cg_iters = 0

    def step(self):
        phi = self.phi
        phi = np.where(self.flesh & (phi > self.phi_min),
                       np.maximum(self.phi_min, phi * self.factor), phi)
        if self.D != 0.0:
            phi, self.last_cg_iters = jacobi_pcg(self.A, self.inv_diag, self.V0 * phi, phi)
        vstar_ratio = np.where(self.flesh, 1 - self.beta * (1 - phi), 1).astype(self.dtype)
        p = self.x[self.tets]
        c = p.mean(axis=1, keepdims=True)
        if self.contraction == "shape":
            Ds = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]], axis=-1)
            U, _, Vt = np.linalg.svd(Ds @ self.Dm_inv)
            d = np.linalg.det(U @ Vt)
            U[:, :, 2] *= d[:, None]
            R = U @ Vt
            s = np.cbrt(vstar_ratio)
            targets = c + s[:, None, None] * np.einsum("eij,ekj->eki", R, self.X_rel)
        else:
            V = signed_volumes(self.x, self.tets).astype(self.dtype)
            with np.errstate(divide="ignore"):
                t = np.cbrt(np.minimum(1, vstar_ratio * self.V0 / V))
            targets = c + t[:, None, None] * (p - c)
        self.x = self.S @ targets.reshape(-1, 3)
        self.phi = phi.astype(self.dtype)

    def observe(self):
        V = signed_volumes(self.x.astype(np.float64), self.tets)
        wf = (self.topo.V0[self.flesh] * self.phi[self.flesh]).sum() / self.topo.V0[self.flesh].sum()
        return V.sum(), wf, int(np.count_nonzero(V <= 0))

    def fields(self):
        """(positions, phi) of the current state, float64 NumPy."""
        return self.x.astype(np.float64), self.phi.astype(np.float64)

    def rollout(self, n_steps):
        return record_rollout(self, n_steps)
