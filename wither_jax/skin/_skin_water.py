"""Per-texel skin water: tet values carried onto the skin's vertices, then into UV space.

The UV layout never changes, so the rasterisation is done once per texture
size (`UVRaster`): every texel keeps the three vertices and weights of the UV
triangle over it. Baking a frame is then one gather and a weighted sum, and
texels outside every triangle copy their nearest covered texel (a dilation
that leaves no dark seams when the sampler filters across a chart border).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class UVRaster:
    """Which UV triangle (as 3 vertex ids and weights) lies under each texel.

    Attributes:
        size: texture side in texels.
        vertex_ids: (size*size, 3) int32 vertex ids per texel (row-major,
            row 0 at the top of the image, i.e. v = 1).
        weights: (size*size, 3) float32 barycentric weights.
        covered: (size, size) bool, texels whose centre lies in a triangle.
    """

    size: int
    vertex_ids: np.ndarray
    weights: np.ndarray
    covered: np.ndarray

    def bake(self, values: np.ndarray) -> np.ndarray:
        """Per-vertex values (V,) or (V, C) -> texture (size, size) or (size, size, C), float32."""
        values = np.asarray(values, np.float32)
        if values.ndim == 1:
            out = values[self.vertex_ids]  # (P, 3)
            out = np.einsum("pk,pk->p", out, self.weights)
            return out.reshape(self.size, self.size)
        out = np.einsum("pkc,pk->pc", values[self.vertex_ids], self.weights)
        return out.reshape(self.size, self.size, values.shape[1])


def rasterize_uv(uv: np.ndarray, faces: np.ndarray, size: int) -> UVRaster:
    """Rasterise the UV triangles of a surface into a ``size`` x ``size`` texel map.

    Arguments:
        uv: (V, 2) texture coordinates (v up); u beyond [0, 1] wraps around.
        faces: (F, 3) vertex ids.
        size: texture side in texels.

    Returns:
        The `UVRaster`.
    """
    from scipy.ndimage import distance_transform_edt

    uv = np.asarray(uv, np.float64)
    faces = np.asarray(faces)
    # Texel (row, col) has its centre at u = (col + .5) / size, v = 1 - (row + .5) / size.
    px = uv[:, 0] * size - 0.5
    py = (1.0 - uv[:, 1]) * size - 0.5
    face_id = np.full((size, size), -1, np.int64)
    wts = np.zeros((size, size, 3), np.float32)
    eps = 1e-9
    for f, (a, b, c) in enumerate(faces):
        xs = np.array([px[a], px[b], px[c]])
        ys = np.array([py[a], py[b], py[c]])
        den = (ys[1] - ys[2]) * (xs[0] - xs[2]) + (xs[2] - xs[1]) * (ys[0] - ys[2])
        if abs(den) < 1e-14:
            continue
        shifts = [0.0]
        if xs.max() > size - 0.5:
            shifts.append(-float(size))  # the part beyond u = 1 lands at the left edge
        for s in shifts:
            x0, x1 = max(int(np.ceil(xs.min() + s)), 0), min(int(np.floor(xs.max() + s)), size - 1)
            y0, y1 = max(int(np.ceil(ys.min())), 0), min(int(np.floor(ys.max())), size - 1)
            if x0 > x1 or y0 > y1:
                continue
            gx, gy = np.meshgrid(np.arange(x0, x1 + 1) - s, np.arange(y0, y1 + 1))
            l0 = ((ys[1] - ys[2]) * (gx - xs[2]) + (xs[2] - xs[1]) * (gy - ys[2])) / den
            l1 = ((ys[2] - ys[0]) * (gx - xs[2]) + (xs[0] - xs[2]) * (gy - ys[2])) / den
            l2 = 1.0 - l0 - l1
            inside = (l0 >= -eps) & (l1 >= -eps) & (l2 >= -eps)
            if not inside.any():
                continue
            rr, cc = np.nonzero(inside)
            face_id[y0 + rr, x0 + cc] = f
            wts[y0 + rr, x0 + cc] = np.stack([l0[inside], l1[inside], l2[inside]], 1)
    covered = face_id >= 0
    if not covered.any():
        raise ValueError("no UV triangle covers any texel")
    # Dilation: every uncovered texel takes its nearest covered texel's triangle and weights.
    _, (ri, ci) = distance_transform_edt(~covered, return_indices=True)
    face_id = face_id[ri, ci]
    wts = wts[ri, ci]
    vids = faces[face_id].astype(np.int32).reshape(-1, 3)
    return UVRaster(size, vids, np.ascontiguousarray(wts.reshape(-1, 3), np.float32), covered)


def tet_to_vertex_matrix(rest_nodes: np.ndarray, tets: np.ndarray, embedding) -> "object":
    """Sparse (V, T) matrix carrying per-tet values (water) onto skin vertices.

    Tet values are first averaged onto the tet nodes (weighted by rest
    volume), then interpolated with each vertex's barycentric coordinates, so
    the skin water varies smoothly instead of in tet-sized patches.

    Arguments:
        rest_nodes: (N, 3).
        tets: (T, 4).
        embedding: the skin's `SkinEmbedding`.

    Returns:
        ``scipy.sparse.csr_matrix`` W, vertex values = W @ tet values.
    """
    import scipy.sparse as sp

    return sp.csr_matrix(embedding.node_weights(tets, len(rest_nodes)) @ tet_to_node_matrix(rest_nodes, tets))


def tet_to_node_matrix(rest_nodes: np.ndarray, tets: np.ndarray) -> "object":
    """Sparse (N, T) matrix of the rest-volume-weighted mean of the tets at each node.

    Arguments:
        rest_nodes: (N, 3).
        tets: (T, 4).

    Returns:
        ``scipy.sparse.csr_matrix`` A, node values = A @ tet values (rows sum to 1; a node in no tet: 0).
    """
    import scipy.sparse as sp

    from .._topology import signed_volumes

    tets = np.asarray(tets)
    vol = np.abs(signed_volumes(np.asarray(rest_nodes, np.float64), tets))
    n = len(rest_nodes)
    a = sp.csr_matrix((np.repeat(vol, 4), (tets.ravel(), np.repeat(np.arange(len(tets)), 4))), shape=(n, len(tets)))
    return sp.csr_matrix(sp.diags(1.0 / np.maximum(np.asarray(a.sum(1)).ravel(), 1e-300)) @ a)
