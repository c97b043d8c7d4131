"""Skin colour: fresh and withered textures blended per texel in Oklab, gloss that dulls.

Blending in sRGB would pass through muddy, too-dark mid tones; Oklab is
perceptually uniform, so a half-dried texel looks half-way. The textures are
converted to Oklab once with colour-science (``colour.convert``); the per-frame
way back uses the same colour-science matrices and sRGB transfer function,
evaluated per texel as a cubic polynomial in the blend weight (`OklabBlend`)
and a lookup table, because a full ``colour.convert`` of a 1024² texture
takes ~0.3 s.
"""

from __future__ import annotations

import numpy as np


def srgb_to_oklab(rgb: np.ndarray) -> np.ndarray:
    """sRGB colours (uint8, or float in [0, 1]) -> Oklab (float32), via colour-science."""
    import colour

    rgb = np.asarray(rgb)
    x = rgb.astype(np.float64) / 255.0 if rgb.dtype == np.uint8 else rgb.astype(np.float64)
    return np.asarray(colour.convert(x, "sRGB", "Oklab"), np.float32)


def srgb_to_cielab(rgb: np.ndarray) -> np.ndarray:
    """sRGB colours (uint8, or float in [0, 1]) -> CIELAB (L* in 0..100), via colour-science."""
    import colour

    rgb = np.asarray(rgb)
    x = rgb.astype(np.float64) / 255.0 if rgb.dtype == np.uint8 else rgb.astype(np.float64)
    # colour.convert works in the [0, 1] domain-range scale; these two give the reference L* in 0..100.
    return np.asarray(colour.XYZ_to_Lab(colour.sRGB_to_XYZ(x)))


def _srgb_matrices():
    """colour-science's Oklab -> LMS' and LMS -> linear sRGB matrices (D65, no adaptation)."""
    import colour
    from colour.models import oklab

    lab_to_lmsp = np.asarray(oklab.MATRIX_2_LAB_TO_LMS, np.float64)
    xyz_to_rgb = np.asarray(colour.models.RGB_COLOURSPACE_sRGB.matrix_XYZ_to_RGB, np.float64)
    return lab_to_lmsp, xyz_to_rgb @ np.asarray(oklab.MATRIX_1_LMS_TO_XYZ, np.float64)


class SRGB8Encoder:
    """Linear sRGB in [0, 1] -> 8-bit sRGB by a table of colour-science's transfer function."""

    def __init__(self, lut_size: int = 8192):
        import colour

        grid = np.linspace(0.0, 1.0, lut_size)
        self.lut = np.clip(np.rint(255.0 * np.asarray(colour.models.eotf_inverse_sRGB(grid))), 0, 255).astype(np.uint8)
        self.scale = np.float32(lut_size - 1)

    def __call__(self, linear: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Encode ``linear`` (any shape; clipped to [0, 1]) into uint8 (``out`` may be a strided view)."""
        x = np.clip(linear, 0.0, 1.0)
        x *= self.scale
        x += np.float32(0.5)
        idx = x.astype(np.int32)
        if out is None:
            return np.take(self.lut, idx)
        out[...] = np.take(self.lut, idx)
        return out


class OklabBlend:
    """Per-texel Oklab blend of two fixed textures, evaluated fast as a cubic in the weight.

    Along ``lab(t) = fresh + t (withered - fresh)`` the Oklab -> linear-sRGB
    map is a linear map of the cubes of linear functions of ``t``, so each
    linear RGB channel is exactly a cubic polynomial in ``t`` per texel. The
    four coefficients are computed once; a frame is then a Horner evaluation
    (the same colour as ``colour.convert`` of the blended Oklab, up to float32).

    Arguments:
        fresh_lab, withered_lab: (P, 3) Oklab colours of the texels.
    """

    def __init__(self, fresh_lab: np.ndarray, withered_lab: np.ndarray):
        m1, m2 = _srgb_matrices()
        a = np.asarray(fresh_lab, np.float64).reshape(-1, 3) @ m1.T  # LMS' at t = 0
        b = np.asarray(withered_lab, np.float64).reshape(-1, 3) @ m1.T - a  # its slope in t
        # (a + t b)^3 = a^3 + 3 a^2 b t + 3 a b^2 t^2 + b^3 t^3, then the linear map m2.
        terms = (a**3, 3 * a * a * b, 3 * a * b * b, b**3)
        self.coeffs = np.stack([(m2 @ c.T) for c in terms]).astype(np.float32)  # (4, 3, P)

    def linear_rgb(self, t: np.ndarray, sl: slice = slice(None)) -> np.ndarray:
        """Linear sRGB (3, p) of the texels ``sl`` at blend weights ``t`` (p,)."""
        c = self.coeffs[:, :, sl]
        out = c[3] * t
        out += c[2]
        out *= t
        out += c[1]
        out *= t
        out += c[0]
        return out


def oklab_to_srgb8(lab: np.ndarray) -> np.ndarray:
    """Oklab (..., 3) -> sRGB uint8 (..., 3), clipped to the gamut."""
    m1, m2 = _srgb_matrices()
    lms = (np.asarray(lab, np.float64) @ m1.T) ** 3
    return SRGB8Encoder()((lms @ m2.T).astype(np.float32))


def dryness(phi: np.ndarray, phi_ref: np.ndarray | float, withered_at: float = 0.2) -> np.ndarray:
    """How withered the skin looks, 0 (fresh) .. 1 (the withered texture).

    Arguments:
        phi: water per vertex (or texel) now.
        phi_ref: the same at the start of the run (or one number for all).
        withered_at: fraction of the skin's water lost at which it looks fully
            withered (0.2: a fifth of its water).

    Returns:
        ``clip((1 - phi / phi_ref) / withered_at, 0, 1)``.
    """
    loss = 1.0 - np.asarray(phi) / np.maximum(np.asarray(phi_ref), 1e-12)
    return np.clip(loss / withered_at, 0.0, 1.0)
