"""Skin and rendering: the withering fruit's skin, shaded with pyrender (headless).

The high-res surface is embedded in the tet mesh (`embed_points`), its faces'
crump values (`crump_values`) deepen Sobel wrinkles (`height_to_normals`), its
per-texel water (`rasterize_uv`) blends fresh and withered textures in Oklab,
and `Renderer` draws it; `render_run` does all of it for a run folder::

    from wither_jax.skin import render_run
    render_run("runs/apple", "renders/apple", gif=True, cutaway=True)
"""

from ._colour import OklabBlend as OklabBlend, dryness as dryness, oklab_to_srgb8 as oklab_to_srgb8, srgb_to_cielab as srgb_to_cielab, srgb_to_oklab as srgb_to_oklab
from ._crump import crump_values as crump_values, face_perimeters as face_perimeters
from ._cutaway import Cutaway as Cutaway, colour_bar as colour_bar, water_colours as water_colours
from ._embedding import (
    SkinEmbedding as SkinEmbedding,
    SkinSurface as SkinSurface,
    embed_points as embed_points,
    fit_to_mesh as fit_to_mesh,
    load_surface_obj as load_surface_obj,
    spherical_uv_surface as spherical_uv_surface,
)
from ._media import contact_sheet as contact_sheet, write_frames as write_frames, write_movie as write_movie
from ._normals import height_to_normals as height_to_normals, sobel_gradients as sobel_gradients
from ._renderer import RenderCamera as RenderCamera, Renderer as Renderer, frame_camera as frame_camera, choose_platform as choose_platform, gl_platform as gl_platform, skin_mesh as skin_mesh
from ._run import embedded_apple_surface as embedded_apple_surface, render_run as render_run, skin_for_run as skin_for_run
from ._skin import Skin as Skin, SkinFrame as SkinFrame, SkinLook as SkinLook
from ._skin_water import UVRaster as UVRaster, rasterize_uv as rasterize_uv
from ._spots import SpotField as SpotField, make_spots as make_spots
from ._textures import SkinTextures as SkinTextures, default_textures as default_textures, fruit_textures as fruit_textures, load_textures as load_textures
