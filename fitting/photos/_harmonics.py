"""Real spherical harmonics on a set of directions, without special functions.

The monomials of the unit direction of degree d, made orthogonal (area-weighted, over the
sphere's vertices) to all lower degrees and among themselves, span exactly the harmonics of
degree d.
"""

from __future__ import annotations

import numpy as np
from wither_jax import WitherInputError


def _monomials(d: np.ndarray, degree: int) -> np.ndarray:
    x, y, z = d.T
    return np.stack([x**i * y**j * z ** (degree - i - j) for i in range(degree + 1) for j in range(degree + 1 - i)], axis=1)


def harmonic_basis(directions: np.ndarray, weights: np.ndarray, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """An orthonormal basis of the spherical harmonics up to ``degree`` on a set of unit directions.

    Arguments:
        directions: (N, 3) unit vectors.
        weights: (N,) quadrature weights (e.g. the vertices' areas), positive.
        degree: the largest degree l.

    Returns:
        ``(B, l)``: (N, (degree + 1)^2) basis values, orthonormal under ``weights`` (summing to
        4 pi), and each column's degree.
    """
    w = np.sqrt(weights * (4 * np.pi / weights.sum()))[:, None]
    cols, degs = [], []
    for n in range(degree + 1):
        m = _monomials(directions, n) * w
        if cols:
            q = np.concatenate(cols, axis=1)
            m = m - q @ (q.T @ m)
            m = m - q @ (q.T @ m)  # twice: orthogonal to float precision
        u, s, _ = np.linalg.svd(m, full_matrices=False)
        keep = u[:, : 2 * n + 1]  # the harmonics of degree n: 2n + 1 of them
        if s.size < 2 * n + 1 or s[2 * n] < 1e-8 * s[0]:
            raise WitherInputError(f"the {len(directions)} directions cannot carry harmonics of degree {n}; use fewer degrees or a finer sphere")
        cols.append(keep)
        degs += [n] * (2 * n + 1)
    return np.concatenate(cols, axis=1) / w, np.array(degs)


def vertex_areas(vertices, faces) -> np.ndarray:
    """(V,) a third of the area of every face at each vertex (quadrature weights for `harmonic_basis`)."""
    a = np.linalg.norm(np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]]), axis=1) / 2
    out = np.zeros(len(vertices))
    np.add.at(out, faces.ravel(), np.repeat(a / 3, 3))
    return out
