"""Cut-away view (thesis Fig. 14): the tet mesh clipped by a plane, faces coloured by water.

Tets are kept whole (no slicing) when their rest centroid lies behind the
plane, so the cut surface is the staircase of tet faces the thesis shows. The
colour scale runs 100 % of the initial water blue -> 50 % green -> 0 % red,
or over a narrower range so that a short run's gradients show.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Faces of a positively oriented tet, wound outward (as in the core's _topology).
_TET_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])


def water_colours(fraction: np.ndarray, lo: float = 0.0, hi: float = 1.0) -> np.ndarray:
    """Colours of water fractions: ``hi`` blue, the midpoint green, ``lo`` red (sRGB in [0, 1]).

    Arguments:
        fraction: water relative to the initial content (1 = 100 %).
        lo, hi: the ends of the scale.

    Returns:
        (..., 3) float RGB.
    """
    s = np.clip((np.asarray(fraction, np.float64) - lo) / max(hi - lo, 1e-12), 0.0, 1.0)
    a = np.clip(2 * s, 0, 1)[..., None]  # red -> green on the lower half
    b = np.clip(2 * s - 1, 0, 1)[..., None]  # green -> blue on the upper half
    red, green, blue = np.array([0.85, 0.1, 0.1]), np.array([0.1, 0.75, 0.15]), np.array([0.1, 0.25, 0.9])
    return np.where(s[..., None] < 0.5, red + a * (green - red), green + b * (blue - green))


def colour_bar(height: int, lo: float = 0.0, hi: float = 1.0, width: int | None = None) -> np.ndarray:
    """A vertical colour bar image (uint8 RGB, white background) labelled in % of initial water."""
    # A bare Figure on an Agg canvas: no pyplot, so the caller's backend is left alone.
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    width = width or max(48, height // 4)
    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes([0.12, 0.08, 0.22, 0.84])
    grid = np.linspace(lo, hi, 256)
    cmap = ListedColormap(water_colours(grid, lo, hi))
    ax.imshow(grid[::-1, None], aspect="auto", cmap=cmap, extent=(0, 1, 100 * lo, 100 * hi))
    ax.set_xticks([])
    ax.yaxis.tick_right()
    ax.tick_params(labelsize=max(6, height // 60))
    ax.set_title("water %", fontsize=max(6, height // 55))
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    return img


def auto_range(fractions: np.ndarray) -> tuple[float, float]:
    """A colour range from the driest value of a run up to 100 % (in 5 % steps, at least 5 % wide)."""
    lo = float(np.floor(np.nanmin(fractions) * 20 + 1e-9) / 20)
    return max(0.0, min(lo, 0.95)), 1.0


@dataclass(frozen=True)
class Cutaway:
    """The kept half of a tet mesh and its exposed faces.

    Attributes:
        faces: (F, 3) node ids of the exposed faces (outward).
        owner: (F,) the tet of each face.
        kept: (T,) bool, tets behind the plane.
    """

    faces: np.ndarray
    owner: np.ndarray
    kept: np.ndarray

    @classmethod
    def build(cls, rest_nodes, tets, point, normal) -> "Cutaway":
        """Clip at rest by the plane through ``point`` with ``normal`` (the removed side).

        Arguments:
            rest_nodes: (N, 3). tets: (T, 4), positively oriented.
            point: (3,) a point on the plane. normal: (3,) points into the removed half.

        Returns:
            The `Cutaway`.
        """
        rest_nodes, tets = np.asarray(rest_nodes), np.asarray(tets)
        n = np.asarray(normal, np.float64)
        n = n / np.linalg.norm(n)
        kept = (rest_nodes[tets].mean(1) - np.asarray(point)) @ n <= 0
        ids = np.nonzero(kept)[0]
        faces = tets[ids][:, _TET_FACES].reshape(-1, 3)
        owner = np.repeat(ids, 4)
        _, inverse, counts = np.unique(np.sort(faces, axis=1), axis=0, return_inverse=True, return_counts=True)
        once = counts[inverse.ravel()] == 1
        return cls(faces[once], owner[once], kept)

    def mesh(self, positions: np.ndarray, fraction: np.ndarray, lo: float = 0.0, hi: float = 1.0):
        """A flat-shaded, water-coloured pyrender mesh for one frame.

        Arguments:
            positions: (N, 3) node positions.
            fraction: (T,) water relative to the initial content.
            lo, hi: the colour scale's ends.
        """
        import colour
        import pyrender

        x = np.asarray(positions, np.float64)[self.faces]  # (F, 3, 3), one vertex per corner: flat colours
        fn = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
        fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
        srgb = water_colours(np.asarray(fraction)[self.owner], lo, hi)
        linear = np.asarray(colour.models.eotf_sRGB(srgb))  # pyrender takes vertex colours as linear
        colours = np.concatenate([np.repeat(linear, 3, axis=0), np.ones((3 * len(self.faces), 1))], 1)
        material = pyrender.MetallicRoughnessMaterial(baseColorFactor=np.ones(4), metallicFactor=0.0, roughnessFactor=0.9)
        prim = pyrender.Primitive(positions=x.reshape(-1, 3).astype(np.float32), normals=np.repeat(fn, 3, axis=0).astype(np.float32),
                                  color_0=colours.astype(np.float32), material=material)
        return pyrender.Mesh([prim])
