"""Writing images and movies: PNG frames, GIF, MP4 (imageio), before/after contact sheets."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from .._errors import WitherInputError

MOVIE_FORMATS = ("gif", "mp4")


def check_movie_formats(formats) -> tuple[str, ...]:
    """Validate movie formats before any rendering (MP4 needs imageio-ffmpeg).

    Arguments:
        formats: iterable of format names (case-insensitive), e.g. ``("gif", "mp4")``.

    Returns:
        The formats, lower case, deduplicated.

    Raises:
        WitherInputError: an unknown format, or MP4 without imageio-ffmpeg.
    """
    out = []
    for f in formats:
        name = str(f).lower().lstrip(".")
        if name not in MOVIE_FORMATS:
            raise WitherInputError(f"unknown output format {f!r}; choose from {', '.join(MOVIE_FORMATS)} (frames are always PNG)")
        if name not in out:
            out.append(name)
    if "mp4" in out:
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise WitherInputError("MP4 output needs the imageio-ffmpeg package: pip install imageio-ffmpeg (or write GIF movies instead)") from None
    return tuple(out)


def write_png(path: str | Path, image: np.ndarray) -> Path:
    """Write one uint8 image as PNG."""
    import imageio.v3 as iio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, np.asarray(image, np.uint8))
    return path


def write_frames(folder: str | Path, frames, prefix: str = "frame") -> list[Path]:
    """Write frames as ``folder/prefix_0000.png`` ...; returns the paths."""
    return [write_png(Path(folder) / f"{prefix}_{i:04d}.png", f) for i, f in enumerate(frames)]


def write_movie(path: str | Path, frames, fps: float = 8.0) -> Path:
    """Write frames as a GIF (looping) or MP4 (H.264), chosen by the file suffix.

    Raises:
        WitherInputError: an unknown suffix, or MP4 without imageio-ffmpeg.
    """
    import imageio.v3 as iio

    path = Path(path)
    (fmt,) = check_movie_formats([path.suffix or "?"])
    frames = [np.asarray(f, np.uint8) for f in frames]
    if not frames:
        raise WitherInputError(f"no frames to write to {path}")
    if fmt == "gif":
        iio.imwrite(path, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
    else:
        # H.264 wants even sides.
        h, w = (s - s % 2 for s in frames[0].shape[:2])
        with warnings.catch_warnings():
            # imageio-ffmpeg starts ffmpeg with subprocess (fork + exec at once); JAX's
            # warning about fork in a multithreaded process does not apply to that.
            warnings.filterwarnings("ignore", message="os.fork\\(\\) was called", category=RuntimeWarning)
            iio.imwrite(path, np.stack([f[:h, :w] for f in frames]), extension=".mp4", fps=fps, codec="libx264", macro_block_size=1)
    return path


def contact_sheet(images, col_labels=None, row_labels=None, title: str | None = None) -> np.ndarray:
    """A grid of images with labels (before/after, thesis Fig. 17-19 style).

    Arguments:
        images: list of rows, each a list of (H, W, 3) uint8 images of equal size.
        col_labels: a label per column (e.g. ``"day 0"``, ``"day 30"``).
        row_labels: a label per row (e.g. the view).
        title: optional title.

    Returns:
        (H', W', 3) uint8.
    """
    # A bare Figure on an Agg canvas: no pyplot, so the caller's backend is left alone.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = [list(r) for r in images]
    n_r, n_c = len(rows), max(len(r) for r in rows)
    h, w = rows[0][0].shape[:2]
    scale = 2.6  # inches per tile
    top = 0.35 if (col_labels or title) else 0.05
    fig = Figure(figsize=(scale * n_c * w / h + (0.4 if row_labels else 0.0), scale * n_r + top + (0.3 if title else 0)), dpi=max(100, h / scale))
    FigureCanvasAgg(fig)
    for i, row in enumerate(rows):
        for j, img in enumerate(row):
            ax = fig.add_subplot(n_r, n_c, i * n_c + j + 1)
            ax.imshow(img)
            ax.set_xticks([])
            ax.set_yticks([])
            for s in ax.spines.values():
                s.set_visible(False)
            if i == 0 and col_labels:
                ax.set_title(col_labels[j], fontsize=11)
            if j == 0 and row_labels:
                ax.set_ylabel(row_labels[i], fontsize=10)
    if title:
        fig.suptitle(title, fontsize=12)
    fig.tight_layout(pad=0.3)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def add_side_bar(image: np.ndarray, bar: np.ndarray) -> np.ndarray:
    """Put a colour bar (same height or shorter) to the right of an image (white padding)."""
    h = image.shape[0]
    b = bar[:h]
    if b.shape[0] < h:
        pad = np.full((h - b.shape[0],) + b.shape[1:], 255, np.uint8)
        b = np.concatenate([b, pad])
    return np.concatenate([image, b], axis=1)
