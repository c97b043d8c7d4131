"""The contour silhouette's outline: which part of each contour edge lies on the boundary of the
projected union (`_visible_outline`), by probing the edges against every kept face through the
rasteriser's (tile, face) pairs (`_covered_tiled`) or all of them (`_covered_dense`);
`fitting.silhouettes._raster` uses the spans (its docstring says why)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._raster_pairs import _COORD_CLAMP, _hard_pairs, _pad_dummy, _pair_geometry


# Where a contour edge is probed for being outline: at the centres of OUTLINE_PROBES equal cells
# of its length, a hair (OUTLINE_PROBE_OFFSET px) off it on the side away from its face.
OUTLINE_PROBES = 8
OUTLINE_PROBE_OFFSET = 2e-3  # px: ~20 float32 ulps at 1000 px, far below any skin triangle's size
_PROBE_SLOTS = 32  # probes per tile per round of the tiled coverage test
_PROBE_BLOCK = 128  # probes per block of the dense coverage test
_FAR = -4 * _COORD_CLAMP


def _outline_probes(tri, orient, sil):
    """Probe points of the contour edges: (F, 3, K) x and y, and (F, 3) which edges are probed
    (contour edges of non-degenerate faces; a degenerate face's edges are also its
    non-degenerate neighbours' contour edges, and are probed from there)."""
    v = tri.reshape(-1, 3, 2)
    a, b, c = v, jnp.roll(v, -1, axis=1), jnp.roll(v, -2, axis=1)  # edge k: v_k -> v_k+1; v_k+2 opposite
    e = b - a
    n = jnp.stack([e[..., 1], -e[..., 0]], axis=-1)
    length = jnp.sqrt(jnp.sum(n * n, axis=-1))
    ok = sil & (orient[:, None] != 0) & (length > 0)
    # Away from the face: against the opposite vertex's side.
    side = jnp.sign(jnp.sum(n * (c - a), axis=-1))
    out = -side[..., None] * n / jnp.where(ok, length, 1.0)[..., None]
    t = (jnp.arange(OUTLINE_PROBES, dtype=tri.dtype) + 0.5) / OUTLINE_PROBES
    q = a[:, :, None, :] + t[:, None] * e[:, :, None, :] + OUTLINE_PROBE_OFFSET * out[:, :, None, :]
    return q[..., 0], q[..., 1], ok


def _covered_dense(tri, orient, valid, qx, qy, probe):
    """(S,) whether each probed point lies inside a valid face: every face against blocks of
    probes, the probed ones first, only as many blocks as there are probed points."""
    n_s = qx.shape[0]
    order = jnp.argsort(~probe, stable=True)
    n_probe = jnp.sum(probe)
    pad = (-n_s) % _PROBE_BLOCK + _PROBE_BLOCK
    sx = jnp.concatenate([qx[order], jnp.full((pad,), _FAR, qx.dtype)])
    sy = jnp.concatenate([qy[order], jnp.full((pad,), _FAR, qy.dtype)])

    def body(carry):
        b, cov = carry
        x = jax.lax.dynamic_slice(sx, (b * _PROBE_BLOCK,), (_PROBE_BLOCK,))
        y = jax.lax.dynamic_slice(sy, (b * _PROBE_BLOCK,), (_PROBE_BLOCK,))
        inside, _ = _pair_geometry(tri[:, None, :], orient[:, None], x[None, :], y[None, :], False)
        hit = jnp.any(inside & valid[:, None], axis=0)
        return b + 1, jax.lax.dynamic_update_slice(cov, hit, (b * _PROBE_BLOCK,))

    _, cov = jax.lax.while_loop(lambda c: c[0] * _PROBE_BLOCK < n_probe, body,
                                (jnp.int32(0), jnp.zeros(sx.shape, bool)))
    return jnp.zeros((n_s,), bool).at[order].set(cov[:n_s] & probe[order])


def _covered_tiled(tri, orient, valid, qx, qy, probe, tile_id, face_id, nty: int, ntx: int, tile: int):
    """`_covered_dense` through the (tile, face) pair list: each probe against its tile's faces.

    A probe belongs to the tile holding it; a face that holds it reaches that tile when the
    pair list was binned with a radius of at least 1/2 px (a tile is reached through its pixel
    centres, `_tile_ranges`). The probes are laid out ``_PROBE_SLOTS`` a tile and round after
    round until every tile's probes are done (most tiles have none: one or two rounds)."""
    n_tiles, n_s, m = nty * ntx, qx.shape[0], _PROBE_SLOTS
    inside_grid = probe & (qx >= 0) & (qx < ntx * tile) & (qy >= 0) & (qy < nty * tile)
    tx, ty = jnp.floor(qx / tile).astype(jnp.int32), jnp.floor(qy / tile).astype(jnp.int32)
    key = jnp.where(inside_grid, ty * ntx + tx, n_tiles)
    order = jnp.argsort(key, stable=True)
    ks = key[order]
    rank = jnp.arange(n_s, dtype=jnp.int32) - jnp.searchsorted(ks, ks, side="left").astype(jnp.int32)
    real = ks < n_tiles
    sx, sy = qx[order], qy[order]
    t, o, v = (a[face_id] for a in _pad_dummy(tri, orient, valid))
    n_rounds = jnp.max(jnp.where(real, rank, -1)) // m + 1

    def body(r, cov):
        now = real & (rank >= r * m) & (rank < (r + 1) * m)
        slot = jnp.where(now, ks * m + rank - r * m, n_tiles * m)
        gx = jnp.full((n_tiles * m + 1,), _FAR, qx.dtype).at[slot].set(sx)[:-1].reshape(n_tiles, m)
        gy = jnp.full((n_tiles * m + 1,), _FAR, qy.dtype).at[slot].set(sy)[:-1].reshape(n_tiles, m)
        hit = _hard_pairs(t, o, v, gx[tile_id], gy[tile_id], tile_id, n_tiles, None).reshape(-1)
        return cov | (now & jnp.concatenate([hit, jnp.zeros((1,), bool)])[slot])

    cov = jax.lax.fori_loop(0, n_rounds, body, jnp.zeros((n_s,), bool))
    # Probes outside the tile grid are not tested: taken as uncovered (outline).
    return jnp.zeros((n_s,), bool).at[order].set(cov)


def _contour_capacity(n_edges: int) -> int:
    """How many contour edges `_visible_outline` probes in its compact pass: an eighth of all
    edges, at least 1024 (a fruit's outline in one view has a few percent: 589 of 15360 edges
    of a 5k-face sphere; 324 of 6828 on the folded pear), rounded up to 256. More go the
    exact, slower way over every edge."""
    return int(min(n_edges, -(-max(1024, n_edges // 8) // 256) * 256))


def _visible_outline(tri, orient, valid, sil, covered_fn):
    """(F, 3, 2) the part of each contour edge that lies on the outline of the projected union,
    as a span ``[lo, hi]`` of its parameter (v_k + t e_k); ``lo > hi`` where none does, or
    the edge is no contour edge.

    A contour edge that other triangles hide -- a fold of a roughened skin seen edge-on,
    inside the silhouette -- is not outline, and counted as outline it dims the inside along
    it (S = 1/2 on the fold: -0.7 % of a thesis-contracted pear's area). Each edge is probed
    at the centres of `OUTLINE_PROBES` cells; the span is the hull of the cells whose probe no
    valid face covers (an edge partly hidden keeps only its seen part, to half a cell). The
    test is discrete and taken on stop_gradient'ed positions, as the binning is: S stays
    differentiable wherever the spans' cells do not change. Only the contour edges are probed
    (gathered into `_contour_capacity` slots; if there are more, every edge)."""
    tri, orient = jax.lax.stop_gradient((tri, orient))
    n_faces = tri.shape[0]
    n_edges = 3 * n_faces
    cap = _contour_capacity(n_edges)
    flat = sil.reshape(-1)

    def spans(face, edge, ok):
        """(E, 2) spans of the edges ``(face, edge)`` (``ok``: contour edges among them)."""
        t3 = tri.reshape(-1, 3, 2)[face]  # (E, 3, 2)
        rolled = jnp.stack([jnp.take_along_axis(t3, ((edge + j) % 3)[:, None, None], axis=1)[:, 0] for j in range(3)], 1)
        qx, qy, probed = _outline_probes(rolled.reshape(-1, 6), orient[face], jnp.stack(
            [ok, jnp.zeros_like(ok), jnp.zeros_like(ok)], axis=1))
        qx, qy, probed = qx[:, 0], qy[:, 0], probed[:, 0]  # (E, K): edge 0 of the rolled triangle
        k = qx.shape[-1]
        probe = jnp.broadcast_to(probed[:, None], qx.shape).reshape(-1)
        covered = covered_fn(tri, orient, valid, qx.reshape(-1), qy.reshape(-1), probe).reshape(qx.shape)
        seen = probed[:, None] & ~covered
        cell = jnp.arange(k, dtype=tri.dtype)
        lo = jnp.min(jnp.where(seen, cell, k), axis=-1) / k
        hi = (jnp.max(jnp.where(seen, cell, -1), axis=-1) + 1) / k
        return jnp.stack([jnp.where(lo < hi, lo, 1.0), jnp.where(lo < hi, hi, 0.0)], axis=-1)

    def compact():
        idx = jnp.nonzero(flat, size=cap, fill_value=n_edges)[0]
        ok = idx < n_edges
        safe = jnp.minimum(idx, n_edges - 1)
        out = spans(safe // 3, safe % 3, ok)
        base = jnp.broadcast_to(jnp.asarray(_NO_SPAN, tri.dtype), (n_edges + 1, 2))
        return base.at[idx].set(out)[:n_edges].reshape(n_faces, 3, 2)

    def every():
        e = jnp.arange(n_edges)
        return spans(e // 3, e % 3, flat).reshape(n_faces, 3, 2)

    if cap >= n_edges:
        return every()
    return jax.lax.cond(jnp.sum(flat) <= cap, compact, every)


_NO_SPAN = (1.0, 0.0)
