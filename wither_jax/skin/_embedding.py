"""The skin as a surface embedded in the tet mesh: barycentric coordinates found once at rest.

The high-resolution surface (with its own UVs and topology) follows the flesh:
every skin vertex keeps the tet it lies in and its four barycentric
coordinates, so the deformed skin is one gather and a weighted sum per frame
(the tracking skin of Liu et al. 2012, without springs).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._errors import WitherInputError


@dataclass(frozen=True)
class SkinSurface:
    """A triangle surface with texture coordinates, in rest coordinates.

    Attributes:
        vertices: (V, 3) rest positions, metres. Vertices on a UV seam are
            duplicated (same position, different UV).
        faces: (F, 3) vertex ids, wound outward.
        uv: (V, 2) texture coordinates (v up, OpenGL convention); u may exceed
            1 on faces that cross a generated seam (textures repeat).
        source: where it came from (a path, or a description).
        generated_uv: True when the UVs were generated (spherical fallback).
    """

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    source: str
    generated_uv: bool = False

    @property
    def position_groups(self) -> np.ndarray:
        """(V,) id shared by vertices at the same position (seam duplicates)."""
        _, inverse = np.unique(np.round(self.vertices, 12), axis=0, return_inverse=True)
        return inverse.ravel()


@dataclass(frozen=True)
class SkinEmbedding:
    """Each skin vertex's tet and barycentric coordinates at rest.

    Attributes:
        tet: (V,) tet id of each vertex.
        bary: (V, 4) barycentric coordinates (sum 1; slightly negative entries
            mean a small, allowed extrapolation outside the tet mesh).
        n_clamped: vertices that lay farther outside than the tolerance and
            were clamped onto their nearest tet.
    """

    tet: np.ndarray
    bary: np.ndarray
    n_clamped: int = 0

    def deform(self, tets: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """Skin vertex positions for tet-node ``positions`` (N, 3) -> (V, 3)."""
        corners = np.asarray(positions)[np.asarray(tets)[self.tet]]  # (V, 4, 3)
        return np.einsum("vk,vkd->vd", self.bary, corners)

    def node_weights(self, tets: np.ndarray, n_nodes: int):
        """Sparse (V, N) matrix B with deformed skin = B @ node positions."""
        import scipy.sparse as sp

        rows = np.repeat(np.arange(len(self.tet)), 4)
        return sp.csr_matrix((self.bary.ravel(), (rows, np.asarray(tets)[self.tet].ravel())), shape=(len(self.tet), n_nodes))


def barycentric(nodes: np.ndarray, tets: np.ndarray, tet_ids: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Barycentric coordinates of ``points`` (..., 3) in tets ``tet_ids`` (...,) -> (..., 4)."""
    x = nodes[tets[tet_ids]]  # (..., 4, 3)
    edges = np.stack([x[..., 1, :] - x[..., 0, :], x[..., 2, :] - x[..., 0, :], x[..., 3, :] - x[..., 0, :]], axis=-1)
    lam = np.linalg.solve(edges, (points - x[..., 0, :])[..., None])[..., 0]
    return np.concatenate([1.0 - lam.sum(-1, keepdims=True), lam], axis=-1)


def embed_points(nodes, tets, points, *, tolerance: float = 0.5, k: int = 24) -> SkinEmbedding:
    """Find, once, the tet and barycentric coordinates of each point at rest.

    A point inside the mesh gets its containing tet. A point slightly outside
    (the high-res skin bulges past the tet boundary between its nodes) keeps
    the nearest tet's barycentrics unclamped, i.e. is extrapolated: exact at
    rest and under any affine deformation. Only points farther out than
    ``tolerance`` (the most negative barycentric allowed) are clamped.

    Arguments:
        nodes: (N, 3) rest node positions.
        tets: (T, 4) node ids.
        points: (V, 3) rest positions of the skin vertices.
        tolerance: largest allowed extrapolation, as the most negative
            barycentric coordinate (0.5: half a tet beyond its face).
        k: candidate tets per point (nearest by centroid).

    Returns:
        The `SkinEmbedding`.
    """
    from scipy.spatial import cKDTree

    nodes = np.asarray(nodes, np.float64)
    tets = np.asarray(tets)
    points = np.asarray(points, np.float64)
    k = min(k, len(tets))
    centroids = nodes[tets].mean(axis=1)
    _, cand = cKDTree(centroids).query(points, k=k)
    cand = cand.reshape(len(points), k)
    bary = barycentric(nodes, tets, cand, points[:, None, :])  # (V, k, 4)
    # The most-inside candidate: largest smallest coordinate (>= 0 means contained).
    best = np.argmax(bary.min(-1), axis=1)
    rows = np.arange(len(points))
    tet = cand[rows, best]
    b = bary[rows, best]
    outside = b.min(-1) < -tolerance
    if outside.any():
        clamped = np.clip(b[outside], 0.0, None)
        b[outside] = clamped / clamped.sum(-1, keepdims=True)
    return SkinEmbedding(tet=tet.astype(np.int32), bary=b, n_clamped=int(outside.sum()))


def load_surface_obj(path: str | Path) -> SkinSurface | None:
    """Read an OBJ skin with its UVs; None when the file has no texture coordinates.

    Raises:
        WitherInputError: the file is missing or not a readable triangle mesh.
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise WitherInputError(f"skin surface not found: {path}")
    try:
        mesh = trimesh.load(path, process=False, force="mesh")
    except Exception as e:  # trimesh raises many types for broken files
        raise WitherInputError(f"cannot read skin surface {path}: {e}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise WitherInputError(f"skin surface {path} holds no triangles")
    uv = getattr(mesh.visual, "uv", None)
    if uv is None or len(uv) != len(mesh.vertices):
        return None
    return SkinSurface(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64), np.asarray(uv, np.float64), str(path))


def spherical_uv_surface(rest_nodes: np.ndarray, boundary_faces: np.ndarray) -> tuple[SkinSurface, np.ndarray]:
    """The tet mesh's boundary with generated spherical UVs (the fallback skin).

    Faces that straddle the u = 0/1 seam get duplicated vertices with u + 1
    (textures repeat), so no face smears the whole texture across itself.

    Returns:
        ``(surface, node_of_vertex)``: the surface and, for each of its
        vertices, the tet-mesh node it sits on.
    """
    faces = np.asarray(boundary_faces)
    used, inverse = np.unique(faces, return_inverse=True)
    faces = inverse.reshape(-1, 3)
    verts = np.asarray(rest_nodes, np.float64)[used]
    d = verts - 0.5 * (verts.min(0) + verts.max(0))
    r = np.linalg.norm(d, axis=1) + 1e-30
    u = 0.5 + np.arctan2(d[:, 1], d[:, 0]) / (2 * np.pi)
    v = 0.5 + np.arcsin(np.clip(d[:, 2] / r, -1, 1)) / np.pi
    uv = np.stack([u, v], 1)
    node = used.copy()
    fu = u[faces]
    wrap = fu.max(1) - fu.min(1) > 0.5
    new_uv, new_node, n0 = [], [], len(verts)
    extra = {}
    for f in np.nonzero(wrap)[0]:
        for c in range(3):
            vid = faces[f, c]
            if u[vid] < 0.5:
                if vid not in extra:
                    extra[vid] = n0 + len(new_uv)
                    new_uv.append([u[vid] + 1.0, v[vid]])
                    new_node.append(used[vid])
                faces[f, c] = extra[vid]
    if new_uv:
        uv = np.concatenate([uv, np.asarray(new_uv)])
        node = np.concatenate([node, np.asarray(new_node)])
        verts = np.concatenate([verts, np.asarray(rest_nodes, np.float64)[np.asarray(new_node)]])
    return SkinSurface(verts, faces, uv, "tet-mesh boundary (spherical UVs)", generated_uv=True), node


def embed_nodes(tets: np.ndarray, node_of_vertex: np.ndarray, n_nodes: int) -> SkinEmbedding:
    """Exact embedding of vertices that sit on tet nodes (one-hot barycentrics)."""
    tets = np.asarray(tets)
    first_tet = np.full(n_nodes, -1, np.int64)
    corner = np.zeros(n_nodes, np.int64)
    # Any tet at the node will do; the last writer wins.
    first_tet[tets.ravel()] = np.repeat(np.arange(len(tets)), 4)
    corner[tets.ravel()] = np.tile(np.arange(4), len(tets))
    tet = first_tet[node_of_vertex]
    bary = np.zeros((len(node_of_vertex), 4))
    bary[np.arange(len(tet)), corner[node_of_vertex]] = 1.0
    return SkinEmbedding(tet=tet.astype(np.int32), bary=bary)


def fit_to_mesh(surface: SkinSurface, rest_nodes: np.ndarray, rel_tol: float = 0.03) -> SkinSurface | None:
    """The surface rescaled (about the origin) to match a rescaled run mesh; None if it does not match.

    `wither simulate --scale` and the embedded apple used for a fruit without its own mesh
    multiply the mesh coordinates by one factor; the OBJ on disk does not know.
    """
    ext_s = np.ptp(surface.vertices, axis=0)
    ext_m = np.ptp(np.asarray(rest_nodes), axis=0)
    ratios = ext_m / np.maximum(ext_s, 1e-30)
    factor = float(np.median(ratios))
    if not np.all(np.abs(ratios / factor - 1) < rel_tol):
        return None
    if abs(factor - 1.0) < rel_tol:
        factor = 1.0  # the tet mesh only approximates its surface: no rescale
    verts = surface.vertices * factor
    centre_s = 0.5 * (verts.min(0) + verts.max(0))
    centre_m = 0.5 * (np.asarray(rest_nodes).min(0) + np.asarray(rest_nodes).max(0))
    if np.linalg.norm(centre_s - centre_m) > rel_tol * ext_m.max():
        return None
    if factor == 1.0:
        return surface
    return SkinSurface(verts, surface.faces, surface.uv, surface.source, surface.generated_uv)
