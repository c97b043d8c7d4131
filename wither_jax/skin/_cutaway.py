"""Cut-away view (thesis Fig. 14): the fruit sliced by a plane, the section coloured by water.

The tet mesh is sliced at rest by the plane (marching tetrahedra): every tet
the plane crosses gives its exact section polygon, a triangle or a quad whose
corners are the plane's intersections with the tet's edges, so the cut face
is one flat, clean section (the thesis's figure keeps tets whole, a staircase
of tet faces). The tet mesh's outer surface is clipped by the same plane and
ends exactly at the section's rim. Both are coloured by the water field: tet
water averaged onto the nodes (weighted by rest volume), then interpolated
linearly along each cut edge and, by the vertex colours, across each
triangle. Each frame moves the section's corners with their edges' nodes, so
it follows the flesh as it shrinks.

The colour scale is the thesis's: 100 % of the initial water blue -> 50 %
green -> 0 % red. A narrower (or any other) range, so that a short run's
gradients show, is said on the image (`annotate`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .._topology import face_table
from ._skin_water import tet_to_node_matrix

THESIS_RANGE = (0.0, 1.0)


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
    """A vertical colour bar image (uint8 RGB, white background) labelled in % of initial water, ends included."""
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
    ax.set_yticks(ticks := _bar_ticks(100 * lo, 100 * hi))
    ax.set_yticklabels([f"{v:g}" for v in ticks])
    ax.yaxis.tick_right()
    ax.tick_params(labelsize=max(6, height // 60))
    ax.set_title("water %", fontsize=max(6, height // 55))
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    return img


def _bar_ticks(lo: float, hi: float) -> np.ndarray:
    """Round tick values between ``lo`` and ``hi`` (percent), both ends included."""
    from matplotlib.ticker import MaxNLocator

    inner = MaxNLocator(nbins=4, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi)
    step = inner[1] - inner[0] if len(inner) > 1 else hi - lo
    inner = inner[(inner > lo + 0.4 * step) & (inner < hi - 0.4 * step)]
    return np.round(np.concatenate([[lo], inner, [hi]]), 6)


def auto_range(fractions: np.ndarray) -> tuple[float, float]:
    """A colour range from the driest value of a run up to 100 % (in 5 % steps, at least 5 % wide)."""
    lo = float(np.floor(np.nanmin(fractions) * 20 + 1e-9) / 20)
    return max(0.0, min(lo, 0.95)), 1.0


def is_thesis_range(lo: float, hi: float) -> bool:
    """Whether ``(lo, hi)`` is the thesis's scale, 0-100 % of the initial water."""
    return abs(lo - THESIS_RANGE[0]) < 1e-9 and abs(hi - THESIS_RANGE[1]) < 1e-9


def scale_caption(lo: float = 0.0, hi: float = 1.0) -> str:
    """What the colour scale is, in words (it names a range other than the thesis's 0-100 %)."""
    if is_thesis_range(lo, hi):
        return "water, % of initial (thesis scale: 100 % blue, 50 % green, 0 % red)"
    return f"water, % of initial (range {100 * lo:.3g}-{100 * hi:.3g} %, not the thesis's 0-100 %)"


def _caption_strip(width: int, text: str, height: int) -> np.ndarray:
    """A white strip (uint8 RGB) with ``text`` centred, its font shrunk to fit ``width``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    size = 0.55 * height * 72 / dpi  # points: about half the strip's height
    t = fig.text(0.5, 0.5, text, ha="center", va="center", fontsize=size)
    wide = t.get_window_extent(renderer=canvas.get_renderer()).width
    if wide > 0.96 * width:
        t.set_fontsize(max(3.0, size * 0.96 * width / wide))
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def annotate(image: np.ndarray, lo: float = 0.0, hi: float = 1.0, bar: np.ndarray | None = None) -> np.ndarray:
    """A cut-away frame with its colour bar at the side and a caption below saying what the scale is.

    Arguments:
        image: (H, W, 3) uint8 render.
        lo, hi: the colour scale's ends (fractions of the initial water).
        bar: the `colour_bar` to use (default: drawn here, the image's height).

    Returns:
        (H + h, W + w, 3) uint8.
    """
    from ._media import add_side_bar

    h = image.shape[0]
    out = add_side_bar(image, colour_bar(h, lo, hi) if bar is None else bar)
    strip = _caption_strip(out.shape[1], scale_caption(lo, hi), max(14, h // 14))
    return np.concatenate([out, strip[:, : out.shape[1]]], axis=0)


def _face_normals(x: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Unnormalised normals of triangles ``tris`` over points ``x`` (their lengths: twice the areas)."""
    p = x[tris]
    return np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])


@dataclass(frozen=True)
class Cutaway:
    """The fruit sliced at rest by a plane: the section and the clipped outer surface, kept side only.

    Every vertex lies on a tet edge, ``(1 - t) x[a] + t x[b]`` with ``a, b = edges[i]``
    and ``t = t[i]`` (a kept node itself: ``a == b``, ``t = 0``), so it follows
    the nodes as the fruit deforms and takes their interpolated water.

    Attributes:
        edges: (M, 2) node ids of each vertex's edge (kept node first).
        t: (M,) where the vertex lies along its edge, in [0, 1).
        section: (S, 3) vertex ids of the section's triangles, wound towards the removed side.
        surface: (K, 3) vertex ids of the clipped outer surface's triangles, wound outward.
        kept: (T,) bool, tets with some volume on the kept side.
        water_matrix: sparse (M, T): vertex water = ``water_matrix @`` tet water (tet values
            averaged onto the nodes by rest volume, `tet_to_node_matrix`, then interpolated
            along the edges).
    """

    edges: np.ndarray
    t: np.ndarray
    section: np.ndarray
    surface: np.ndarray
    kept: np.ndarray
    water_matrix: object

    @classmethod
    def build(cls, rest_nodes, tets, point, normal) -> "Cutaway":
        """Slice at rest by the plane through ``point`` with ``normal`` (pointing into the removed half).

        Arguments:
            rest_nodes: (N, 3). tets: (T, 4), positively oriented.
            point: (3,) a point on the plane. normal: (3,) points into the removed half.

        Returns:
            The `Cutaway`.
        """
        x = np.asarray(rest_nodes, np.float64)
        tets = np.asarray(tets, np.int64)
        n = np.asarray(normal, np.float64)
        n = n / np.linalg.norm(n)
        scale = float(np.ptp(x, axis=0).max()) if len(x) else 1.0
        scale = scale or 1.0
        d = (x - np.asarray(point, np.float64)) @ n  # signed distance; > 0: removed
        d[np.abs(d) <= 1e-12 * scale] = 0.0  # on the plane to rounding: on it (no slivers of 1e-18 m)
        gone = d > 0  # a node on the plane counts as kept (a consistent tie-break)

        def on_edge(k, r):
            """Vertex keys (k, r) of the plane's crossings of edges k (kept) - r (removed); (k, k) is node k."""
            return np.stack([k, r], -1)

        # Marching tets: the section polygon of every tet with nodes on both sides.
        g = gone[tets]
        count = g.sum(1)
        order = np.argsort(g, axis=1, kind="stable")  # kept nodes first, then removed
        srt = np.take_along_axis(tets, order, 1)
        polys = []
        for m, tri_of in ((1, lambda s: [[(s[:, 0], s[:, 3]), (s[:, 1], s[:, 3]), (s[:, 2], s[:, 3])]]),
                          (3, lambda s: [[(s[:, 0], s[:, 1]), (s[:, 0], s[:, 2]), (s[:, 0], s[:, 3])]]),
                          (2, lambda s: [[(s[:, 0], s[:, 2]), (s[:, 0], s[:, 3]), (s[:, 1], s[:, 3])],
                                         [(s[:, 0], s[:, 2]), (s[:, 1], s[:, 3]), (s[:, 1], s[:, 2])]])):
            s = srt[count == m]
            for tri in tri_of(s):
                polys.append(np.stack([on_edge(k, r) for k, r in tri], 1))  # (n, 3, 2)
        section_keys = np.concatenate(polys) if polys else np.zeros((0, 3, 2), np.int64)

        # The outer surface clipped to the kept side, its winding kept.
        bf = face_table(tets)[0]
        gb = gone[bf]
        cb = gb.sum(1)
        surf = [np.stack([np.stack([bf[cb == 0][:, i]] * 2, -1) for i in range(3)], 1)]
        # One kept corner: roll it first -> (a, a|b, a|c).
        f1 = bf[cb == 2]
        f1 = np.take_along_axis(f1, (np.argmin(gb[cb == 2], 1)[:, None] + np.arange(3)) % 3, 1)
        a, b, c = f1.T
        surf.append(np.stack([np.stack([a, a], -1), on_edge(a, b), on_edge(a, c)], 1))
        # One removed corner: roll it first -> (c, a, b); kept polygon (a|c, a, b, b|c).
        f2 = bf[cb == 1]
        f2 = np.take_along_axis(f2, (np.argmax(gb[cb == 1], 1)[:, None] + np.arange(3)) % 3, 1)
        c, a, b = f2.T
        ac, bc = on_edge(a, c), on_edge(b, c)
        aa, bb = np.stack([a, a], -1), np.stack([b, b], -1)
        surf.append(np.stack([ac, aa, bb], 1))
        surf.append(np.stack([ac, bb, bc], 1))
        surface_keys = np.concatenate(surf)

        # Vertices: unique keys; t from the rest distances (0 at a kept node, and where it lies on the plane).
        keys = np.concatenate([section_keys.reshape(-1, 2), surface_keys.reshape(-1, 2)])
        uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
        inverse = inverse.ravel()
        dk, dr = d[uniq[:, 0]], d[uniq[:, 1]]
        cross = uniq[:, 0] != uniq[:, 1]
        t = np.zeros(len(uniq))
        t[cross] = dk[cross] / (dk[cross] - dr[cross])  # dk <= 0 < dr: t in [0, 1)
        # A crossing at t = 0 is the kept node itself: give it that node's vertex (shared ids).
        at_node = cross & (t == 0.0)
        uniq[at_node, 1] = uniq[at_node, 0]
        uniq2, inv2 = np.unique(uniq, axis=0, return_inverse=True)
        t2 = np.zeros(len(uniq2))
        t2[inv2.ravel()] = t
        remap = inv2.ravel()[inverse]
        ns = 3 * len(section_keys)
        section = remap[:ns].reshape(-1, 3)
        surface = remap[ns:].reshape(-1, 3)

        pos = (1 - t2)[:, None] * x[uniq2[:, 0]] + t2[:, None] * x[uniq2[:, 1]]
        tiny = 1e-12 * scale**2  # twice the area below which a triangle is a point or a line (to rounding)

        def keep_good(tris, toward=None):
            tris = tris[(tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])]
            c = _face_normals(pos, tris)
            ok = np.linalg.norm(c, axis=1) > tiny
            tris, c = tris[ok], c[ok]
            if toward is not None:
                flip = c @ toward < 0
                tris[flip] = tris[flip][:, [0, 2, 1]]
            return tris

        m = len(uniq2)
        along = sp.csr_matrix((np.concatenate([1 - t2, t2]), (np.tile(np.arange(m), 2), uniq2.T.ravel())), shape=(m, len(x)))
        water = sp.csr_matrix(along @ tet_to_node_matrix(x, tets))
        return cls(uniq2, t2, keep_good(section, n), keep_good(surface), (d[tets] < 0).any(1), water)

    def vertices(self, positions: np.ndarray) -> np.ndarray:
        """(M, 3) vertex positions for node positions (N, 3)."""
        x = np.asarray(positions, np.float64)
        a, b = self.edges.T
        return (1 - self.t)[:, None] * x[a] + self.t[:, None] * x[b]

    def vertex_water(self, fraction: np.ndarray) -> np.ndarray:
        """(M,) water at the vertices (`water_matrix` @ the (T,) tet water)."""
        return self.water_matrix @ np.asarray(fraction, np.float64)

    def mesh(self, positions: np.ndarray, fraction: np.ndarray, lo: float = 0.0, hi: float = 1.0):
        """A water-coloured pyrender mesh for one frame: the flat section and the clipped surface.

        Arguments:
            positions: (N, 3) node positions.
            fraction: (T,) water relative to the initial content.
            lo, hi: the colour scale's ends.
        """
        import colour
        import pyrender

        x = self.vertices(positions)
        srgb = water_colours(self.vertex_water(fraction), lo, hi)
        linear = np.concatenate([np.asarray(colour.models.eotf_sRGB(srgb)), np.ones((len(x), 1))], 1)  # pyrender: linear
        material = pyrender.MetallicRoughnessMaterial(baseColorFactor=np.ones(4), metallicFactor=0.0, roughnessFactor=0.9)
        prims = []
        # The section: one normal per face (flat, as it is at rest); the surface: smooth vertex normals.
        if len(self.section):
            fn = _face_normals(x, self.section)
            fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
            corners = self.section.ravel()
            prims.append(pyrender.Primitive(positions=x[corners].astype(np.float32), normals=np.repeat(fn, 3, 0).astype(np.float32),
                                            color_0=linear[corners].astype(np.float32), material=material))
        if len(self.surface):
            fn = _face_normals(x, self.surface)  # area-weighted
            vn = np.zeros_like(x)
            for k in range(3):
                np.add.at(vn, self.surface[:, k], fn)
            vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)
            prims.append(pyrender.Primitive(positions=x.astype(np.float32), normals=vn.astype(np.float32),
                                            color_0=linear.astype(np.float32), indices=self.surface.astype(np.uint32),
                                            material=material))
        return pyrender.Mesh(prims)
