"""What a silhouette fit compares and what else it fits: declared option objects, checked when made."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from wither_jax import WitherInputError

from ._registration import Registration

IMAGE_OFFSETS = ("camera", "shared", "none")


def image_offset_mode(value) -> str:
    """``"camera"``, ``"shared"`` or ``"none"`` from an image-offset option (True is ``"camera"``, False ``"none"``)."""
    if isinstance(value, (bool, np.bool_)):
        return "camera" if value else "none"
    if value in IMAGE_OFFSETS:
        return value
    raise WitherInputError(f"image_offset must be True, False, 'camera', 'shared' or 'none', got {value!r}")


@dataclasses.dataclass(frozen=True)
class LossOptions:
    """How a silhouette fit draws its prediction and weighs it against the observations.

    Attributes:
        sigma: the rasteriser's sharpness, squared pixels.
        contour_weight: the weight of the distance-transform contour term (0: off).
        target: ``"soft"`` (default): each mask drawn with the rasteriser's own blur profile
            (`fitting.silhouettes.soft_target`), so the truth's silhouette fits it and the blur
            adds no curvature-dependent bias; ``"binary"``: the masks as they are (on a pear
            the blur alone moved D by -8 % and Ks by +1 %).
        smoothness: the loss-multiplier prior's weight (None: `silhouette_smoothness`,
            `SILHOUETTE_SMOOTHNESS` = 1e-5 for 128^2 masks, scaled by 128^2 / pixels). It is in
            units of the misfit, whose observations are scaled by 1/area: as a Gaussian prior
            of std tau on neighbouring patches' log ratios against per-pixel noise sigma_px^2,
            it is sigma_px^2 / (A tau^2) for masks of A pixels. A weight of 0.01 at 128^2
            charged a planted x5 cut 16x what it gained in the silhouettes and shrank it to x1.3.
        cull_backfaces: rasterise only front faces (exact for a closed, outward-wound skin; half the work).
        mass_sigma_kg: the scale readings' one-sigma noise where their curve has no
            uncertainty column (None: 0.5 g, a kitchen scale that reads whole grams).
        band: fit only the pixels within this many px of each mask's outline (None: every
            pixel). The others are saturated (0 or 1 beyond the rasteriser's cutoff,
            ``sqrt(20 sigma)`` px) wherever the fitted outline stays within ``band`` less the
            cutoff of the mask's, and then add nothing to the loss or its Jacobian. That is
            checked at the solution; if any of them is not fitted exactly, the fit goes on
            from there with every pixel (``stats["band_fell_back"]``). What makes fitting
            at a photo's own resolution affordable: the rows, and so the Jacobian, grow with
            the outline's length, not the image's area.
    """

    sigma: float = 1.0
    contour_weight: float = 0.0
    target: str = "soft"
    smoothness: float | None = None
    cull_backfaces: bool = True
    mass_sigma_kg: float | None = None
    band: float | None = None

    def __post_init__(self):
        if not (math.isfinite(self.sigma) and self.sigma > 0):
            raise WitherInputError(f"sigma must be a positive number of px^2, got {self.sigma!r}")
        if self.band is not None and (isinstance(self.band, bool) or not isinstance(self.band, (int, float))
                                      or not math.isfinite(self.band) or self.band < math.sqrt(20 * self.sigma)):
            raise WitherInputError(f"band must be None or a number of px at least the rasteriser's cutoff "
                                   f"sqrt(20 sigma) = {math.sqrt(20 * self.sigma):.3g}, got {self.band!r}")
        if not (math.isfinite(self.contour_weight) and self.contour_weight >= 0):
            raise WitherInputError(f"contour_weight must be a number >= 0, got {self.contour_weight!r}")
        if self.target not in ("soft", "binary"):
            raise WitherInputError(f"target must be 'soft' or 'binary', got {self.target!r}")
        if self.smoothness is not None and not (math.isfinite(self.smoothness) and self.smoothness >= 0):
            raise WitherInputError(f"smoothness must be a number >= 0, got {self.smoothness!r}")
        if self.mass_sigma_kg is not None and not (math.isfinite(self.mass_sigma_kg) and self.mass_sigma_kg > 0):
            raise WitherInputError(f"mass_sigma_kg must be a positive number of kg, got {self.mass_sigma_kg!r}")


@dataclasses.dataclass(frozen=True)
class NuisanceOptions:
    """What a silhouette fit fits beside the physics, and reports apart from it.

    Attributes:
        image_offset: a sub-pixel image offset ``(dx, dy)`` per observed camera (``"camera"``,
            or True: the default), one for every camera (``"shared"``: photos from one lens),
            or none (``"none"``, or False). Values and intervals are in
            ``report.stats["image_offset"]`` (and so in fit.json) and in
            ``SilhouetteFit.image_offset``; ``report.x`` holds the physics, then the offsets.
        registration: a `fitting.Registration`: a rigid pose (turn about the vertical,
            translation) per listed time (the fruit put back on the board differently each
            day; `fitting.initial_registration` starts it from the masks). Values and intervals
            in ``report.stats["poses"]`` and ``SilhouetteFit.poses``. With
            ``registration.scale`` each time's size is a nuisance too, so that the physics is
            measured by scale readings (``mass`` is then required) and the silhouettes give the
            shape, the poses and the deformation.
    """

    image_offset: bool | str = "camera"
    registration: Registration | None = None

    def __post_init__(self):
        object.__setattr__(self, "image_offset", image_offset_mode(self.image_offset))
        if self.registration is not None and not isinstance(self.registration, Registration):
            raise WitherInputError("registration must be a fitting.Registration (see fitting.initial_registration)")
