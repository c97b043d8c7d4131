"""The static model: a tetrahedral mesh's topology and rest geometry, in NumPy.

Everything here is computed once, outside jit, and never traced (as MuJoCo MJX
keeps its ``Model`` apart from the dynamic ``Data``). A `Model` hashes by the
content of its arrays, so it can be a static argument of ``jax.jit`` /
``eqx.filter_jit`` and two equal meshes share one compilation.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import typing

import numpy as np
from jaxtyping import Float64, Int8, Int32

from ._errors import WitherInputError

FLESH = 0
CORE = 1

# Faces of a positively oriented tet (0,1,2,3), wound so their normals point
# away from the opposite vertex.
_TET_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])


def signed_volumes(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """``(T,)`` signed volumes det([x1-x0, x2-x0, x3-x0]) / 6 of every tet (NumPy); positive when
    (x1-x0, x2-x0, x3-x0) is right-handed."""
    x = nodes[tets]
    return np.einsum("ti,ti->t", np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), x[:, 3] - x[:, 0]) / 6.0


def face_table(tets: np.ndarray):
    """Skin triangles and face-adjacent tet pairs of a tet mesh.

    Every tet face is keyed by its sorted node triple: skin faces occur once,
    interior faces twice (a third occurrence means a non-manifold mesh).

    Arguments:
        tets: (T, 4) node ids, positively oriented.

    Returns:
        ``(boundary_faces (F, 3) wound outward, face_owner (F,), pair_a (P,),
        pair_b (P,), shared_faces (P, 3))``.
    """
    faces = tets[:, _TET_FACES].reshape(-1, 3)
    owner = np.repeat(np.arange(len(tets)), 4)
    key = np.sort(faces, axis=1)
    order = np.lexsort(key.T[::-1])
    key_sorted = key[order]
    new = np.r_[True, np.any(key_sorted[1:] != key_sorted[:-1], axis=1)]
    counts = np.bincount(np.cumsum(new) - 1)
    if counts.max() > 2:
        raise WitherInputError("the tet mesh is not manifold: a triangle is shared by more than two tets")
    start = np.flatnonzero(new)
    boundary = order[start[counts == 1]]
    double = start[counts == 2]
    return faces[boundary], owner[boundary], owner[order[double]], owner[order[double + 1]], faces[order[double]]


@dataclasses.dataclass(frozen=True, eq=False, repr=False, kw_only=True)
class Model:
    """Static topology and rest geometry of a fruit's tetrahedral mesh.

    Build it with `Model.from_arrays`. Every field is declared below with its
    dtype and shape (N nodes, T tets, F skin triangles); all are read-only,
    C-contiguous NumPy arrays, and the model itself is frozen. Equality and the
    hash are by content (`digest`), so a `Model` is a static argument of
    ``jax.jit`` / ``eqx.filter_jit`` and equal meshes share one compilation.

    Attributes:
        rest_nodes: (N, 3) rest positions, metres.
        tets: (T, 4) node ids, positively oriented.
        material: (T,) 0 flesh, 1 core (loses no water, keeps its rest shape).
        rest_volume: (T,) rest volumes, m^3.
        rest_offsets: (T, 4, 3) rest node positions minus the rest centroid.
        rest_edges_inv: (T, 3, 3) inverse of the rest edge matrix [X1-X0, X2-X0, X3-X0].
        boundary_faces: (F, 3) skin triangles, wound outward.
        face_owner: (F,) the tet each skin triangle belongs to.
        neighbors: (T, 4) face-adjacent flesh tets of each tet (itself where none).
        neighbor_geometry: (T, 4) A/h towards each neighbour (shared-face area over
            the distance of the rest centroids; 0 where none).
        corner_volume_weight: (T, 4) V0_t / (sum of V0 of the tets at the corner's
            node): the weights of the volume-weighted segment mean (1 per node).
        corner_plain_weight: (T, 4) 1 / (number of tets at the corner's node).
    """

    rest_nodes: Float64[np.ndarray, "N 3"]
    tets: Int32[np.ndarray, "T 4"]
    material: Int8[np.ndarray, " T"]
    rest_volume: Float64[np.ndarray, " T"]
    rest_offsets: Float64[np.ndarray, "T 4 3"]
    rest_edges_inv: Float64[np.ndarray, "T 3 3"]
    boundary_faces: Int32[np.ndarray, "F 3"]
    face_owner: Int32[np.ndarray, " F"]
    neighbors: Int32[np.ndarray, "T 4"]
    neighbor_geometry: Float64[np.ndarray, "T 4"]
    corner_volume_weight: Float64[np.ndarray, "T 4"]
    corner_plain_weight: Float64[np.ndarray, "T 4"]

    def __post_init__(self):
        """Check every field against its declaration, make it read-only, hash the content.

        Raises:
            WitherInputError: a field's dtype or shape does not match its
                declaration (or the sizes N, T, F disagree between fields).
        """
        sizes: dict[str, int] = {}
        digest = hashlib.sha256()
        for name, (dtype, dims) in _declared_fields().items():
            value = np.ascontiguousarray(getattr(self, name))
            if value.dtype != dtype or value.ndim != len(dims):
                raise WitherInputError(f"Model.{name} must be a {dtype} array of shape ({', '.join(dims)}), "
                                       f"got {value.dtype} {value.shape}")
            for dim, n in zip(dims, value.shape):
                expected = int(dim) if dim.isdigit() else sizes.setdefault(dim, n)
                if n != expected:
                    raise WitherInputError(f"Model.{name} has shape {value.shape}, declared ({', '.join(dims)}) "
                                           f"with {dim} = {expected}")
            if value.flags.writeable or value.base is not None:
                # A private copy: the caller's array stays writable, and nothing can
                # change the model's content behind its digest.
                value = value.copy()
                value.setflags(write=False)
            object.__setattr__(self, name, value)
            digest.update(f"{name}:{value.dtype}:{value.shape}".encode())
            digest.update(value.tobytes())
        object.__setattr__(self, "_digest", digest.hexdigest())

    def __hash__(self) -> int:
        return hash(self._digest)

    def __eq__(self, other) -> bool:
        return isinstance(other, Model) and other._digest == self._digest

    def __reduce__(self):
        # Rebuild from the fields (re-frozen, re-hashed), without what was cached on the instance
        # (`wither_jax._shape_solve.solve_constants`).
        return _rebuild, ({f.name: getattr(self, f.name) for f in dataclasses.fields(self)},)

    def __repr__(self) -> str:
        return f"Model(nodes={self.n_nodes}, tets={self.n_tets}, skin_faces={self.n_faces}, core_tets={int((self.material == CORE).sum())})"

    @property
    def n_nodes(self) -> int:
        """N, the number of nodes."""
        return self.rest_nodes.shape[0]

    @property
    def n_tets(self) -> int:
        """T, the number of tets."""
        return self.tets.shape[0]

    @property
    def n_faces(self) -> int:
        """F, the number of skin triangles."""
        return self.boundary_faces.shape[0]

    @property
    def digest(self) -> str:
        """SHA-256 (hex) of the declared fields' names, dtypes, shapes and bytes."""
        return self._digest

    @classmethod
    def from_arrays(cls, nodes, tets, material=None) -> "Model":
        """Precompute the static topology of a tet mesh.

        Arguments:
            nodes: (N, 3) node positions at rest, metres.
            tets: (T, 4) node ids (0-based). Negatively oriented tets are flipped.
            material: optional (T,) ints, 0 flesh and 1 core; default all flesh.

        Returns:
            The `Model`.

        Raises:
            WitherInputError: malformed arrays, non-finite nodes, ids out of
                range, degenerate tets, unused nodes, a non-manifold mesh or no
                flesh tet.
        """
        nodes = np.asarray(nodes, dtype=np.float64)
        tets = np.asarray(tets)
        if nodes.ndim != 2 or nodes.shape[1] != 3 or len(nodes) < 4:
            raise WitherInputError(f"nodes must be an (N>=4, 3) array, got shape {nodes.shape}")
        if not np.all(np.isfinite(nodes)):
            raise WitherInputError("nodes contain NaN or inf")
        if tets.ndim != 2 or tets.shape[1] != 4 or len(tets) == 0:
            raise WitherInputError(f"tets must be a (T>=1, 4) array of node ids, got shape {tets.shape}")
        if not np.issubdtype(tets.dtype, np.integer):
            raise WitherInputError("tets must hold integer node ids")
        if tets.min() < 0 or tets.max() >= len(nodes):
            raise WitherInputError(f"tet node ids must lie in [0, {len(nodes) - 1}], got [{tets.min()}, {tets.max()}]")
        tets = tets.astype(np.int32).copy()
        material = np.zeros(len(tets), np.int8) if material is None else np.asarray(material).astype(np.int8)
        if material.shape != (len(tets),) or not np.isin(material, (FLESH, CORE)).all():
            raise WitherInputError("material must be a (T,) array of 0 (flesh) and 1 (core)")
        if (material == FLESH).sum() == 0:
            raise WitherInputError("the mesh has no flesh tets")

        vol = signed_volumes(nodes, tets)
        flip = vol < 0
        tets[flip, 2], tets[flip, 3] = tets[flip, 3].copy(), tets[flip, 2].copy()
        vol = np.abs(vol)
        scale = np.mean(vol)
        if np.any(vol <= 1e-9 * scale):
            raise WitherInputError(f"{int(np.sum(vol <= 1e-9 * scale))} tets are degenerate (zero volume); re-mesh the input")
        used = np.zeros(len(nodes), bool)
        used[tets.ravel()] = True
        if not used.all():
            raise WitherInputError(f"{int((~used).sum())} nodes belong to no tet; remove them (wither mesh does)")

        x = nodes[tets]
        centroid = x.mean(axis=1)
        edges = np.stack([x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]], axis=-1)

        boundary_faces, face_owner, a, b, shared = face_table(tets)
        # Pairs across a shared face, for diffusion: flesh to flesh only.
        keep = (material[a] == FLESH) & (material[b] == FLESH)
        a, b = a[keep], b[keep]
        shared = shared[keep]
        ps = nodes[shared]
        area = 0.5 * np.linalg.norm(np.cross(ps[:, 1] - ps[:, 0], ps[:, 2] - ps[:, 0]), axis=1)
        dist = np.linalg.norm(centroid[a] - centroid[b], axis=1)

        # Per node: the summed rest volume and the number of its tets (for the corner weights).
        node_volume = np.bincount(tets.ravel(), weights=np.repeat(vol, 4), minlength=len(nodes))
        node_tets = np.bincount(tets.ravel(), minlength=len(nodes)).astype(np.float64)
        neighbors, neighbor_geometry = _neighbor_table(len(tets), a, b, area / dist)

        return cls(
            rest_nodes=nodes,
            tets=tets,
            material=material,
            rest_volume=vol,
            rest_offsets=x - centroid[:, None, :],
            rest_edges_inv=np.linalg.inv(edges),
            boundary_faces=boundary_faces.astype(np.int32),
            face_owner=face_owner.astype(np.int32),
            neighbors=neighbors,
            neighbor_geometry=neighbor_geometry,
            corner_volume_weight=vol[:, None] / node_volume[tets],
            corner_plain_weight=1.0 / node_tets[tets],
        )

    def stats(self) -> dict:
        """Mesh statistics for summaries: counts, volume, edge lengths."""
        x = self.rest_nodes[self.tets]
        edges = np.concatenate([np.linalg.norm(x[:, i] - x[:, j], axis=1) for i, j in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]])
        return {
            "nodes": self.n_nodes,
            "tets": self.n_tets,
            "core_tets": int((self.material == CORE).sum()),
            "skin_faces": self.n_faces,
            "volume_m3": float(self.rest_volume.sum()),
            "edge_length_mean_m": float(edges.mean()),
            "edge_length_min_m": float(edges.min()),
            "edge_length_max_m": float(edges.max()),
            "digest": self.digest[:16],
        }


def _neighbor_table(n_tets, a, b, geometry):
    """Per-tet table of its (at most four) face neighbours, so diffusion gathers
    instead of scattering. Padding points at the tet itself with zero weight."""
    nbr = np.tile(np.arange(n_tets)[:, None], (1, 4))
    geo = np.zeros((n_tets, 4))
    src = np.concatenate([a, b])
    dst = np.concatenate([b, a])
    g = np.concatenate([geometry, geometry])
    order = np.argsort(src, kind="stable")
    src, dst, g = src[order], dst[order], g[order]
    slot = np.arange(len(src)) - np.searchsorted(src, src)
    nbr[src, slot] = dst
    geo[src, slot] = g
    return nbr.astype(np.int32), geo



@functools.cache
def _declared_fields() -> dict[str, tuple[np.dtype, tuple[str, ...]]]:
    """{field: (dtype, dimension names)} from `Model`'s annotations, in declaration order."""
    hints = typing.get_type_hints(Model)
    return {f.name: (np.dtype(hints[f.name].dtypes[0]), tuple(hints[f.name].dim_str.split()))
            for f in dataclasses.fields(Model)}


def _rebuild(fields: dict) -> Model:
    """`Model` from its fields (unpickling)."""
    return Model(**fields)
