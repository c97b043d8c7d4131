"""The wither-jax step in NVIDIA Warp (CPU backend), a peer for validation and speed.

Same step as data_synthetic/peers/reference_numpy.py (written from the step spec, not from
the JAX core), in float32:

1. ``water_loss``   one thread per tet, product over its boundary faces;
2. diffusion        Jacobi-preconditioned CG, matrix-free over the
                    face-adjacency (up to 4 neighbour slots per tet) on
                    ``(diag(V0) + dt D L) phi' = diag(V0) phi``, started from
                    phi, stopped at ||r||_2 <= 1e-6 ||b||_2 or 100 iterations;
3.-4. ``targets_*`` one thread per tet: target volume, polar rotation from
                    ``wp.svd3`` (shape) or the thesis factor t_e, targets
                    scattered into node sums with ``wp.atomic_add``;
5. ``divide``       node = weighted sum / weight sum.

Usage::

    sim = WarpStep(nodes, tets, k=1e-3, D=1e-9, dt=1.0, contraction="shape")
    sim.step()                     # advances sim.x, sim.phi (warp arrays)
    out = sim.rollout(200)         # dict like reference_rollout (float64 copies)

Warp is an optional (bench) dependency; importing this module needs it.
"""

from __future__ import annotations


import numpy as np
import warp as wp

from data_synthetic.peers.reference_numpy import build_topology  # noqa: E402  (topology only, NumPy)
from data_synthetic.peers.numpy_step import record_rollout  # noqa: E402

wp.config.log_level = wp.LOG_WARNING  # no init banner / module-load lines
wp.config.enable_backward = False  # forward kernels only: faster compile
wp.init()

CG_RTOL = 1e-6
CG_MAXITER = 100


@wp.func
def _cbrt_signed(v: float):
    return wp.sign(v) * wp.pow(wp.abs(v), 1.0 / 3.0)


@wp.kernel
def water_loss(phi: wp.array(dtype=float), material: wp.array(dtype=int),
               tet_bface: wp.array2d(dtype=int), loss_multiplier: wp.array(dtype=float),
               k: float, dt: float, phi_min: float):
    e = wp.tid()
    if material[e] != 0:
        return
    f = float(1.0)
    for j in range(4):
        b = tet_bface[e, j]
        if b >= 0:
            f = f * (1.0 - k * loss_multiplier[b] * dt)
    p = phi[e]
    if p > phi_min:
        phi[e] = wp.max(phi_min, p * f)


@wp.kernel
def diff_matvec(p: wp.array(dtype=float), V0: wp.array(dtype=float),
                nbr: wp.array2d(dtype=int), wdt: wp.array2d(dtype=float),
                out: wp.array(dtype=float)):
    # out = (diag(V0) + dt D L) p; wdt = dt D A/h, zero unless both tets are flesh
    e = wp.tid()
    pe = p[e]
    acc = V0[e] * pe
    for j in range(4):
        f = nbr[e, j]
        if f >= 0:
            acc += wdt[e, j] * (pe - p[f])
    out[e] = acc


@wp.kernel
def pcg_init(b: wp.array(dtype=float), Ax: wp.array(dtype=float), inv_diag: wp.array(dtype=float),
             r: wp.array(dtype=float), z: wp.array(dtype=float), p: wp.array(dtype=float),
             rz: wp.array(dtype=float), bb: wp.array(dtype=float), rr: wp.array(dtype=float)):
    e = wp.tid()
    re = b[e] - Ax[e]
    ze = inv_diag[e] * re
    r[e] = re
    z[e] = ze
    p[e] = ze
    wp.atomic_add(rz, 0, re * ze)
    wp.atomic_add(bb, 0, b[e] * b[e])
    wp.atomic_add(rr, 0, re * re)


@wp.kernel
def dot(a: wp.array(dtype=float), b: wp.array(dtype=float), out: wp.array(dtype=float)):
    e = wp.tid()
    wp.atomic_add(out, 0, a[e] * b[e])


@wp.kernel
def pcg_update(alpha_num: wp.array(dtype=float), pAp: wp.array(dtype=float),
               p: wp.array(dtype=float), Ap: wp.array(dtype=float), inv_diag: wp.array(dtype=float),
               x: wp.array(dtype=float), r: wp.array(dtype=float), z: wp.array(dtype=float),
               rz_new: wp.array(dtype=float), rr: wp.array(dtype=float)):
    e = wp.tid()
    alpha = alpha_num[0] / pAp[0]
    x[e] = x[e] + alpha * p[e]
    re = r[e] - alpha * Ap[e]
    ze = inv_diag[e] * re
    r[e] = re
    z[e] = ze
    wp.atomic_add(rz_new, 0, re * ze)
    wp.atomic_add(rr, 0, re * re)


@wp.kernel
def pcg_direction(rz_new: wp.array(dtype=float), rz_old: wp.array(dtype=float),
                  z: wp.array(dtype=float), p: wp.array(dtype=float)):
    e = wp.tid()
    p[e] = z[e] + (rz_new[0] / rz_old[0]) * p[e]


@wp.kernel
def scale(a: wp.array(dtype=float), s: wp.array(dtype=float), out: wp.array(dtype=float)):
    e = wp.tid()
    out[e] = a[e] * s[e]


@wp.kernel
def targets_shape(x: wp.array(dtype=wp.vec3), tets: wp.array2d(dtype=int),
                  X: wp.array(dtype=wp.vec3), C0: wp.array(dtype=wp.vec3),
                  Dm_inv: wp.array(dtype=wp.mat33), V0: wp.array(dtype=float),
                  phi: wp.array(dtype=float), material: wp.array(dtype=int), beta: float,
                  acc: wp.array(dtype=wp.vec3)):
    e = wp.tid()
    i0 = tets[e, 0]
    i1 = tets[e, 1]
    i2 = tets[e, 2]
    i3 = tets[e, 3]
    x0 = x[i0]
    x1 = x[i1]
    x2 = x[i2]
    x3 = x[i3]
    F = wp.matrix_from_cols(x1 - x0, x2 - x0, x3 - x0) * Dm_inv[e]
    U = wp.mat33()
    sig = wp.vec3()
    V = wp.mat33()
    wp.svd3(F, U, sig, V)
    Vt = wp.transpose(V)
    d = wp.determinant(U * Vt)
    R = U * wp.diag(wp.vec3(1.0, 1.0, d)) * Vt
    s = float(1.0)
    if material[e] == 0:
        s = _cbrt_signed(1.0 - beta * (1.0 - phi[e]))  # V*/V0
    c = (x0 + x1 + x2 + x3) * 0.25
    sR = R * s
    w = V0[e]
    C = C0[e]
    wp.atomic_add(acc, i0, w * (c + sR * (X[i0] - C)))
    wp.atomic_add(acc, i1, w * (c + sR * (X[i1] - C)))
    wp.atomic_add(acc, i2, w * (c + sR * (X[i2] - C)))
    wp.atomic_add(acc, i3, w * (c + sR * (X[i3] - C)))


@wp.kernel
def targets_thesis(x: wp.array(dtype=wp.vec3), tets: wp.array2d(dtype=int),
                   V0: wp.array(dtype=float), phi: wp.array(dtype=float),
                   material: wp.array(dtype=int), beta: float, acc: wp.array(dtype=wp.vec3)):
    e = wp.tid()
    i0 = tets[e, 0]
    i1 = tets[e, 1]
    i2 = tets[e, 2]
    i3 = tets[e, 3]
    x0 = x[i0]
    x1 = x[i1]
    x2 = x[i2]
    x3 = x[i3]
    vol = wp.dot(x1 - x0, wp.cross(x2 - x0, x3 - x0)) / 6.0
    vstar = V0[e]
    if material[e] == 0:
        vstar = V0[e] * (1.0 - beta * (1.0 - phi[e]))
    ratio = float(1.0)
    if vol != 0.0:
        ratio = wp.min(1.0, vstar / vol)
    t = _cbrt_signed(ratio)
    c = (x0 + x1 + x2 + x3) * 0.25
    wp.atomic_add(acc, i0, c + t * (x0 - c))
    wp.atomic_add(acc, i1, c + t * (x1 - c))
    wp.atomic_add(acc, i2, c + t * (x2 - c))
    wp.atomic_add(acc, i3, c + t * (x3 - c))


@wp.kernel
def divide(acc: wp.array(dtype=wp.vec3), inv_w: wp.array(dtype=float), x: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    iw = inv_w[i]
    if iw > 0.0:
        x[i] = acc[i] * iw


@wp.kernel
def observe_kernel(x: wp.array(dtype=wp.vec3), tets: wp.array2d(dtype=int),
                   V0: wp.array(dtype=float), phi: wp.array(dtype=float),
                   material: wp.array(dtype=int), out: wp.array(dtype=float)):
    # out = [total volume, sum_flesh V0 phi, inverted count]
    e = wp.tid()
    x0 = x[tets[e, 0]]
    vol = wp.dot(x[tets[e, 1]] - x0, wp.cross(x[tets[e, 2]] - x0, x[tets[e, 3]] - x0)) / 6.0
    wp.atomic_add(out, 0, vol)
    if material[e] == 0:
        wp.atomic_add(out, 1, V0[e] * phi[e])
    if vol <= 0.0:
        wp.atomic_add(out, 2, 1.0)


class WarpStep:
    """State and static data of the Warp peer; :meth:`step` advances one dt."""

    def __init__(self, nodes, tets, *, k, D, dt, beta=1.0, phi_min=0.1, contraction="shape",
                 material=None, loss_multiplier=None, device="cpu"):
        if contraction not in ("shape", "thesis"):
            raise ValueError(f"unknown contraction {contraction!r}")
        topo = build_topology(nodes, tets, material)
        self.topo = topo
        self.contraction = contraction
        self.k, self.D, self.dt, self.beta, self.phi_min = (float(v) for v in (k, D, dt, beta, phi_min))
        self.device = device
        T, N = len(topo.tets), len(topo.nodes)
        self.n_tets, self.n_nodes = T, N
        dev = device
        f32 = np.float32

        def arr(a, dtype):
            return wp.array(a, dtype=dtype, device=dev)

        # boundary-face slots per tet
        tet_bface = -np.ones((T, 4), np.int32)
        order = np.argsort(topo.bface_tet, kind="stable")
        owners = topo.bface_tet[order]
        start = np.searchsorted(owners, np.arange(T))
        slot = np.arange(len(owners)) - start[owners]
        tet_bface[owners, slot] = order
        loss_multiplier = np.ones(len(topo.bface_tet)) if loss_multiplier is None else np.asarray(loss_multiplier, np.float64)

        # neighbour slots per tet (pairs in both directions), weights dt D A/h
        both_flesh = (topo.material[topo.pairs[:, 0]] == 0) & (topo.material[topo.pairs[:, 1]] == 0)
        w = np.where(both_flesh, self.dt * self.D * topo.pair_area / topo.pair_dist, 0.0)
        src = np.concatenate([topo.pairs[:, 0], topo.pairs[:, 1]])
        dst = np.concatenate([topo.pairs[:, 1], topo.pairs[:, 0]])
        ww = np.concatenate([w, w])
        order = np.argsort(src, kind="stable")
        src, dst, ww = src[order], dst[order], ww[order]
        start = np.searchsorted(src, np.arange(T))
        slot = np.arange(len(src)) - start[src]
        nbr = -np.ones((T, 4), np.int32)
        wdt = np.zeros((T, 4), f32)
        nbr[src, slot] = dst
        wdt[src, slot] = ww
        diag = topo.V0 + np.bincount(src, weights=ww, minlength=T)

        weight = topo.V0 if contraction == "shape" else np.ones(T)
        wsum = np.bincount(topo.tets.ravel(), weights=np.repeat(weight, 4), minlength=N)
        inv_w = np.where(wsum > 0, 1.0 / np.where(wsum > 0, wsum, 1.0), 0.0)

        self.tets = arr(topo.tets.astype(np.int32), int)
        self.X = arr(topo.nodes.astype(f32), wp.vec3)
        self.C0 = arr(topo.C0.astype(f32), wp.vec3)
        self.Dm_inv = arr(topo.Dm_inv.astype(f32), wp.mat33)
        self.V0 = arr(topo.V0.astype(f32), float)
        self.material = arr(topo.material.astype(np.int32), int)
        self.tet_bface = arr(tet_bface, int)
        self.loss_multiplier = arr(loss_multiplier.astype(f32), float)
        self.nbr = arr(nbr, int)
        self.wdt = arr(wdt, float)
        self.inv_diag = arr((1.0 / diag).astype(f32), float)
        self.inv_w = arr(inv_w.astype(f32), float)
        self.x = arr(topo.nodes.astype(f32), wp.vec3)
        self.phi = arr(np.ones(T, f32), float)
        self.acc = wp.zeros(N, dtype=wp.vec3, device=dev)
        # CG work arrays
        self._b, self._r, self._z, self._p, self._Ap = (wp.zeros(T, dtype=float, device=dev) for _ in range(5))
        self._scal = wp.zeros(5, dtype=float, device=dev)  # rz, bb, rr, pAp, rz_new
        self._obs = wp.zeros(3, dtype=float, device=dev)
        self.last_cg_iters = 0

    # -- diffusion -----------------------------------------------------------
    def _diffuse(self):
        T, dev = self.n_tets, self.device
        s = self._scal
        rz, bb, rr, pAp, rzn = (s[i:i + 1] for i in range(5))
        b, r, z, p, Ap, x = self._b, self._r, self._z, self._p, self._Ap, self.phi
        wp.launch(scale, T, inputs=[x, self.V0, b], device=dev)  # b = V0 phi
        wp.launch(diff_matvec, T, inputs=[x, self.V0, self.nbr, self.wdt, Ap], device=dev)
        s.zero_()
        wp.launch(pcg_init, T, inputs=[b, Ap, self.inv_diag, r, z, p, rz, bb, rr], device=dev)
        vals = s.numpy()
        tol2 = (CG_RTOL**2) * float(vals[1])
        it = 0
        while float(vals[2]) > tol2 and it < CG_MAXITER:
            wp.launch(diff_matvec, T, inputs=[p, self.V0, self.nbr, self.wdt, Ap], device=dev)
            pAp.zero_()
            rzn.zero_()
            rr.zero_()
            wp.launch(dot, T, inputs=[p, Ap, pAp], device=dev)
            wp.launch(pcg_update, T, inputs=[rz, pAp, p, Ap, self.inv_diag, x, r, z, rzn, rr], device=dev)
            wp.launch(pcg_direction, T, inputs=[rzn, rz, z, p], device=dev)
            wp.copy(rz, rzn)
            it += 1
            vals = s.numpy()
        self.last_cg_iters = it

    # -- one step ------------------------------------------------------------
    def step(self):
        T, N, dev = self.n_tets, self.n_nodes, self.device
        wp.launch(water_loss, T, inputs=[self.phi, self.material, self.tet_bface, self.loss_multiplier,
                                         self.k, self.dt, self.phi_min], device=dev)
        if self.D != 0.0:
            self._diffuse()
        self.acc.zero_()
        if self.contraction == "shape":
            wp.launch(targets_shape, T, inputs=[self.x, self.tets, self.X, self.C0, self.Dm_inv,
                                                self.V0, self.phi, self.material, self.beta,
                                                self.acc], device=dev)
        else:
            wp.launch(targets_thesis, T, inputs=[self.x, self.tets, self.V0, self.phi,
                                                 self.material, self.beta, self.acc], device=dev)
        wp.launch(divide, N, inputs=[self.acc, self.inv_w, self.x], device=dev)
        wp.synchronize_device(dev)

    def observe(self):
        """(total volume, water fraction, inverted count) of the current state."""
        self._obs.zero_()
        wp.launch(observe_kernel, self.n_tets, inputs=[self.x, self.tets, self.V0, self.phi,
                                                       self.material, self._obs], device=self.device)
        v, w, n = self._obs.numpy().astype(np.float64)
        Vf = self.topo.V0[self.topo.material == 0].sum()
        return v, w / Vf, int(round(n))

    def fields(self):
        """(positions, phi) of the current state, float64 NumPy."""
        return self.x.numpy().astype(np.float64), self.phi.numpy().astype(np.float64)

    def rollout(self, n_steps):
        return record_rollout(self, n_steps)
