"""Wrinkles: a height map turned into tangent-space normals by the Sobel operator (thesis eqs. 6-8).

The thesis takes the height differences along the two texture directions,
builds the tangents ``(1, 0, g*d_u)`` and ``(0, 1, g*d_v)`` and crosses them,
which gives ``n ~ (-g*d_u, -g*d_v, 1)``. Here the differences are Sobel
derivatives (smoother than plain central differences) and ``g`` may vary per
texel: it grows with the local crump value, so wrinkles deepen where the skin
shrank.

Conventions: images are row-major with row 0 at the top (v = 1, as pyrender
uploads them); tangent-space x points along +u, y along +v, z out of the skin
(glTF / OpenGL normal maps).
"""

from __future__ import annotations

import numpy as np


def sobel_gradients(height: np.ndarray, wrap_u: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Height derivatives per texel along u and v by the Sobel operator.

    Arguments:
        height: (H, W) height field (any units).
        wrap_u: the map tiles in u (columns wrap around), as fruit textures do.

    Returns:
        ``(d_u, d_v)``, each (H, W) float32: height change per texel towards
        +u (right) and +v (up). Exact for a linear ramp.
    """
    from scipy.ndimage import sobel

    h = np.asarray(height, np.float64)
    mode = ("nearest", "wrap" if wrap_u else "nearest")
    # scipy's Sobel kernel sums to 8 x the per-texel slope of a linear field.
    d_u = sobel(h, axis=1, mode=mode) / 8.0
    d_v = -sobel(h, axis=0, mode=mode) / 8.0  # rows grow downwards, v upwards
    return d_u.astype(np.float32), d_v.astype(np.float32)


def normals_from_gradients(d_u: np.ndarray, d_v: np.ndarray, gamma) -> np.ndarray:
    """Unit tangent-space normals ``normalize(-g d_u, -g d_v, 1)`` (thesis eq. 8).

    Arguments:
        d_u, d_v: (H, W) height derivatives per texel (`sobel_gradients`).
        gamma: scalar or (H, W) wrinkle strength; 0 gives flat normals (0, 0, 1).

    Returns:
        (H, W, 3) float32 unit normals.
    """
    g = np.asarray(gamma, np.float32)
    nx = -g * d_u
    ny = -g * d_v
    inv = 1.0 / np.sqrt(nx * nx + ny * ny + 1.0)
    return np.stack([nx * inv, ny * inv, inv], axis=-1)


def height_to_normals(height: np.ndarray, gamma=1.0, wrap_u: bool = True) -> np.ndarray:
    """Height map -> unit tangent-space normals (H, W, 3) by Sobel derivatives.

    Arguments:
        height: (H, W) height field.
        gamma: scalar or (H, W) strength (slope per unit height per texel).
        wrap_u: columns wrap around.

    Returns:
        (H, W, 3) float32 unit normals; a flat map gives (0, 0, 1) everywhere.
    """
    d_u, d_v = sobel_gradients(height, wrap_u)
    return normals_from_gradients(d_u, d_v, gamma)


def encode_normals(n: np.ndarray) -> np.ndarray:
    """Unit normals (H, W, 3) -> RGB uint8 normal map (``(n + 1) / 2``)."""
    return np.clip(n * 127.5 + 128.0, 0, 255).astype(np.uint8)  # truncation = rounding of n*127.5+127.5


def decode_normals(rgb: np.ndarray) -> np.ndarray:
    """RGB uint8 normal map -> unit normals (H, W, 3) float32."""
    n = rgb.astype(np.float32) / 127.5 - 1.0
    return n / np.linalg.norm(n, axis=-1, keepdims=True)
