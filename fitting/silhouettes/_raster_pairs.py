"""The soft rasteriser's per-(tile, face) terms and their hand-written derivatives.

The aggregations (contour, softras), their custom VJPs and the contour's custom JVP, and the
exact dense fallback for one tile; `fitting.silhouettes._raster` bins the pairs and sums them
(its docstring explains the aggregations and the conventions)."""

from __future__ import annotations


import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int



CUTOFF = 20.0  # truncate D below sigmoid(-20) ~ 2e-9
AGGREGATES = ("contour", "softras")
_COORD_CLAMP = 1e6  # pixels


# ---------------------------------------------------------------- per face


def _face_data(pix: Float[Array, "V 2"], depth: Float[Array, " V"], faces: Int[Array, "F 3"],
               znear, zfar, cull_backfaces: bool):
    """Per face: screen triangle (F, 6) as x0 y0 x1 y1 x2 y2, orientation (F,)
    (+1 clockwise on screen, -1 counter-clockwise, 0 degenerate), validity (F,)."""
    tri = pix[faces]  # (F, 3, 2)
    d = depth[faces]
    valid = jnp.all((d > znear) & (d < zfar), axis=1)
    e0 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    area2 = e0[:, 0] * e2[:, 1] - e0[:, 1] * e2[:, 0]  # > 0: clockwise with y down
    orient = jax.lax.stop_gradient(jnp.sign(area2))
    if cull_backfaces:
        valid = valid & (orient < 0)  # OpenGL front faces are counter-clockwise with y up
    return tri.reshape(-1, 6), orient, valid


def _pad_dummy(tri, orient, valid):
    # Index F: a far-away degenerate, invalid face, never inside nor within the cutoff.
    return (
        jnp.concatenate([tri, jnp.full((1, 6), -4 * _COORD_CLAMP, tri.dtype)]),
        jnp.concatenate([orient, jnp.zeros((1,), orient.dtype)]),
        jnp.concatenate([valid, jnp.zeros((1,), bool)]),
    )


# ---------------------------------------------------------- per face, pixel


def _edge_function(ax, ay, bx, by, px, py):
    """``(b - a) x (p - a)``, evaluated watertight: from the edge's endpoints in a canonical
    (lexicographic) order, then signed for the direction a -> b. The two faces sharing an
    edge traverse it in opposite directions and so get exactly opposite values, and a pixel
    centre lying on the edge (value 0 up to rounding) is inside at least one of them. (Each
    face's own ``(b - a) x (p - a)`` rounds differently: a pixel centre exactly on a shared
    edge -- e.g. on a spoke of a centred disc's triangle fan -- fell outside both, a hole.)"""
    swap = (ax > bx) | ((ax == bx) & (ay > by))
    x0, y0 = jnp.where(swap, bx, ax), jnp.where(swap, by, ay)
    x1, y1 = jnp.where(swap, ax, bx), jnp.where(swap, ay, by)
    c = (x1 - x0) * (py - y0) - (y1 - y0) * (px - x0)
    return jnp.where(swap, -c, c)


def _pair_geometry(tri, orient, px, py, with_distance: bool, span=None):
    """Per (face, pixel): inside flag and, per edge, (t, rx, ry, d2) of the
    closest point v_k + t e_k of edge k to the pixel (r = p - closest), t in [0, 1] or,
    with ``span`` (``[..., 3, 2]``, broadcasting like `tri`), in edge k's ``[lo, hi]``.

    `tri`/`orient` carry a face axis that broadcasts against the pixel arrays
    (callers pass `[T, K, 1]` against `[T, 1, P]`)."""
    vx = [tri[..., 0], tri[..., 2], tri[..., 4]]
    vy = [tri[..., 1], tri[..., 3], tri[..., 5]]
    inside = orient != 0  # degenerate triangles have no inside
    per_edge = []
    for k in range(3):
        ex, ey = vx[(k + 1) % 3] - vx[k], vy[(k + 1) % 3] - vy[k]
        qx, qy = px - vx[k], py - vy[k]
        inside = inside & (_edge_function(vx[k], vy[k], vx[(k + 1) % 3], vy[(k + 1) % 3], px, py) * orient >= 0)
        if with_distance:
            len2 = ex * ex + ey * ey
            ok = len2 > 0
            inv_len2 = jnp.where(ok, 1.0 / jnp.where(ok, len2, 1.0), 0.0)  # zero-length edge: t = 0
            lo, hi = (0.0, 1.0) if span is None else (span[..., k, 0], span[..., k, 1])
            t = jnp.clip((qx * ex + qy * ey) * inv_len2, lo, hi)
            rx, ry = qx - t * ex, qy - t * ey
            per_edge.append((t, rx, ry, rx * rx + ry * ry))
    return inside, per_edge


def _soft_terms(tri, orient, valid, px, py, sigma):
    """log(1 - D) per pair, plus what the backward pass reuses."""
    inside, per_edge = _pair_geometry(tri, orient, px, py, True)
    d2 = jnp.minimum(jnp.minimum(per_edge[0][3], per_edge[1][3]), per_edge[2][3])
    keep = valid & (inside | (d2 <= CUTOFF * sigma))
    s = jnp.where(inside, d2, -d2) / sigma
    return jnp.where(keep, -jax.nn.softplus(s), 0.0), (inside, per_edge, d2, keep, s)


def _soft_pairs_impl(tri: Float[Array, "Q 6"], orient: Float[Array, " Q"], valid: Bool[Array, " Q"],
                     px: Float[Array, "Q P"], py: Float[Array, "Q P"], tile_id: Int[Array, " Q"], n_tiles: int,
                     sigma) -> Float[Array, "T P"]:
    """Soft silhouette of every tile's pixels from a flat, tile-sorted list of
    (tile, face) pairs: per-pair log(1 - D) summed per tile (a segment sum)."""
    terms, _ = _soft_terms(tri[:, None, :], orient[:, None], valid[:, None], px, py, sigma)
    acc = jax.ops.segment_sum(terms, tile_id, num_segments=n_tiles, indices_are_sorted=True)
    return -jnp.expm1(acc)


_soft_pairs = jax.custom_vjp(_soft_pairs_impl, nondiff_argnums=(6,))


def _soft_pairs_fwd(tri, orient, valid, px, py, tile_id, n_tiles, sigma):
    out = _soft_pairs_impl(tri, orient, valid, px, py, tile_id, n_tiles, sigma)
    return out, (tri, orient, valid, px, py, tile_id, sigma, out)


def _soft_pairs_bwd(n_tiles, res, g):
    # Hand-written: XLA's autodiff of the (Q, P) expression graph is ~10x
    # slower than this single fused pass. Gradient w.r.t. the triangles only.
    tri, orient, valid, px, py, tile_id, sigma, out = res
    _, (inside, per_edge, d2, keep, s) = _soft_terms(tri[:, None, :], orient[:, None], valid[:, None], px, py, sigma)
    # dL/d(d2) = g * dS/dterm * dterm/ds * ds/dd2 = g (1 - S) sigmoid(s) (+-1/sigma)
    gs = (g * (1.0 - out))[tile_id]
    coef = jnp.where(keep, gs * jax.nn.sigmoid(s) * jnp.where(inside, 1.0, -1.0) / sigma, 0.0)
    dtri = _edge_gradients(tri, coef, per_edge, [e[3] for e in per_edge], d2)
    return dtri, None, None, None, None, None, None


def _edge_terms(coef, per_edge, d2k, d2) -> list:
    """Per pair and pixel, the gradient of ``coef * d2`` w.r.t. the screen triangle's
    (x0, y0, x1, y1, x2, y2), ``d2`` the smallest of the per-edge squared distances ``d2k``:
    six arrays of ``coef``'s shape."""
    # Envelope theorem: d(d2)/dv_k = -2 (1 - t) r, d(d2)/dv_{k+1} = -2 t r on the closest edge.
    closest = [d2k[0] == d2, None, None]
    closest[1] = ~closest[0] & (d2k[1] == d2)
    closest[2] = ~closest[0] & ~closest[1]
    gx, gy = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    for k in range(3):
        t, rx, ry, _ = per_edge[k]
        c = jnp.where(closest[k], -2.0 * coef, 0.0)
        cx, cy = c * rx, c * ry
        gx[k] = gx[k] + cx * (1.0 - t)
        gy[k] = gy[k] + cy * (1.0 - t)
        gx[(k + 1) % 3] = gx[(k + 1) % 3] + cx * t
        gy[(k + 1) % 3] = gy[(k + 1) % 3] + cy * t
    return [jnp.broadcast_to(a, coef.shape) for k in range(3) for a in (gx[k], gy[k])]


def _edge_gradients(tri, coef, per_edge, d2k, d2):
    """(Q, 6) gradient w.r.t. the screen triangles of sum(coef * d2) over each pair's pixels."""
    parts = _edge_terms(coef, per_edge, d2k, d2)
    # One variadic reduction: separate sums would each recompute the pair geometry.
    sums = jax.lax.reduce(parts, [jnp.zeros((), coef.dtype)] * 6,
                          lambda x, y: [a + b for a, b in zip(x, y)], (1,))
    return jnp.stack(sums, axis=-1).astype(tri.dtype)


_soft_pairs.defvjp(_soft_pairs_fwd, _soft_pairs_bwd)


def _contour_terms(tri, orient, valid, span, px, py):
    """Per pair: inside flag, squared distance to the face's nearest *outline* point
    (inf where it has none), and the per-edge geometry. ``span`` ``[..., 3, 2]``: the
    part ``[lo, hi]`` of each edge's parameter that is outline, ``lo > hi`` for none
    (`fitting.silhouettes._raster._visible_outline`)."""
    inside, per_edge = _pair_geometry(tri, orient, px, py, True, span)
    d2k = [jnp.where((span[..., k, 0] <= span[..., k, 1]) & valid, per_edge[k][3], jnp.inf) for k in range(3)]
    return inside & valid, jnp.minimum(jnp.minimum(d2k[0], d2k[1]), d2k[2]), d2k, per_edge


def _contour_value(ins, d2, sigma):
    """S = sigmoid(+-d^2 / sigma), exactly 0 / 1 beyond the cutoff."""
    far = d2 > CUTOFF * sigma
    s = jnp.where(ins, 1.0, -1.0) * jnp.where(far, CUTOFF * sigma, d2) / sigma
    return jnp.where(far, ins.astype(s.dtype), jax.nn.sigmoid(s))


def _contour_pairs_impl(tri, orient, valid, sil, px, py, tile_id, n_tiles: int, sigma):
    """Contour silhouette of every tile's pixels: the hard inside test (any face)
    and the distance to the nearest contour edge (segment max / min per tile)."""
    ins, d2, _, _ = _contour_terms(tri[:, None, :], orient[:, None], valid[:, None], sil[:, None, :, :], px, py)
    ins_t = jax.ops.segment_max(ins.astype(jnp.int32), tile_id, num_segments=n_tiles, indices_are_sorted=True) > 0
    d2_t = jax.ops.segment_min(d2, tile_id, num_segments=n_tiles, indices_are_sorted=True)
    return _contour_value(ins_t, d2_t, sigma), (ins_t, d2_t, d2)


def _contour_pairs_plain(tri, orient, valid, sil, px, py, tile_id, n_tiles, sigma):
    return _contour_pairs_impl(tri, orient, valid, sil, px, py, tile_id, n_tiles, sigma)[0]


_contour_pairs = jax.custom_vjp(_contour_pairs_plain, nondiff_argnums=(7,))
_contour_pairs_forward = jax.custom_jvp(_contour_pairs_plain, nondiff_argnums=(7,))


@_contour_pairs_forward.defjvp
def _contour_pairs_jvp(n_tiles, primals, tangents):
    # A pixel moves with the one pair holding its nearest contour edge: the derivative is that
    # pair's 6 screen coordinates' gradient (the envelope theorem, as `_edge_gradients`) dotted
    # with their tangents. Everything but the last gather and dot is primal, so under jacfwd it
    # is computed once, not per column (plain JAX's JVP carried every tangent through every
    # pair's geometry: pairs-per-pixel times the work). Ties (a vertex shared by two contour
    # edges, an edge seen from both its faces) move the pixel alike: the first pair is taken.
    tri, orient, valid, sil, px, py, tile_id, sigma = primals
    dtri = tangents[0]
    out, (ins_t, d2_t, d2) = _contour_pairs_impl(tri, orient, valid, sil, px, py, tile_id, n_tiles, sigma)
    live = d2_t <= CUTOFF * sigma
    dsd = jnp.where(live, out * (1.0 - out) * jnp.where(ins_t, 1.0, -1.0) / sigma, 0.0)  # dS/d(d2)
    # Near-equal, not equal: a recomputation in another fusion may differ in the last bit.
    near = d2 <= d2_t[tile_id] * (1.0 + 8 * jnp.finfo(d2.dtype).eps)
    last = tri.shape[0] - 1
    index = jnp.broadcast_to(jnp.arange(tri.shape[0], dtype=jnp.int32)[:, None], d2.shape)
    # (T, P) each pixel's winning pair, and (T,) a pair of each tile (for its pixels' centres);
    # a tile without pairs (empty segments give the integer maximum) has dS/d(d2) = 0.
    q = jnp.minimum(jax.ops.segment_min(jnp.where(near, index, last), tile_id, num_segments=n_tiles,
                                        indices_are_sorted=True), last)
    first = jnp.minimum(jax.ops.segment_min(index[:, 0], tile_id, num_segments=n_tiles, indices_are_sorted=True), last)
    pxw, pyw = px[first], py[first]
    _, d2w, d2kw, per_edge = _contour_terms(tri[q], orient[q], valid[q], sil[q], pxw, pyw)
    grad = jnp.stack(_edge_terms(dsd, per_edge, d2kw, d2w), axis=-1).astype(tri.dtype)  # (T, P, 6)
    return out, jnp.einsum("tpj,tpj->tp", grad, dtri[q])


def _contour_pairs_fwd(tri, orient, valid, sil, px, py, tile_id, n_tiles, sigma):
    out, (ins_t, d2_t, d2) = _contour_pairs_impl(tri, orient, valid, sil, px, py, tile_id, n_tiles, sigma)
    # The pairs' distances are kept, not recomputed: a recomputation in another
    # fusion may differ in the last bit and miss the equality with the minimum.
    return out, (tri, orient, valid, sil, px, py, tile_id, sigma, out, ins_t, d2_t, d2)


def _contour_pairs_bwd(n_tiles, res, g):
    # Only the pair(s) holding a pixel's nearest contour edge move it; ties (an
    # edge seen from both its faces without culling) share the gradient.
    tri, orient, valid, sil, px, py, tile_id, sigma, out, ins_t, d2_t, d2_fwd = res
    _, d2, d2k, per_edge = _contour_terms(tri[:, None, :], orient[:, None], valid[:, None], sil[:, None, :, :], px, py)
    live = d2_t <= CUTOFF * sigma
    dsd = jnp.where(live, g * out * (1.0 - out) * jnp.where(ins_t, 1.0, -1.0) / sigma, 0.0)  # dL/d(d2)
    hit = (d2_fwd == d2_t[tile_id]) & live[tile_id]
    ties = jax.ops.segment_sum(hit.astype(dsd.dtype), tile_id, num_segments=n_tiles, indices_are_sorted=True)
    coef = jnp.where(hit, (dsd / jnp.maximum(ties, 1.0))[tile_id], 0.0)
    return _edge_gradients(tri, coef, per_edge, d2k, d2), None, None, None, None, None, None, None


_contour_pairs.defvjp(_contour_pairs_fwd, _contour_pairs_bwd)


def _hard_pairs(tri, orient, valid, px, py, tile_id, n_tiles, sigma):
    inside, _ = _pair_geometry(tri[:, None, :], orient[:, None], px, py, False)
    hit = (inside & valid[:, None]).astype(jnp.int32)
    return jax.ops.segment_max(hit, tile_id, num_segments=n_tiles, indices_are_sorted=True) > 0


def _pair_function(hard: bool, forward: bool, aggregate: str):
    """The per-tile aggregation, as f(tri, orient, valid, sil, px, py, tile_id, n_tiles, sigma)."""
    if hard:
        return lambda t, o, v, sil, *rest: _hard_pairs(t, o, v, *rest)
    if aggregate == "contour":
        return _contour_pairs_forward if forward else _contour_pairs
    soft = _soft_pairs_impl if forward else _soft_pairs
    return lambda t, o, v, sil, *rest: soft(t, o, v, *rest)


def _dense_tile(tri, orient, valid, sil, px, py, sigma, fn):
    """Every face against the pixels of one tile (the exact fallback)."""
    n = tri.shape[0]
    tid = jnp.zeros((n,), jnp.int32)
    pxq, pyq = jnp.broadcast_to(px, (n, px.shape[0])), jnp.broadcast_to(py, (n, py.shape[0]))
    return fn(tri, orient, valid, sil, pxq, pyq, tid, 1, sigma)[0]


