"""Rendering reference images with pyrender (tests only)."""

import dataclasses
import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402
import pyrender  # noqa: E402
import trimesh  # noqa: E402


def pyrender_camera(camera):
    cam = pyrender.PerspectiveCamera(yfov=float(camera.yfov), znear=float(camera.znear), zfar=float(camera.zfar),
                                     aspectRatio=camera.width / camera.height)
    return cam, np.asarray(camera.pose, dtype=float)


def render_mask(mesh, camera, supersample: int = 4):
    """pyrender's mask of `mesh`: pixels whose coverage is >= 1/2.

    pyrender renders into a 4x multisampled framebuffer. Its depth output is
    one of those samples (measured: at offset (0.375, 0.875) px from the
    pixel's top-left corner, not at the centre), so a depth-based mask is
    shifted by a fraction of a pixel; the resolved colour of a white,
    unlit object on black is the 4-sample coverage, centred on the pixel
    centre. With 4 samples, a quarter of the outline's pixels tie at exactly
    1/2 (+1.2 % area on a 50-px pear if counted in, -1.3 % if not), so the
    coverage is taken at ``supersample`` x the resolution and averaged over
    each pixel's block (4 s^2 samples). Back faces are culled: wind triangles
    outward.
    """
    m = mesh.copy()
    m.visual = trimesh.visual.ColorVisuals(m, face_colors=np.tile([255, 255, 255, 255], (len(m.faces), 1)))
    s = int(supersample)
    big = dataclasses.replace(camera, width=camera.width * s, height=camera.height * s)
    rgb, _ = render_color([(m, np.eye(4))], big)
    cover = rgb[..., 0].astype(np.float64).reshape(camera.height, s, camera.width, s).mean(axis=(1, 3))
    return cover >= 127.5


def render_color(meshes, camera, bg_color=(0, 0, 0)):
    """Flat-shaded colour render of (mesh, pose) pairs and its object mask."""
    scene = pyrender.Scene(bg_color=np.r_[np.asarray(bg_color, float), 1.0], ambient_light=np.ones(3))
    for m, pose in meshes:
        scene.add(pyrender.Mesh.from_trimesh(m, smooth=False), pose=pose)
    cam, cpose = pyrender_camera(camera)
    scene.add(cam, pose=cpose)
    r = pyrender.OffscreenRenderer(camera.width, camera.height)
    try:
        rgb, depth = r.render(scene, flags=pyrender.RenderFlags.FLAT)
    finally:
        r.delete()
    return rgb, depth


def iou(a, b):
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    return (a & b).sum() / max((a | b).sum(), 1)
