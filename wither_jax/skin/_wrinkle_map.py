"""Wrinkles finer than the skin mesh: a bump map at the shell's predicted wavelength.

Where the skin shell's mesh cannot resolve the predicted wrinkle wavelength λ,
the finer scale is drawn as a normal map: a band-limited random field whose
energy sits at the physical wavenumber k₀ = 2π/λ (a Gaussian band of relative
width 15 %, the spread of an isotropic wrinkle pattern), measured on the skin
in metres through its UV mapping, and scaled per frame by the amplitude law
A = h √(ε/ε_c − 1) of the row's mismatch.
"""

from __future__ import annotations

import numpy as np

#: The fewest skin-mesh edges a predicted wavelength needs for the relaxed shell to draw its wrinkles itself.
BUMP_MAP_EDGES = 4.0


def needs_bump_map(wavelength_m: float, edge_m: float) -> bool:
    """Whether wrinkles of ``wavelength_m`` are finer than a mesh of ``edge_m`` edges can draw (a bump map draws them)."""
    return 0.0 < wavelength_m < BUMP_MAP_EDGES * edge_m


def uv_metres(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray) -> tuple[float, float]:
    """Metres of skin per unit of u and of v (area-weighted over the faces' UV Jacobians)."""
    x = np.asarray(vertices, np.float64)[faces]
    t = np.asarray(uv, np.float64)[faces]
    dx = np.stack([x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]], -1)  # (F, 3, 2)
    du = np.stack([t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]], -1)  # (F, 2, 2)
    det = du[:, 0, 0] * du[:, 1, 1] - du[:, 0, 1] * du[:, 1, 0]
    ok = np.abs(det) > 1e-12
    inv = np.linalg.inv(du[ok])
    jac = np.einsum("fij,fjk->fik", dx[ok], inv)  # ∂x/∂(u, v): (F, 3, 2)
    area = 0.5 * np.linalg.norm(np.cross(dx[ok, :, 0], dx[ok, :, 1]), axis=1)
    su = np.sum(area * np.linalg.norm(jac[:, :, 0], axis=1)) / area.sum()
    sv = np.sum(area * np.linalg.norm(jac[:, :, 1], axis=1)) / area.sum()
    return float(su), float(sv)


def wrinkle_slopes(size: int, metres_per_u: float, metres_per_v: float, wavelength_m: float, seed: int = 0):
    """Surface slopes of a unit-amplitude wrinkle field at ``wavelength_m``, per texel.

    Arguments:
        size: texture side, texels.
        metres_per_u, metres_per_v: the skin's metres per unit of u and v (`uv_metres`).
        wavelength_m: the wrinkles' wavelength λ.
        seed: the random field's seed.

    Returns:
        ``(d_u, d_v)``, each (size*size,) float32: ∂height/∂(metres along u, v) of a
        field with amplitude √2·RMS = 1 m, rows top (v = 1) to bottom, as `Skin` bakes.
    """
    rng = np.random.default_rng(seed)
    noise = np.fft.rfft2(rng.standard_normal((size, size)))
    fv = np.fft.fftfreq(size)[:, None] * size  # cycles per unit v (rows)
    fu = np.fft.rfftfreq(size)[None, :] * size  # cycles per unit u (columns)
    kv = 2 * np.pi * fv / metres_per_v
    ku = 2 * np.pi * fu / metres_per_u
    k = np.hypot(ku, kv)
    k0 = 2 * np.pi / wavelength_m
    spectrum = noise * np.exp(-0.5 * ((k - k0) / (0.15 * k0)) ** 2)
    height = np.fft.irfft2(spectrum, s=(size, size))
    scale = 1.0 / (np.sqrt(2.0) * height.std() + 1e-300)
    # Exact spectral derivatives (the field is periodic in u; in v the wrap is a seam at the poles).
    d_u = np.fft.irfft2(spectrum * 1j * ku, s=(size, size)) * scale
    d_v = -np.fft.irfft2(spectrum * 1j * kv, s=(size, size)) * scale  # rows grow downwards, v upwards
    return d_u.astype(np.float32).ravel(), d_v.astype(np.float32).ravel()
