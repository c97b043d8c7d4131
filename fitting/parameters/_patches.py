"""Skin patches: the per-face loss-multiplier field grouped into a few regions.

A mesh has thousands of skin faces but a curve or a few silhouettes constrain
only a few dozen numbers, so the loss-multiplier field is fitted per patch:
area-weighted k-means (seeded k-means++ then Lloyd) over the rest centroids of
the skin faces, each face taking its patch's multiplier. Neighbouring patches
(sharing a skin edge) are tied by a smoothness regulariser on the log
multipliers.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import wither_jax as wj
from jaxtyping import Array, Float, Int
from wither_jax import WitherInputError


class SkinPatches(eqx.Module):
    """A partition of a model's skin faces into patches.

    Attributes:
        n_patches: number of patches.
        face_patch: (F,) patch of every skin face.
        centroids: (P, 3) area-weighted rest centroid of every patch.
        area: (P,) rest area of every patch.
        adjacency: (E, 2) pairs of patches sharing at least one skin edge (i < j).
        edge_weight: (E,) shared rest edge length of each pair, normalised to mean 1.
    """

    n_patches: int = eqx.field(static=True)
    face_patch: Int[Array, " faces"]
    centroids: Float[np.ndarray, "patches 3"]
    area: Float[np.ndarray, " patches"]
    adjacency: Int[Array, "pairs 2"]
    edge_weight: Float[Array, " pairs"]


def _face_geometry(model: wj.Model):
    x = np.asarray(model.rest_nodes, np.float64)[np.asarray(model.boundary_faces)]
    centroid = x.mean(axis=1)
    area = 0.5 * np.linalg.norm(np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), axis=1)
    return centroid, area


def _kmeans(points, weights, k, rng, iterations=50):
    # k-means++ seeding (weighted), then Lloyd; empty clusters are re-seeded at the worst point.
    n = len(points)
    centres = [points[rng.choice(n, p=weights / weights.sum())]]
    d2 = np.sum((points - centres[0]) ** 2, axis=1)
    for _ in range(1, k):
        p = weights * d2
        centres.append(points[rng.choice(n, p=p / p.sum())])
        d2 = np.minimum(d2, np.sum((points - centres[-1]) ** 2, axis=1))
    centres = np.array(centres)
    label = None
    for _ in range(iterations):
        dist = np.sum((points[:, None, :] - centres[None]) ** 2, axis=2)
        new = np.argmin(dist, axis=1)
        for j in range(k):
            if not np.any(new == j):
                worst = np.argmax(dist[np.arange(n), new])
                new[worst] = j
        if label is not None and np.array_equal(new, label):
            break
        label = new
        w = np.bincount(label, weights, k)
        centres = np.stack([np.bincount(label, weights * points[:, d], k) for d in range(3)], axis=1) / w[:, None]
    return label


def make_patches(model: wj.Model, n_patches: int = 32, seed: int = 0) -> SkinPatches:
    """Partition the skin of ``model`` into ``n_patches`` patches (seeded, reproducible).

    Arguments:
        model: the `wither_jax.Model`.
        n_patches: number of patches, 1..F (16-64 is the useful range).
        seed: seed of the k-means++ initialisation.

    Returns:
        The `SkinPatches`.

    Raises:
        WitherInputError: ``n_patches`` out of range.
    """
    faces = np.asarray(model.boundary_faces)
    n_faces = len(faces)
    if not 1 <= n_patches <= n_faces:
        raise WitherInputError(f"the number of patches must be in 1..{n_faces} (skin faces), got {n_patches}")
    centroid, area = _face_geometry(model)
    label = _kmeans(centroid, area, n_patches, np.random.default_rng(seed))
    p_area = np.bincount(label, area, n_patches)
    p_centroid = np.stack([np.bincount(label, area * centroid[:, d], n_patches) for d in range(3)], axis=1) / p_area[:, None]
    # Skin edges shared by faces of two different patches.
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    owner = np.tile(np.arange(n_faces), 3)
    key = np.sort(edges, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, owner = key[order], owner[order]
    same = np.all(key[1:] == key[:-1], axis=1)
    a, b = label[owner[:-1][same]], label[owner[1:][same]]
    nodes = np.asarray(model.rest_nodes, np.float64)
    length = np.linalg.norm(nodes[key[:-1][same][:, 0]] - nodes[key[:-1][same][:, 1]], axis=1)
    cross = a != b
    pair = np.sort(np.stack([a[cross], b[cross]], axis=1), axis=1)
    uniq, inv = np.unique(pair, axis=0, return_inverse=True)
    weight = np.bincount(inv.reshape(-1), length[cross], len(uniq)) if len(uniq) else np.zeros(0)
    weight = weight / weight.mean() if len(uniq) else weight
    return SkinPatches(
        n_patches=int(n_patches),
        face_patch=jnp.asarray(label, jnp.int32),
        centroids=p_centroid,
        area=p_area,
        adjacency=jnp.asarray(uniq.reshape(-1, 2), jnp.int32),
        edge_weight=jnp.asarray(weight),
    )


def patch_to_faces(patches: SkinPatches, multipliers: Float[Array, " patches"]) -> Float[Array, " faces"]:
    """Per-face loss multipliers from per-patch ones (a gather; differentiable).

    Arguments:
        patches: the `SkinPatches`.
        multipliers: (P,) one value per patch.

    Returns:
        (F,) one value per skin face, for ``Params.loss_multiplier``.
    """
    return jnp.asarray(multipliers)[patches.face_patch]


def smoothness_residuals(patches: SkinPatches, log_multipliers: Float[Array, " patches"], weight: float) -> Float[Array, " pairs"]:
    """Residuals ``sqrt(weight * w_ij) * (log m_i - log m_j)`` over adjacent patches.

    Their sum of squares, ``weight * sum_ij w_ij (log m_i - log m_j)^2``, is the
    smoothness regulariser (a graph Laplacian penalty with shared-edge-length
    weights ``w_ij``, mean 1). Appended to a least-squares residual vector.

    Arguments:
        patches: the `SkinPatches`.
        log_multipliers: (P,) log multiplier of every patch.
        weight: the regularisation weight (>= 0).

    Returns:
        (E,) residuals.
    """
    i, j = patches.adjacency[:, 0], patches.adjacency[:, 1]
    w = jnp.sqrt(weight * patches.edge_weight).astype(log_multipliers.dtype)
    return w * (log_multipliers[i] - log_multipliers[j])
