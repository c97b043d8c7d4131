"""Differentiable silhouettes of a triangle mesh, tiled.

Two aggregations of the faces into a pixel value S(p), p a pixel centre:

* ``contour`` (default). With c(p) the distance (pixels) from p to the nearest
  point of the *outline* and sign +1 where p is inside any kept face, -1 elsewhere:

      S(p) = sigmoid(sign(p) * c(p)**2 / sigma)

  The outline is the seen part of the contour edges (an edge of a kept face whose
  neighbour across it is not kept or faces the other way): the part on the boundary
  of the projected union. A contour edge that other triangles hide -- a fold of a
  roughened skin seen edge-on -- lies inside the silhouette, and taken as outline it
  dims the inside along it (S = 1/2 on it: -0.7 % of a thesis-contracted pear's
  area at 160^2, -19 % of a sphere with 4 % radial noise). Each contour edge is
  probed at the centres of `OUTLINE_PROBES` equal cells, a hair off its outer
  side, against every kept face (through the same tile-face pairs); its outline is
  the span of the cells whose probe no face covers. With it, sum S is the exact
  projected area to <= 0.1 % on such surfaces (tests/test_outline.py), and S the
  formula with the exact distance to the union's boundary to 0.013.

  Its 0.5 level set *is* the hard silhouette, for every sigma, so a fit is not
  biased by the blur. (SoftRas's product below is not: near the outline
  several thin, nearly edge-on faces each add a little coverage, and at
  sigma = 0.5 px^2 its 0.5 level lies ~0.8 px outside the outline -- a 7 %
  larger area on a 50-px pear, which a silhouette fit turned into a 28 % error
  in Ks.) Interior edges and hidden contour edges do not enter, so S is not dimmed
  along them. The outline test is discrete, on stop_gradient'ed positions (as the
  binning): S is differentiable wherever the outline's cells do not change.
* ``softras``. Per face j, d_j(p) the distance from p to the projected
  triangle's boundary and sign_j +1 inside, -1 outside:

      D_j(p) = sigmoid(sign_j(p) * d_j(p)**2 / sigma)
      S(p)   = 1 - prod_j (1 - D_j(p)) = -expm1(sum_j log_sigmoid(-sign_j d_j**2 / sigma))

`log(1 - sigmoid(s)) = log_sigmoid(-s) = -softplus(s)` is finite for every s
(and so is its gradient), so neither the value nor the gradient can become NaN
or inf, even deep inside the mesh where S = 1 to machine precision.

Conventions (documented choices):

- `sigma` is in squared pixels. A face contributes nothing to a pixel farther
  than `sqrt(CUTOFF * sigma)` outside it (D < sigmoid(-CUTOFF) ~ 2e-9 there is
  truncated to exactly 0). The truncation is what makes tiling exact: the
  tiled silhouette equals the all-faces-times-all-pixels one up to rounding.
- Both front- and back-facing triangles are kept by default (the silhouette
  is the union of the projected triangles, independent of winding);
  `cull_backfaces=True` keeps only faces wound counter-clockwise as seen by
  the camera (OpenGL's front faces), which halves the work for a closed,
  outward-wound mesh and gives the same hard silhouette.
- Faces with any vertex in front of the near plane or beyond the far plane are
  ignored (not clipped): fit with the object wholly inside the frustum depth.
- Pixel coordinates are clamped to +-1e6 pixels so that nearly-at-the-eye-plane
  vertices cannot overflow float32.

Tiling: the image is cut into `tile_size`-square tiles; each call re-bins the
faces from the current (stop_gradient'ed) vertex positions into one flat list
of candidate (tile, face) pairs, sorted by tile, of static length `max_pairs`
(default `max_faces_per_tile * n_tiles`, padded with a dummy face); per-pair
terms are aggregated per tile with a sorted segment sum. Work is proportional
to the *total* number of pairs, not to n_tiles x the busiest tile's count.
Shapes are static, the function jits once per (face count, image size) and
faces may move between tiles during a fit. If the pairs overflow the list,
the result is still exact: a slower path (every face against every pixel, one
tile at a time, rematerialised in the backward pass so that reverse mode does
not keep its faces x pixels residuals) is taken instead, decided inside jit
with `lax.cond`. `tile_pairs` counts the pairs a mesh needs. (Under `vmap`
with a batched mesh the `cond` would evaluate both paths; loop instead.)
`autodiff="forward"` is for jvp/jacfwd: the contour aggregation's derivative is a
hand-written JVP (each pixel's winning pair's gradient, computed once, dotted with the
tangents), the softras one plain JAX.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from wither_jax import WitherInputError

from ._camera import Camera, project
from ._raster_outline import _NO_SPAN, _covered_dense, _covered_tiled, _visible_outline
from ._raster_pairs import _COORD_CLAMP, AGGREGATES, CUTOFF, _dense_tile, _face_data, _pad_dummy, _pair_function

# -------------------------------------------------------------- the tiling


def _tile_grid(width: int, height: int, tile: int, dtype):
    """Pixel centres per tile: (n_tiles, tile*tile) each, row-major tiles."""
    nty, ntx = -(-height // tile), -(-width // tile)
    ly, lx = np.meshgrid(np.arange(tile), np.arange(tile), indexing="ij")
    ty, tx = np.meshgrid(np.arange(nty), np.arange(ntx), indexing="ij")
    px = (tx.reshape(-1, 1) * tile + lx.reshape(1, -1) + 0.5).astype(dtype)
    py = (ty.reshape(-1, 1) * tile + ly.reshape(1, -1) + 0.5).astype(dtype)
    return nty, ntx, jnp.asarray(px), jnp.asarray(py)


def _tile_ranges(tri, valid, radius, nty: int, ntx: int, tile: int):
    """Per face, the tiles its (cutoff-grown) bounding box reaches: ``(x0, y0, w, h)``, the
    first tile column and row and how many (0 for an invalid face), all (F,) int32.

    A tile is reached when the box holds one of its pixel centres along each axis: its
    first centre (``k * tile + 0.5``) is at most the box's high end and its last
    (``tile - 1`` further) at least the low end. Both are counts over the tiles' sorted
    centres (`jnp.searchsorted`), the same comparisons as a (tiles, faces) test."""
    tri, radius = jax.lax.stop_gradient((tri, radius))
    xs, ys = tri[:, 0::2], tri[:, 1::2]
    lo = jnp.stack([xs.min(1), ys.min(1)]) - radius
    hi = jnp.stack([xs.max(1), ys.max(1)]) + radius
    first, count = [], []
    for axis, n in enumerate((ntx, nty)):
        c0 = jnp.arange(n) * tile + 0.5
        k0 = jnp.searchsorted(c0 + (tile - 1), lo[axis], side="left")  # tiles wholly below the box
        k1 = jnp.searchsorted(c0, hi[axis], side="right")  # tiles starting at or below its top
        first.append(k0.astype(jnp.int32))
        count.append(jnp.where(valid, jnp.maximum(k1 - k0, 0), 0).astype(jnp.int32))
    return first[0], first[1], count[0], count[1]


def _overlap(tri, valid, radius, nty: int, ntx: int, tile: int):
    """(n_tiles, F) whether a face reaches a tile (`_tile_ranges`, as a dense matrix)."""
    x0, y0, w, h = _tile_ranges(tri, valid, radius, nty, ntx, tile)
    tx, ty = jnp.arange(ntx)[:, None], jnp.arange(nty)[:, None]
    ox = (tx >= x0) & (tx < x0 + w)
    oy = (ty >= y0) & (ty < y0 + h)
    return (oy[:, None, :] & ox[None, :, :]).reshape(nty * ntx, -1)


def _bin_pairs(tri, valid, radius, nty: int, ntx: int, tile: int, max_pairs: int):
    """A flat list of candidate (tile, face) pairs, sorted by tile (stop_gradient'ed).

    Each face's pairs are its `_tile_ranges` rectangle, laid out face after face
    (slot ``j`` belongs to the face whose running count first exceeds ``j``), then
    stably sorted by tile: within a tile the faces stay in ascending order, so the
    per-tile aggregation is a sorted segment sum. Work is O(max_pairs log), not
    O(tiles x faces) (a dense overlap test and its `nonzero`: most of a 512^2
    silhouette's time, benchmarks/RESULTS.md). The list is padded to `max_pairs` with (last
    tile, dummy face F), which contributes nothing.
    Returns (tile_id, face_id, total pairs)."""
    x0, y0, w, h = _tile_ranges(tri, valid, radius, nty, ntx, tile)
    n_faces, n_tiles = w.shape[0], nty * ntx
    counts = w * h
    ends = jnp.cumsum(counts)
    slot = jnp.arange(max_pairs, dtype=jnp.int32)
    real = slot < ends[-1]
    face = jnp.minimum(jnp.searchsorted(ends, slot, side="right"), n_faces - 1).astype(jnp.int32)
    local = slot - (ends - counts)[face]
    width = jnp.maximum(w[face], 1)
    key = jnp.where(real, (y0[face] + local // width) * ntx + x0[face] + local % width, n_tiles)
    order = jnp.argsort(key, stable=True)
    tile_id = jnp.minimum(key[order], n_tiles - 1).astype(jnp.int32)
    face_id = jnp.where(real, face, n_faces)[order].astype(jnp.int32)
    return tile_id, face_id, ends[-1]


def _contour_edges(faces, adjacency, orient, valid):
    """(F, 3) whether edge k (v_k -> v_k+1) of a valid face is a *contour edge* of the mesh:
    no valid neighbour across it, or one facing the other way. (Whether it is seen, i.e.
    lies on the outline of the projected union, is `_visible_outline`'s question.)"""
    if adjacency is None:
        return jnp.zeros(faces.shape, bool)
    nb = jnp.maximum(adjacency, 0)
    across = (adjacency >= 0) & valid[nb] & (orient[nb] == orient[:, None])
    return valid[:, None] & ~across


def _bin_radius(sigma):
    """How far outside a face its (tile, face) pairs reach: the cutoff's distance, and at least
    1/2 px, so that a face holding a point also reaches the point's tile (`_covered_tiled`)."""
    return jnp.maximum(jnp.sqrt(CUTOFF * sigma), 0.5)


def _raster_impl(vertices, faces, adjacency, camera: Camera, sigma, *, capacity: int, tile: int,
                 cull_backfaces: bool, hard: bool, dense: bool, forward: bool = False, aggregate: str = "softras"):
    width, height = camera.width, camera.height
    pix, depth = project(camera, vertices)
    pix = jnp.clip(pix, -_COORD_CLAMP, _COORD_CLAMP)
    tri, orient, valid = _face_data(pix, depth, faces, camera.znear, camera.zfar, cull_backfaces)
    sil = _contour_edges(faces, adjacency, orient, valid)
    fn = _pair_function(hard, forward, aggregate)
    sigma = jnp.asarray(sigma, tri.dtype)
    radius = 0.0 if hard else _bin_radius(sigma)
    nty, ntx, px, py = _tile_grid(width, height, tile, tri.dtype)
    n_tiles = nty * ntx
    outline = aggregate == "contour" and not hard and adjacency is not None
    if not dense:
        tile_id, face_id, total = _bin_pairs(tri, valid, radius, nty, ntx, tile, capacity)
    if outline:  # the contour edges' seen spans (F, 3, 2)
        if dense:
            sil = _visible_outline(tri, orient, valid, sil, _covered_dense)
        else:
            tiled = functools.partial(_covered_tiled, tile_id=tile_id, face_id=face_id, nty=nty, ntx=ntx, tile=tile)
            sil = jax.lax.cond(total <= capacity, lambda: _visible_outline(tri, orient, valid, sil, tiled),
                               lambda: _visible_outline(tri, orient, valid, sil, _covered_dense))
    else:  # unused by the other aggregations
        sil = jnp.broadcast_to(jnp.asarray(_NO_SPAN, tri.dtype), (*sil.shape, 2))

    @jax.checkpoint
    def slow_impl(tri, orient, valid, sigma):
        # Every face against one tile at a time.
        one = lambda pxy: _dense_tile(tri, orient, valid, sil, pxy[0], pxy[1], sigma, fn)  # noqa: E731
        return jax.lax.map(one, (px, py))

    # Rematerialised: under reverse mode `cond` keeps the residuals of both
    # branches (zero-filled for the branch not taken), and the slow branch's
    # would be faces x pixels; checkpointed, they are only its inputs.
    slow = lambda _: slow_impl(tri, orient, valid, sigma)  # noqa: E731

    if dense:
        out = slow(None)
    else:

        def fast(_):
            t, o, v = (a[face_id] for a in _pad_dummy(tri, orient, valid))
            e = jnp.concatenate([sil, jnp.broadcast_to(jnp.asarray(_NO_SPAN, sil.dtype), (1, 3, 2))])[face_id]
            return fn(t, o, v, e, px[tile_id], py[tile_id], tile_id, n_tiles, sigma)

        out = jax.lax.cond(total <= capacity, fast, slow, None)
    img = out.reshape(nty, ntx, tile, tile).transpose(0, 2, 1, 3).reshape(nty * tile, ntx * tile)
    return img[:height, :width]


_raster_jit = jax.jit(_raster_impl, static_argnames=("capacity", "tile", "cull_backfaces", "hard", "dense", "forward",
                                                    "aggregate"))


def _pair_capacity(camera, tile, max_faces_per_tile, max_pairs):
    n_tiles = (-(-camera.height // tile)) * (-(-camera.width // tile))
    if max_pairs is None:
        return int(max_faces_per_tile) * n_tiles
    if isinstance(max_pairs, bool) or not isinstance(max_pairs, (int, np.integer)) or max_pairs < 1:
        raise WitherInputError(f"max_pairs must be a positive integer, got {max_pairs!r}")
    return int(max_pairs)


# ------------------------------------------------------------------ public


def _prepare(vertices, faces, camera, sigma, max_faces_per_tile, tile_size, hard):
    if not isinstance(camera, Camera):
        raise WitherInputError(f"camera must be a fitting Camera, got {type(camera).__name__}")
    for label, v in (("max_faces_per_tile", max_faces_per_tile), ("tile_size", tile_size)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise WitherInputError(f"{label} must be a positive integer, got {v!r}")
    vertices = jnp.asarray(vertices)
    faces = jnp.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise WitherInputError(f"vertices must have shape (V, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or not jnp.issubdtype(faces.dtype, jnp.integer):
        raise WitherInputError(f"faces must be an integer array of shape (F, 3), got {faces.dtype} {faces.shape}")
    if faces.shape[0] == 0:
        raise WitherInputError("faces is empty")
    if not isinstance(faces, jax.core.Tracer):
        f_np = np.asarray(faces)
        lo, hi = int(f_np.min()), int(f_np.max())
        if lo < 0 or hi >= vertices.shape[0]:
            raise WitherInputError(f"faces index vertices in [{lo}, {hi}] but there are {vertices.shape[0]} vertices")
    if not hard and not isinstance(sigma, jax.core.Tracer) and not float(sigma) > 0:
        raise WitherInputError(f"sigma must be > 0 (squared pixels), got {sigma!r}")
    # The name is static pytree data: drop it so differently named cameras share a compilation.
    camera = dataclasses.replace(camera, name="camera")
    return vertices, faces, camera


def soft_silhouette(
    vertices: Float[ArrayLike, "V 3"],
    faces: Int[ArrayLike, "F 3"],
    camera: Camera,
    *,
    sigma: float | Float[Array, ""] = 0.5,
    max_faces_per_tile: int = 64,
    tile_size: int = 8,
    cull_backfaces: bool = False,
    max_pairs: int | None = None,
    autodiff: str = "reverse",
    aggregate: str = "contour",
    adjacency: Int[ArrayLike, "F 3"] | None = None,
) -> Float[Array, "H W"]:
    """Soft silhouette of a mesh seen by `camera` (see the module doc for both aggregations).

    Arguments:
        vertices: world positions (V, 3); differentiable.
        faces: vertex indices (F, 3), integer.
        camera: a `Camera`; the image is (camera.height, camera.width).
        sigma: sharpness in squared pixels (smaller: sharper). The 0.5 level
            set tends to the hard silhouette as sigma -> 0.
        max_faces_per_tile: mean capacity per tile: the flat (tile, face)
            candidate list holds `max_faces_per_tile * n_tiles` pairs (speed
            only: overflow falls back to an exact but slow path). A value at
            least `tile_occupancy` always fits.
        tile_size: tile edge in pixels.
        cull_backfaces: drop faces that are clockwise on screen (see module doc).
        max_pairs: the pair list's length, overriding `max_faces_per_tile`
            (`tile_pairs` counts the pairs a mesh needs; add a margin).
        autodiff: ``"reverse"`` (hand-written VJP, for `jax.grad`) or
            ``"forward"`` (a custom JVP for ``contour``, plain JAX for ``softras``: for
            `jax.jvp` / `jax.jacfwd`; a custom-VJP function cannot be forward-differentiated).
        aggregate: ``"contour"`` (default: sigmoid of the signed squared
            distance to the silhouette's contour; its 0.5 level set is the
            hard silhouette) or ``"softras"`` (1 - prod(1 - D_j); fatter than
            the hard silhouette by up to ~1 px at sigma = 0.5).
        adjacency: `edge_adjacency(faces)`, for ``"contour"`` when ``faces``
            is traced (computed from ``faces`` otherwise).

    Returns:
        (H, W) array in [0, 1].
    """
    if autodiff not in ("reverse", "forward"):
        raise WitherInputError(f"autodiff must be 'reverse' or 'forward', got {autodiff!r}")
    if aggregate not in AGGREGATES:
        raise WitherInputError(f"aggregate must be one of {', '.join(AGGREGATES)}, got {aggregate!r}")
    vertices, faces, camera = _prepare(vertices, faces, camera, sigma, max_faces_per_tile, tile_size, False)
    adjacency = _adjacency_for(faces, adjacency) if aggregate == "contour" else None
    cap = _pair_capacity(camera, int(tile_size), max_faces_per_tile, max_pairs)
    return _raster_jit(vertices, faces, adjacency, camera, sigma, capacity=cap, tile=int(tile_size),
                       cull_backfaces=bool(cull_backfaces), hard=False, dense=False, forward=autodiff == "forward",
                       aggregate=aggregate)


def edge_adjacency(faces: Int[ArrayLike, "F 3"]) -> np.ndarray:
    """(F, 3) the face across edge k (v_k -> v_k+1) of every face, -1 where none
    (an open border, or an edge shared by more than two faces). NumPy."""
    f = np.asarray(faces, np.int64)
    if f.ndim != 2 or f.shape[1] != 3:
        raise WitherInputError(f"faces must have shape (F, 3), got {f.shape}")
    edges = np.stack([f, np.roll(f, -1, axis=1)], axis=-1).reshape(-1, 2)
    key = np.sort(edges, axis=1)
    order = np.lexsort(key.T[::-1])
    ks = key[order]
    new = np.r_[True, np.any(ks[1:] != ks[:-1], axis=1)]
    group = np.cumsum(new) - 1
    size = np.bincount(group)[group]
    out = np.full(len(edges), -1, np.int64)
    first = np.flatnonzero(new & (size == 2))
    a, b = order[first], order[first + 1]
    out[a], out[b] = b // 3, a // 3
    return out.reshape(-1, 3).astype(np.int32)


def _adjacency_for(faces, adjacency):
    if adjacency is not None:
        adjacency = jnp.asarray(adjacency, jnp.int32)
        if adjacency.shape != faces.shape:
            raise WitherInputError(f"adjacency must have the shape of faces {faces.shape}, got {adjacency.shape}")
        return adjacency
    if isinstance(faces, jax.core.Tracer):
        raise WitherInputError("aggregate='contour' with traced faces needs adjacency=edge_adjacency(faces)")
    return jnp.asarray(edge_adjacency(np.asarray(faces)))


def hard_silhouette(
    vertices: Float[ArrayLike, "V 3"],
    faces: Int[ArrayLike, "F 3"],
    camera: Camera,
    *,
    max_faces_per_tile: int = 64,
    tile_size: int = 8,
    cull_backfaces: bool = False,
    max_pairs: int | None = None,
) -> Bool[Array, "H W"]:
    """Binary silhouette: pixel centres inside any projected (valid) triangle.

    Arguments:
        vertices, faces, camera, max_faces_per_tile, tile_size, cull_backfaces, max_pairs:
            as in `soft_silhouette`.

    Returns:
        (H, W) boolean array (no gradient).
    """
    vertices, faces, camera = _prepare(vertices, faces, camera, 1.0, max_faces_per_tile, tile_size, True)
    cap = _pair_capacity(camera, int(tile_size), max_faces_per_tile, max_pairs)
    return _raster_jit(jax.lax.stop_gradient(vertices), faces, None, camera, 1.0, capacity=cap,
                       tile=int(tile_size), cull_backfaces=bool(cull_backfaces), hard=True, dense=False)


def _soft_silhouette_dense(vertices, faces, camera, *, sigma=0.5, cull_backfaces=False, hard=False, aggregate="contour"):
    """Reference: every face against every pixel (same formula, no binning)."""
    vertices, faces, camera = _prepare(vertices, faces, camera, sigma, 1, 8, hard)
    adjacency = _adjacency_for(faces, None) if aggregate == "contour" and not hard else None
    return _raster_jit(vertices, faces, adjacency, camera, sigma, capacity=1, tile=8,
                       cull_backfaces=bool(cull_backfaces), hard=hard, dense=True, aggregate=aggregate)


@functools.partial(jax.jit, static_argnames=("tile", "cull_backfaces"))
def _occupancy_impl(vertices, faces, camera, sigma, tile, cull_backfaces):
    pix, depth = project(camera, vertices)
    pix = jnp.clip(pix, -_COORD_CLAMP, _COORD_CLAMP)
    tri, _, valid = _face_data(pix, depth, faces, camera.znear, camera.zfar, cull_backfaces)
    nty, ntx, _, _ = _tile_grid(camera.width, camera.height, tile, tri.dtype)
    counts = jnp.sum(_overlap(tri, valid, _bin_radius(sigma), nty, ntx, tile), axis=1, dtype=jnp.int32)
    return jnp.max(counts), jnp.sum(counts)


def _tile_counts(vertices, faces, camera, sigma, tile_size, cull_backfaces) -> tuple[int, int]:
    """(busiest tile's face count, total (tile, face) pairs), computed outside jit."""
    vertices, faces, camera = _prepare(vertices, faces, camera, sigma, 1, tile_size, False)
    busiest, total = _occupancy_impl(vertices, faces, camera, sigma, int(tile_size), bool(cull_backfaces))
    return int(busiest), int(total)


def tile_occupancy(
    vertices: Float[ArrayLike, "V 3"],
    faces: Int[ArrayLike, "F 3"],
    camera: Camera,
    *,
    sigma: float = 0.5,
    tile_size: int = 8,
    cull_backfaces: bool = False,
) -> int:
    """Largest number of candidate faces in any tile (call outside jit).

    Arguments:
        vertices, faces, camera, sigma, tile_size, cull_backfaces: as in
            `soft_silhouette`.

    Returns:
        A `max_faces_per_tile` that keeps `soft_silhouette` on its fast path
        for these vertices (the pair list needs only `tile_pairs` entries;
        leave a margin if vertices will move).
    """
    return _tile_counts(vertices, faces, camera, sigma, tile_size, cull_backfaces)[0]


def pair_capacity(pairs: int, margin: float) -> int:
    """A `soft_silhouette` ``max_pairs`` for a mesh that needed ``pairs`` (`tile_pairs`) where it
    was counted: ``margin`` times as many plus 64, rounded up to a multiple of 256 (so that
    nearly equal counts share a compilation)."""
    return int(-(-int(pairs * margin + 64) // 256) * 256)


def tile_pairs(
    vertices: Float[ArrayLike, "V 3"],
    faces: Int[ArrayLike, "F 3"],
    camera: Camera,
    *,
    sigma: float = 0.5,
    tile_size: int = 8,
    cull_backfaces: bool = False,
) -> int:
    """Number of candidate (tile, face) pairs: the smallest `max_pairs` of the fast path (call outside jit)."""
    return _tile_counts(vertices, faces, camera, sigma, tile_size, cull_backfaces)[1]
