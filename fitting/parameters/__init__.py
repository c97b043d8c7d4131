"""What a fit may change: the fitted parameters' specs and space, and the skin's loss-multiplier patches."""

from ._parameters import FIT_PARAMETERS, ParameterSpace, ParameterSpec, parse_parameter_names
from ._patches import SkinPatches, make_patches, patch_to_faces, smoothness_residuals

__all__ = ["FIT_PARAMETERS", "ParameterSpace", "ParameterSpec", "parse_parameter_names",
           "SkinPatches", "make_patches", "patch_to_faces", "smoothness_residuals"]
