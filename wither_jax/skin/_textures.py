"""Skin textures on disk: fresh and withered colour images and a wrinkle height map."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._errors import WitherInputError


@dataclass(frozen=True)
class SkinTextures:
    """The colour textures and height map of one fruit.

    Attributes:
        fresh: (H, W, 3) uint8 sRGB, the fresh skin.
        withered: (H, W, 3) uint8 sRGB, the fully withered skin.
        height: (H', W') float64 in [0, 1], wrinkle height (bright = high).
        source: where they came from.
    """

    fresh: np.ndarray
    withered: np.ndarray
    height: np.ndarray
    source: str


def _read_image(path: Path, what: str) -> np.ndarray:
    import imageio.v3 as iio

    if not path.is_file():
        raise WitherInputError(f"{what} texture not found: {path}")
    try:
        # Read the bytes first: imageio leaks the open file when decoding fails.
        data = path.read_bytes()
        img = np.asarray(iio.imread(data, extension=path.suffix.lower() or None))
    except Exception as e:  # imageio/pillow raise many types for broken files
        raise WitherInputError(f"cannot read {what} texture {path}: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}".rstrip(": ")) from None
    if img.ndim not in (2, 3) or img.shape[0] < 2 or img.shape[1] < 2:
        raise WitherInputError(f"{what} texture {path} is not a 2-D image (shape {img.shape})")
    return img


def _as_rgb8(img: np.ndarray, path: Path, what: str) -> np.ndarray:
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.shape[2] not in (3, 4):
        raise WitherInputError(f"{what} texture {path} has {img.shape[2]} channels; use RGB or RGBA")
    img = img[..., :3]
    if img.dtype == np.uint16:
        img = (img.astype(np.float64) / 257.0).round()
    elif img.dtype.kind == "f":
        img = np.clip(img, 0, 1) * 255.0
    return np.ascontiguousarray(img.astype(np.uint8))


def _as_height(img: np.ndarray) -> np.ndarray:
    if img.ndim == 3:
        img = img[..., :3].mean(axis=2) if img.shape[2] >= 3 else img[..., 0]
    if img.dtype == np.uint8:
        return img / 255.0
    if img.dtype == np.uint16:
        return img / 65535.0
    h = img.astype(np.float64)
    span = np.ptp(h)
    return (h - h.min()) / span if span > 0 else np.zeros_like(h)


def load_textures(fresh: str | Path, withered: str | Path, height: str | Path | None = None) -> SkinTextures:
    """Read a fruit's textures.

    Arguments:
        fresh: colour image of the fresh skin (PNG/JPEG; RGB, RGBA or gray).
        withered: colour image of the withered skin.
        height: optional gray height map (8/16-bit or float); none: flat.

    Returns:
        The `SkinTextures`.

    Raises:
        WitherInputError: a file is missing or unreadable.
    """
    fp, wp = Path(fresh), Path(withered)
    f = _as_rgb8(_read_image(fp, "fresh"), fp, "fresh")
    w = _as_rgb8(_read_image(wp, "withered"), wp, "withered")
    if height is None:
        h = np.zeros((16, 16))
    else:
        hp = Path(height)
        h = _as_height(_read_image(hp, "height"))
    return SkinTextures(f, w, h, f"{fp.parent}" if fp.parent == wp.parent else f"{fp}, {wp}")


def fruit_textures(name: str) -> SkinTextures | None:
    """The packaged textures of the preset fruit ``name`` (`wither_jax.fruit_files`; 256²), or None for a fruit without any."""
    from .._loading import fruit_files

    files = fruit_files(name)
    if files is None:
        return None
    t = load_textures(files.fresh, files.withered, files.height)
    return SkinTextures(t.fresh, t.withered, t.height, f"packaged {name} textures")


def default_textures() -> SkinTextures:
    """The packaged apple textures (fresh, withered, height; 256²)."""
    return fruit_textures("apple")


def textures_beside(surface: Path) -> SkinTextures | None:
    """Textures named by a ``fruit.toml`` beside a surface, or ``fresh/withered/height.png`` there; None if absent.

    Raises:
        WitherInputError: ``fruit.toml`` names a texture that is missing or unreadable.
    """
    folder = Path(surface).parent
    names = {"fresh_texture": "fresh.png", "withered_texture": "withered.png", "height_map": "height.png"}
    toml_path = folder / "fruit.toml"
    if toml_path.is_file():
        import tomllib

        try:
            meta = tomllib.loads(toml_path.read_text())
        except (OSError, ValueError) as e:
            raise WitherInputError(f"cannot read {toml_path}: {e}") from None
        if "fresh_texture" in meta or "withered_texture" in meta:
            paths = {k: folder / str(meta.get(k, v)) for k, v in names.items()}
            h = paths["height_map"] if "height_map" in meta or paths["height_map"].is_file() else None
            return load_textures(paths["fresh_texture"], paths["withered_texture"], h)
    if (folder / "fresh.png").is_file() and (folder / "withered.png").is_file():
        h = folder / "height.png"
        return load_textures(folder / "fresh.png", folder / "withered.png", h if h.is_file() else None)
    return None
