"""The crump value: how much each skin face has shrunk (thesis §5.6), per face and per vertex."""

from __future__ import annotations

import numpy as np


def face_perimeters(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Perimeter of each triangle.

    Arguments:
        vertices: (V, 3) positions.
        faces: (F, 3) vertex ids.

    Returns:
        (F,) perimeters.
    """
    x = np.asarray(vertices)[np.asarray(faces)]
    return (np.linalg.norm(x[:, 1] - x[:, 0], axis=-1) + np.linalg.norm(x[:, 2] - x[:, 1], axis=-1)
            + np.linalg.norm(x[:, 0] - x[:, 2], axis=-1))


def crump_values(rest_vertices: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per-face crump value: the relative shrinkage of the face's perimeter.

    ``crump = max(0, 1 - perimeter / rest_perimeter)``: 0 at rest and for a
    stretched face, 0.1 for a face whose edges shrank by 10 %.

    Arguments:
        rest_vertices: (V, 3) rest positions.
        vertices: (V, 3) deformed positions.
        faces: (F, 3) vertex ids.

    Returns:
        (F,) crump values in [0, 1].
    """
    rest = face_perimeters(rest_vertices, faces)
    now = face_perimeters(vertices, faces)
    return np.clip(1.0 - now / np.maximum(rest, 1e-300), 0.0, 1.0)


def vertex_average_matrix(faces: np.ndarray, n_vertices: int, groups: np.ndarray | None = None, weights: np.ndarray | None = None):
    """Sparse (V, F) matrix averaging per-face values onto vertices.

    Arguments:
        faces: (F, 3) vertex ids.
        n_vertices: V.
        groups: optional (V,) ids of vertices that share a position (UV-seam
            duplicates): they are averaged together so no seam shows.
        weights: optional (F,) face weights (e.g. rest areas); default 1.

    Returns:
        A ``scipy.sparse.csr_matrix`` M with vertex values = M @ face values.
    """
    import scipy.sparse as sp

    faces = np.asarray(faces)
    w = np.ones(len(faces)) if weights is None else np.asarray(weights, np.float64)
    key = np.arange(n_vertices) if groups is None else np.asarray(groups)
    n_keys = int(key.max()) + 1
    rows = key[faces.ravel()]
    cols = np.repeat(np.arange(len(faces)), 3)
    acc = sp.csr_matrix((np.repeat(w, 3), (rows, cols)), shape=(n_keys, len(faces)))
    norm = np.asarray(acc.sum(axis=1)).ravel()
    acc = sp.diags(1.0 / np.maximum(norm, 1e-300)) @ acc
    return sp.csr_matrix(acc[key])
