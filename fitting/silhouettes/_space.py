"""A silhouette fit's solver vector (`FitSpace`: the physics, the image offsets, the poses) and its
observed data (`SilhouetteData`: the masks, their distance maps and weights, and any scale readings)."""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float
from wither_jax import WitherInputError

from ._manifest import check_mask
from ..parameters._parameters import ParameterSpace
from ._registration import Registration
from ._loss import boundary_distance_map, outline_distance, soft_target



class SilhouetteData(eqx.Module):
    """Observed masks as arrays (one entry per observation; sizes may differ per camera), and
    optionally scale readings fitted with them.

    Attributes:
        masks: per observation, (H, W) target in [0, 1] (the mask, or its `soft_target`;
            above 1/2 exactly on the mask either way).
        dist: per observation, (H, W) distance to the mask / image diagonal.
        weights: (n_obs,) ``1 / sqrt(mask area)``.
        times_s: (n_obs,) observation times.
        mass_times_s: (k,) times of the scale readings, or None (no mass rows).
        mass_kg: (k,) the readings, kg.
        mass_weights: (k,) each reading's row weight (its noise relative to the silhouettes').
        rows: per observation, the flat indices of the pixels whose residuals are rows of
            the fit (the band about the mask's outline, `band_rows`), or None: every pixel.
    """

    masks: tuple
    dist: tuple
    weights: Float[Array, " n"]
    times_s: Float[Array, " n"]
    mass_times_s: Float[Array, " k"] | None = None
    mass_kg: Float[Array, " k"] | None = None
    mass_weights: Float[Array, " k"] | None = None
    rows: tuple | None = None

    def pick(self, i: int, image):
        """Observation ``i``'s rows of an (H, W) ``image``: (rows,)."""
        return self.pick_rows(i, image.reshape(-1))

    def pick_rows(self, i: int, a):
        """Observation ``i``'s rows of ``a``, whose first axis runs over the image's pixels (H*W, ...)."""
        return a if self.rows is None else a[self.rows[i]]

    @property
    def n_mass(self) -> int:
        return 0 if self.mass_times_s is None else int(self.mass_times_s.shape[0])


class FitSpace(eqx.Module):
    """The solver's vector of a silhouette fit: the physics, then the image offsets, then the poses.

    Behaves like a `ParameterSpace` for `fitting.solvers.solve` (``size``, ``start``,
    ``start_box``, ``names``, ``apply``, ...) over the whole vector; the
    physics' own space is ``physics``.

    Attributes:
        physics: the `ParameterSpace` of the physical parameters (first ``physics.size`` components).
        offset_cameras: names of the offsets, in order: components ``physics.size + 2 k`` (dx)
            and ``+ 1`` (dy) are offset ``k``'s, in pixels (a camera's name, or ``"shared"``
            for one offset of every camera).
        registration: the `fitting.Registration` whose poses follow the offsets
            (its ``components`` per time), or None.
    """

    physics: ParameterSpace
    offset_cameras: tuple = eqx.field(static=True, default=())
    registration: Registration | None = eqx.field(static=True, default=None)

    @property
    def names(self) -> tuple:
        """The physical parameter names (the offsets and poses are nuisances, not named parameters)."""
        return self.physics.names

    @property
    def patches(self):
        return self.physics.patches

    @property
    def n_physics(self) -> int:
        return self.physics.size

    @property
    def n_offset(self) -> int:
        """Number of offset components (2 per entry of ``offset_cameras``)."""
        return 2 * len(self.offset_cameras)

    @property
    def n_pose(self) -> int:
        """Number of pose components (4 per registered time)."""
        return 0 if self.registration is None else len(self.registration.components) * len(self.registration.times_s)

    @property
    def n_nuisance(self) -> int:
        return self.n_offset + self.n_pose

    @property
    def size(self) -> int:
        """Length of the solver's vector."""
        return self.physics.size + self.n_nuisance

    def nuisance_start(self) -> np.ndarray:
        """(n_nuisance,) the offsets' start (0 px), then the poses' (the registration's start)."""
        poses = [] if self.registration is None else [v for s in self.registration.start for v in s]
        return np.concatenate([np.zeros(self.n_offset), np.asarray(poses, float)])

    @property
    def start(self):
        """(size,) the physics' start (CLI units), then `nuisance_start`."""
        return jnp.concatenate([self.physics.start, jnp.asarray(self.nuisance_start(), self.physics.start.dtype)])

    def slices(self) -> dict:
        """The physics' components by name (as `ParameterSpace.slices`)."""
        return self.physics.slices()

    def offset_labels(self) -> list[str]:
        """``image_offset[CAMERA].x``, ``.y`` per offset component."""
        return [f"image_offset[{c}].{a}" for c in self.offset_cameras for a in "xy"]

    def labels(self) -> list[str]:
        """One label per component: the physics' labels, then `offset_labels`, then the poses'."""
        return self.physics.labels() + self.offset_labels() + ([] if self.registration is None else self.registration.labels())

    def apply(self, params, x):
        """``params`` with the physics set from ``x``'s first components (`ParameterSpace.apply`)."""
        return self.physics.apply(params, x[: self.physics.size])

    def start_box(self, decades: float = 1.0):
        """The physics' multi-start box; every start has the nuisances at their start."""
        lo, hi = self.physics.start_box(decades)
        z = self.nuisance_start()
        return np.concatenate([lo, z]), np.concatenate([hi, z])



def band_rows(mask, band: float | None) -> np.ndarray:
    """Flat indices of the pixels of ``mask`` within ``band`` px of its outline
    (`outline_distance`), every pixel if ``band`` is None or the mask is empty or full."""
    m = np.asarray(mask, bool)
    if band is None or not m.any() or m.all():
        return np.arange(m.size, dtype=np.int32)
    return np.flatnonzero(outline_distance(m) <= band).astype(np.int32)


def silhouette_data(cameras: dict, observations, dtype, *, sigma: float | None = None,
                    band: float | None = None) -> SilhouetteData:
    """The `SilhouetteData` of observations (checks each mask's size against its camera).

    Arguments:
        cameras: `Camera`s by name.
        observations: the `Observation`s.
        dtype: floating dtype of the arrays.
        sigma: if given, the targets are the masks drawn with the contour
            rasteriser's profile at this sigma (`soft_target`); else the binary masks.
        band: if given, only the pixels within this many px of each mask's outline are rows
            of the fit (`band_rows`); else every pixel.

    Returns:
        The `SilhouetteData`.
    """
    masks, dist, w = [], [], []
    for i, o in enumerate(observations):
        cam = cameras[o.camera]
        m = np.asarray(o.mask).astype(bool)
        if m.shape != (cam.height, cam.width):
            raise WitherInputError(f"observation {i} (camera {o.camera!r}, t = {o.time_s:g} s): mask is "
                                   f"{m.shape[1]}x{m.shape[0]} but the camera is {cam.width}x{cam.height}")
        check_mask(m, f"observation {i} (camera {o.camera!r}, t = {o.time_s:g} s)")
        masks.append(jnp.asarray(m if sigma is None else soft_target(m, sigma, o.coverage), dtype))
        dist.append(jnp.asarray(boundary_distance_map(m), dtype))
        w.append(1.0 / math.sqrt(m.sum()))
    rows = None if band is None else tuple(jnp.asarray(band_rows(o.mask, band)) for o in observations)
    return SilhouetteData(masks=tuple(masks), dist=tuple(dist), weights=jnp.asarray(w, dtype),
                          times_s=jnp.asarray([o.time_s for o in observations], dtype), rows=rows)
