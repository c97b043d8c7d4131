"""Procedural dark spots that appear and grow where the skin is driest.

After the look of Kider et al. 2011's decay spots (no claim about their
biology): seeded spot centres are scattered over UV space once; each spot has
an onset dryness, and its radius grows from 0 once the skin under its centre
is drier than that. Each texel belongs to its nearest spot centre (u wraps),
so a frame costs two gathers and a clip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SpotField:
    """Spot centres and each texel's nearest spot.

    Attributes:
        centres: (K, 2) spot centres in UV.
        centre_texels: (K,) flat texel index of each centre.
        max_radius: (K,) full-grown radius, in UV units.
        onset: (K,) dryness at which each spot appears.
        nearest: (P,) int32 nearest spot of each texel.
        distance: (P,) float32 UV distance to it.
        size: texture side.
    """

    centres: np.ndarray
    centre_texels: np.ndarray
    max_radius: np.ndarray
    onset: np.ndarray
    nearest: np.ndarray
    distance: np.ndarray
    size: int

    def radii(self, centre_dryness: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Current radius and edge softness of each spot, from the dryness at its centre."""
        grow = np.clip((centre_dryness - self.onset) / np.maximum(1.0 - self.onset, 1e-6), 0.0, 1.0)
        radius = (self.max_radius * np.sqrt(grow)).astype(np.float32)  # the area grows ~ linearly
        return radius, (0.35 * self.max_radius).astype(np.float32)

    def mask_flat(self, state: tuple[np.ndarray, np.ndarray], sl: slice = slice(None)) -> np.ndarray:
        """Spot coverage 0..1 of the flat texels ``sl``, for ``state = radii(...)``."""
        radius, soft = state
        near = self.nearest[sl]
        m = radius[near] - self.distance[sl]
        m /= soft[near]
        np.clip(m, 0.0, 1.0, out=m)
        return m

    def mask(self, dryness_map: np.ndarray) -> np.ndarray:
        """Spot coverage 0..1 per texel for a (size, size) dryness map."""
        state = self.radii(dryness_map.reshape(-1)[self.centre_texels])
        return self.mask_flat(state).reshape(self.size, self.size)


def make_spots(size: int, *, n_spots: int = 60, seed: int = 0, radius=(0.012, 0.035), onset=(0.45, 0.95)) -> SpotField:
    """Scatter seeded spots over UV space.

    Arguments:
        size: texture side in texels.
        n_spots: number of spot centres.
        seed: random seed (the same seed gives the same spots).
        radius: range of full-grown radii, UV units.
        onset: range of the dryness at which spots appear.

    Returns:
        The `SpotField`.
    """
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    centres = np.stack([rng.random(n_spots), 0.08 + 0.84 * rng.random(n_spots)], 1)  # keep off the poles
    max_radius = rng.uniform(*radius, n_spots)
    onsets = rng.uniform(*onset, n_spots)
    # Nearest centre with u periodic: search copies shifted by -1, 0, +1 in u.
    tiled = np.concatenate([centres + [s, 0.0] for s in (-1.0, 0.0, 1.0)])
    c = (np.arange(size) + 0.5) / size
    uu, vv = np.meshgrid(c, 1.0 - c)
    dist, idx = cKDTree(tiled).query(np.stack([uu.ravel(), vv.ravel()], 1))
    col = np.minimum((centres[:, 0] * size).astype(int), size - 1)
    row = np.minimum(((1.0 - centres[:, 1]) * size).astype(int), size - 1)
    return SpotField(centres, row * size + col, max_radius, onsets, (idx % n_spots).astype(np.int32), dist.astype(np.float32), size)
