"""Headless pyrender: the OpenGL platform, a framing camera, three-point lights, shaded skin frames.

The default lights are photometric: a matte surface facing the camera renders
at its albedo (see `photometric_intensity`), so the skin's rendered colour can
be checked against measured CIE L*a*b* (``tests/test_render_exposure.py``).

pyrender picks its OpenGL platform from ``PYOPENGL_PLATFORM`` when PyOpenGL is
first imported, so the choice (EGL, else OSMesa) is made before that import
and cannot change afterwards in the same process.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
from dataclasses import dataclass

import numpy as np

from .._errors import WitherInputError

_INSTALL_HINT = ("install Mesa's EGL (apt-get install libegl1 libgl1-mesa-dri) or OSMesa (apt-get install libosmesa6), "
                 "then set PYOPENGL_PLATFORM=egl or osmesa")
_LIBS = {"egl": ("EGL", "libEGL.so.1"), "osmesa": ("OSMesa", "libOSMesa.so.8")}


def _loadable(platform: str) -> bool:
    name, soname = _LIBS[platform]
    for candidate in (ctypes.util.find_library(name), soname):
        if candidate:
            try:
                ctypes.CDLL(candidate)
                return True
            except OSError:
                pass
    return False


def choose_platform(requested: str, loadable=_loadable) -> str:
    """The platform to use: ``requested`` if loadable, else EGL, else OSMesa.

    Arguments:
        requested: the value of ``PYOPENGL_PLATFORM`` ('' if unset).
        loadable: predicate telling whether a platform's library loads.

    Raises:
        WitherInputError: neither EGL nor OSMesa can be loaded (names what to install).
    """
    requested = requested.lower()
    if requested and requested not in _LIBS:
        return requested  # e.g. a desktop 'glx' the user asked for
    for platform in dict.fromkeys(p for p in (requested, "egl", "osmesa") if p):
        if loadable(platform):
            return platform
    raise WitherInputError(f"no headless OpenGL platform found; {_INSTALL_HINT}")


def gl_platform() -> str:
    """Choose the headless OpenGL platform (``egl``, else ``osmesa``), set it, and return it.

    Honours ``PYOPENGL_PLATFORM`` if it names a loadable library. Once PyOpenGL
    is imported the platform is fixed, and this returns what is in effect.

    Raises:
        WitherInputError: neither EGL nor OSMesa can be loaded (names what to install).
    """
    requested = os.environ.get("PYOPENGL_PLATFORM", "")
    if "OpenGL" in sys.modules:
        return requested or "default"
    platform = choose_platform(requested)
    os.environ["PYOPENGL_PLATFORM"] = platform
    return platform


@dataclass(frozen=True)
class RenderCamera:
    """A framing camera for pyrender renders (z-up scenes; the image size is the renderer's).

    Not `fitting.Camera`, the image-sized pinhole that silhouettes are fitted through.

    Attributes:
        pose: (4, 4) camera-to-world (pyrender: looks along its -z, y up).
        yfov: vertical field of view, radians.
        znear, zfar: clip distances, metres.
        target: (3,) the point it looks at.
    """

    pose: np.ndarray
    yfov: float
    znear: float
    zfar: float
    target: np.ndarray


def look_at_z_up(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera/light pose at ``eye`` looking at ``target`` with z up (pyrender convention: looks along -z).

    Not `fitting.look_at`, whose ``up`` defaults to +y.
    """
    eye, target, up = (np.asarray(a, np.float64) for a in (eye, target, up))
    z = eye - target
    z /= np.linalg.norm(z)
    x = np.cross(up, z)
    if np.linalg.norm(x) < 1e-9:  # looking straight along up
        x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, eye
    return pose


def frame_camera(vertices: np.ndarray, azimuth_deg: float = -60.0, elevation_deg: float = 20.0,
                 yfov_deg: float = 22.5, margin: float = 1.12) -> RenderCamera:
    """A camera that frames the whole of ``vertices`` (bounding sphere, with a margin).

    Frame the rest shape once and keep the camera for a whole time-lapse, so
    shrinking shows as shrinking. The narrow default field of view keeps the
    perspective mild (silhouette area ~ size², within ~1 %).

    Arguments:
        vertices: (V, 3) points to frame (z is up).
        azimuth_deg: camera direction around z, degrees (0: from +x).
        elevation_deg: camera height above the equator, degrees.
        yfov_deg: vertical field of view, degrees.
        margin: the bounding sphere's radius times this fills the view.

    Returns:
        The `RenderCamera`.
    """
    v = np.asarray(vertices, np.float64)
    centre = 0.5 * (v.min(0) + v.max(0))
    radius = float(np.linalg.norm(v - centre, axis=1).max())
    yfov = np.radians(yfov_deg)
    dist = radius * margin / np.sin(yfov / 2)
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    direction = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    pose = look_at_z_up(centre + dist * direction, centre)
    return RenderCamera(pose, float(yfov), max(dist - 3 * radius, 0.01 * dist), dist + 3 * radius, centre)


# Exposure. pyrender's mesh.frag shades a dielectric (metallic 0) texel of linear albedo rho as
#   out = sum_i I_i max(n.l_i, 0) [(1 - F) c_diff / pi + specular_i] + ambient * rho,   c_diff = 0.96 rho,
# (a directional light of intensity I is an irradiance I on a surface facing it; a Lambertian
# BRDF is albedo / pi), F = 0.04 (Schlick's f0; the light-view angles of the rig are too small to
# raise it), and writes pow(out, 1 / 2.2) (the texture was decoded with the sRGB curve). Leaving
# out the specular sheen, a patch facing the camera (n = z) renders at rho when
#   DIFFUSE_GAIN / pi * sum_i I_i max(z.l_i, 0) + ambient = 1,   DIFFUSE_GAIN = 0.96 * 0.96,
# i.e. the lights' irradiance on it is pi (1 - ambient) / DIFFUSE_GAIN. The sheen (a few
# thousandths to ~0.02 linear) and the 2.2 curve lift dark albedos a little (tests/test_render_exposure.py).
DIFFUSE_GAIN = 0.96 * 0.96
# Key, fill and rim, in camera axes (right x, up y, towards the camera z), and their intensity ratios.
LIGHT_RIG = (((-0.55, 0.55, 0.75), 1.0),  # key: front left, above
             ((0.6, 0.1, 0.85), 0.4),  # fill: front right, low, weaker
             ((0.3, 0.6, -0.9), 0.8))  # rim: behind, above (lights only the silhouette's edge)


def photometric_intensity(ambient: float = 0.12, rig=LIGHT_RIG) -> float:
    """The key light's intensity that exposes a camera-facing Lambertian patch at its albedo.

    Solves ``DIFFUSE_GAIN / pi * key * sum_i ratio_i max(z.l_i, 0) + ambient = 1``
    (see the derivation above `DIFFUSE_GAIN`): the directional lights
    supply the ``1 - ambient`` of the exposure that the ambient does not. With
    the default rig and ambient 0.12 the key's intensity is about 2.94 (the
    key-plus-fill irradiance on the patch, pi * 0.88 / 0.9216 = 3.00).

    Raises:
        WitherInputError: ``ambient`` is not in [0, 1).
    """
    if not (0.0 <= ambient < 1.0):
        raise WitherInputError(f"ambient must be in [0, 1) of the exposure, got {ambient!r}")
    facing = sum(ratio * max(d[2] / np.linalg.norm(d), 0.0) for d, ratio in rig)
    return float(np.pi * (1.0 - ambient) / (DIFFUSE_GAIN * facing))


def three_point_lights(camera: RenderCamera, intensity: float | None = None, ambient: float = 0.12):
    """Key, fill and rim directional lights placed relative to the camera (`LIGHT_RIG`).

    Arguments:
        camera: the `RenderCamera` they light for.
        intensity: the key light's intensity (fill and rim are fixed fractions
            of it); default `photometric_intensity` of ``ambient``, so that a
            matte surface facing the camera renders at its albedo.
        ambient: the scene's ambient level the default intensity allows for.

    Returns:
        list of ``(pyrender.DirectionalLight, pose)``.
    """
    import pyrender

    if intensity is None:
        intensity = photometric_intensity(ambient)
    axes = camera.pose[:3, :3]  # columns: right, up, towards the camera
    t = camera.target
    lights = []
    for direction, ratio in LIGHT_RIG:
        d = axes @ np.asarray(direction, np.float64)
        d /= np.linalg.norm(d)
        lights.append((pyrender.DirectionalLight(color=np.ones(3), intensity=intensity * ratio), look_at_z_up(t + d, t)))
    return lights


def skin_mesh(frame) -> "object":
    """A textured, normal-mapped pyrender mesh of a `SkinFrame`."""
    import pyrender

    def tex(img):
        return pyrender.Texture(source=img, source_channels="RGB")

    material = pyrender.MetallicRoughnessMaterial(
        baseColorTexture=tex(frame.base_color),
        normalTexture=tex(frame.normal_map),
        # glTF packing (G roughness, B metallic): pyrender's shader reads roughness from the texture's
        # first channel and metallic from its second, and only a "GB" Texture picks those out; an "RGB"
        # one would read roughness 0 and metallic = the roughness (a dark, mirror-like skin).
        metallicRoughnessTexture=pyrender.Texture(source=frame.metallic_roughness, source_channels="GB"),
        metallicFactor=1.0,  # x the texture's metallic channel, which is 0
        roughnessFactor=1.0,
    )
    prim = pyrender.Primitive(positions=frame.vertices, normals=frame.normals, texcoord_0=frame.uv,
                              indices=np.asarray(frame.faces, np.uint32), material=material)
    return pyrender.Mesh([prim])


class Renderer:
    """An offscreen pyrender renderer of a fixed size, reused for many frames.

    Arguments:
        size: image side in pixels.
        background: RGB in [0, 1].
        ambient: the share of a camera-facing patch's exposure that comes from
            ambient light, in [0, 1); the default lights (`three_point_lights`)
            supply the rest, so a matte surface facing the camera renders at
            its albedo whatever the share.

    Raises:
        WitherInputError: no OpenGL platform, or no context can be created;
            ``ambient`` out of range.
    """

    def __init__(self, size: int = 512, background=(1.0, 1.0, 1.0), ambient: float = 0.12):
        if not (isinstance(size, (int, np.integer)) and 16 <= size <= 4096):
            raise WitherInputError(f"image size must be an integer in 16..4096, got {size!r}")
        photometric_intensity(ambient)  # checks its range
        platform = gl_platform()
        try:
            import pyrender

            self._r = pyrender.OffscreenRenderer(int(size), int(size))
        except WitherInputError:
            raise
        except Exception as e:  # PyOpenGL raises many types when no context can be made
            msg = str(e).splitlines()[0] if str(e) else type(e).__name__
            raise WitherInputError(f"cannot open an OpenGL context (PYOPENGL_PLATFORM={platform}): {msg}; {_INSTALL_HINT}") from None
        self.size = int(size)
        self.background = np.r_[np.asarray(background, float), 1.0]
        self.ambient = ambient

    def render(self, meshes, camera: RenderCamera, lights=None, flat: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Render pyrender meshes (or ``(mesh, pose)`` pairs) from ``camera``.

        Arguments:
            meshes: list of ``pyrender.Mesh`` or ``(mesh, pose)``.
            camera: the `RenderCamera`.
            lights: ``(light, pose)`` list; default `three_point_lights`.
            flat: unlit colours (for masks and colour-coded views).

        Returns:
            ``(rgb, depth)``: (S, S, 3) uint8 and (S, S) float32 (0 = background).
        """
        import pyrender

        scene = pyrender.Scene(bg_color=self.background, ambient_light=np.full(3, self.ambient))
        for m in meshes:
            mesh, pose = m if isinstance(m, tuple) else (m, np.eye(4))
            scene.add(mesh, pose=pose)
        scene.add(pyrender.PerspectiveCamera(yfov=camera.yfov, znear=camera.znear, zfar=camera.zfar, aspectRatio=1.0), pose=camera.pose)
        for light, pose in (three_point_lights(camera, ambient=self.ambient) if lights is None else lights):
            scene.add(light, pose=pose)
        flags = pyrender.RenderFlags.FLAT if flat else pyrender.RenderFlags.NONE
        rgb, depth = self._r.render(scene, flags=flags)
        return np.ascontiguousarray(rgb), depth

    def close(self) -> None:
        """Free the OpenGL context."""
        if getattr(self, "_r", None) is not None:
            self._r.delete()
            self._r = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
