"""A printable ChArUco calibration board: its specification, files and geometry.

A ChArUco board is a chessboard whose white squares hold ArUco markers (OpenCV's
``cv2.aruco``): the markers identify every chessboard corner, so a photo that
shows only part of the board, at any angle, still gives known 3-D/2-D pairs.

The *board frame* used everywhere in ``fitting`` (and in ``cameras.json``):
origin at the centre of the chessboard, x along the ``squares_x`` side to the
right and y towards the top edge of the print as it reads upright (the caption
is at the bottom of the PDF), z up out of the paper (right-handed), metres. It
differs from OpenCV's own board frame (origin at the top-left outer corner,
y down the print, z into the paper) by a half-turn about x and a shift;
`board_points` does that conversion, nothing else needs to.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from wither_jax import WitherInputError, atomic_write, check_memory

#: Printing resolution of ``board.png`` and of the raster in ``board.pdf`` (dots per inch, nominal:
#: the exact value is rounded so that a square is a whole number of pixels; `write_board` returns it).
BOARD_DPI = 600
#: Fewest board corners a photo must show to be used (`fitting.calibrate`). Four coplanar points fix
#: a pose exactly, with nothing left to check it; eight (a third of the default 7x5 board's 24)
#: over-determine it. `write_board` refuses boards with fewer corners than this.
MIN_CORNERS = 8
_MARGIN_M = 0.010  # white quiet zone around the board in board.png and on the PDF page
_A4_M = (0.210, 0.297)
_KEYS = ("dictionary", "squares_x", "squares_y", "square_m", "marker_m")


def _cv2():
    """OpenCV, imported where a function first needs it (the photo modules' one import of it)."""
    import cv2

    return cv2


@functools.lru_cache(maxsize=1)
def _dictionary_sizes() -> dict[str, int]:
    """The predefined ArUco dictionaries and how many markers each holds."""
    aruco = _cv2().aruco
    sizes = {}
    for name in dir(aruco):
        if name.startswith("DICT_") and name.upper() == name:
            sizes[name] = aruco.getPredefinedDictionary(getattr(aruco, name)).bytesList.shape[0]
    return sizes


@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board.

    Attributes:
        dictionary: name of an OpenCV predefined ArUco dictionary, e.g. ``"DICT_5X5_100"``.
        squares_x: chessboard squares along the board's width (x).
        squares_y: chessboard squares along its height (y).
        square_m: side of a chessboard square, metres (as printed: measure it).
        marker_m: side of an ArUco marker inside a white square, metres (< ``square_m``).

    Raises:
        WitherInputError: an unknown dictionary, fewer than 2 squares a side, sizes that are
            not positive or a marker not smaller than its square, or more markers than the
            dictionary holds.
    """

    dictionary: str = "DICT_5X5_100"
    squares_x: int = 7
    squares_y: int = 5
    square_m: float = 0.030
    marker_m: float = 0.022

    def __post_init__(self):
        check_board_fields(self.dictionary, self.squares_x, self.squares_y, self.square_m, self.marker_m)

    @property
    def n_markers(self) -> int:
        """Number of ArUco markers (one per white square)."""
        return (self.squares_x * self.squares_y) // 2

    @property
    def n_corners(self) -> int:
        """Number of inner chessboard corners (the points calibration uses)."""
        return (self.squares_x - 1) * (self.squares_y - 1)

    @property
    def size_m(self) -> tuple[float, float]:
        """(width, height) of the chessboard, metres."""
        return self.squares_x * self.square_m, self.squares_y * self.square_m

    def to_dict(self) -> dict:
        """The ``board.json`` content: ``{"dictionary", "squares_x", "squares_y", "square_m", "marker_m"}``."""
        d = asdict(self)
        return {k: (int(d[k]) if k.startswith("squares") else float(d[k]) if k != "dictionary" else d[k]) for k in _KEYS}

    def cv_board(self):
        """The ``cv2.aruco.CharucoBoard`` (OpenCV >= 4.7 API).

        Boards with an even ``squares_y`` are drawn and detected with OpenCV's current (>= 4.6)
        pattern; prints from other generators (e.g. calib.io) may use the legacy one.
        """
        aruco = _cv2().aruco
        dictionary = aruco.getPredefinedDictionary(getattr(aruco, self.dictionary))
        return aruco.CharucoBoard((int(self.squares_x), int(self.squares_y)), float(self.square_m), float(self.marker_m), dictionary)


#: The range of a printed square's and marker's side, metres: smaller cannot be printed and
#: detected in a photo; larger is a poster, not a board (and millimetres typed as metres).
PRINTED_SIZE_M = (0.001, 0.5)
#: How `check_board_fields` says each field: its ``board.json`` key, sizes in metres.
JSON_FIELDS = {"dictionary": "dictionary", "squares_x": "squares_x", "squares_y": "squares_y", "square_m": "square_m", "marker_m": "marker_m"}


def check_board_fields(dictionary, squares_x, squares_y, square_m, marker_m, *, names=None, unit: str = "m") -> None:
    """The checks of a `BoardSpec`'s fields, said in the words of whoever gave them.

    Arguments:
        dictionary, squares_x, squares_y, square_m, marker_m: as `BoardSpec`'s (sizes in metres).
        names: how each field is called in the errors (default `JSON_FIELDS`: ``board.json``'s
            keys; a command line names its flags).
        unit: ``"m"`` or ``"mm"``: the unit sizes are shown in (the one they were given in).

    Raises:
        WitherInputError: an unknown dictionary, squares outside 2..100 a side, sizes that are not
            numbers in `PRINTED_SIZE_M`, a marker not smaller than its square, or more markers
            than the dictionary holds.
    """
    say = {**JSON_FIELDS, **(names or {})}
    factor = {"m": 1.0, "mm": 1e3}[unit]
    sizes = _dictionary_sizes()
    if dictionary not in sizes:
        raise WitherInputError(f"unknown ArUco dictionary {dictionary!r}; use one of DICT_4X4_50 ... DICT_7X7_1000, DICT_ARUCO_ORIGINAL")
    for name, value in (("squares_x", squares_x), ("squares_y", squares_y)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 2 <= value <= 100:
            raise WitherInputError(f"{say[name]} must be an integer in 2..100, got {value!r}")
    lo, hi = PRINTED_SIZE_M
    for name, value in (("square_m", square_m), ("marker_m", marker_m)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) or not (math.isfinite(value) and value > 0):
            raise WitherInputError(f"{say[name]} must be a positive number of {'metres' if unit == 'm' else 'millimetres'}, got {value!r}")
        if not lo <= value <= hi:
            hint = " (the sizes are in metres: 30 mm is 0.03)" if unit == "m" and value > hi else ""
            raise WitherInputError(f"{say[name]} is {value * factor:g} {unit}; a printed board's {'square' if name == 'square_m' else 'marker'} "
                                   f"is {lo * factor:g} to {hi * factor:g} {unit}{hint}")
    if not marker_m < square_m:
        raise WitherInputError(f"the marker ({marker_m * 1000:g} mm, {say['marker_m']}) must be smaller than the square ({square_m * 1000:g} mm, {say['square_m']})")
    n_markers = (squares_x * squares_y) // 2
    if n_markers > sizes[dictionary]:
        raise WitherInputError(f"a {squares_x}x{squares_y} board needs {n_markers} markers but {dictionary} holds {sizes[dictionary]}")


def board_points(spec: BoardSpec, ids=None) -> np.ndarray:
    """Inner chessboard corners in the board frame (see the module docstring).

    Arguments:
        spec: the board.
        ids: corner ids (OpenCV's ChArUco numbering: row by row from the top-left of the
            print); all corners if None.

    Returns:
        (N, 3) float64 points, metres, z = 0.
    """
    cv = np.asarray(spec.cv_board().getChessboardCorners(), np.float64).reshape(-1, 3)
    if ids is not None:
        cv = cv[np.asarray(ids, int).ravel()]
    w, h = spec.size_m
    return np.stack([cv[:, 0] - w / 2, h / 2 - cv[:, 1], -cv[:, 2]], axis=1) + 0.0  # + 0.0: no -0.0


def board_image(spec: BoardSpec, px_per_square: int, margin_px: int = 0) -> np.ndarray:
    """The board drawn by OpenCV, ``px_per_square`` pixels a square, with a white margin.

    Arguments:
        spec: the board.
        px_per_square: pixels per chessboard square (an integer, so squares are exact).
        margin_px: white border on every side, pixels.

    Returns:
        (H, W) uint8 grey image, H = squares_y * px_per_square + 2 margin_px.
    """
    n = int(px_per_square)
    size = (spec.squares_x * n + 2 * margin_px, spec.squares_y * n + 2 * margin_px)
    return spec.cv_board().generateImage(size, marginSize=int(margin_px), borderBits=1)



def _write_pdf(tmp: Path, spec: BoardSpec, image: np.ndarray, dpi: float) -> None:
    from matplotlib.backends.backend_pdf import FigureCanvasPdf
    from matplotlib.figure import Figure

    inch = 0.0254
    img_w, img_h = image.shape[1] / dpi * inch, image.shape[0] / dpi * inch  # metres on paper
    caption_m = 0.012
    need_w, need_h = img_w + 2 * _MARGIN_M, img_h + 2 * _MARGIN_M + caption_m
    orientations = (_A4_M[::-1], _A4_M) if need_w > need_h else (_A4_M, _A4_M[::-1])  # the board's own orientation first
    page = next(((w, h) for w, h in orientations if need_w <= w and need_h <= h), (need_w, need_h))
    fig = Figure(figsize=(page[0] / inch, page[1] / inch))
    FigureCanvasPdf(fig)
    x0, y0 = (page[0] - img_w) / 2, (page[1] - img_h + caption_m) / 2
    ax = fig.add_axes((x0 / page[0], y0 / page[1], img_w / page[0], img_h / page[1]))
    ax.imshow(image, cmap="gray", vmin=0, vmax=255, interpolation="none", aspect="auto")
    ax.set_axis_off()
    text = (f"ChArUco {spec.squares_x}x{spec.squares_y} {spec.dictionary}, square {spec.square_m * 1000:g} mm, "
            f"marker {spec.marker_m * 1000:g} mm. Print at 100 % (no 'fit to page'); a square must measure "
            f"{spec.square_m * 1000:g} mm. This edge is the bottom (board frame: x right, y up).")
    fig.text(0.5, (y0 - _MARGIN_M * 0.6) / page[1], text, ha="center", va="top", fontsize=6.5, wrap=True)
    fig.savefig(tmp, format="pdf", dpi=dpi)


def write_board(out_dir, spec: BoardSpec, dpi: int = BOARD_DPI) -> dict:
    """Write ``board.png``, ``board.pdf`` (true size) and ``board.json`` into ``out_dir``.

    Each file is written to a temporary name and renamed, so an existing file is replaced
    whole or not at all. The PNG is the board with a 10 mm white margin at ``dpi`` (stored in
    the PNG's pHYs chunk); the PDF is an A4 page (landscape for a board wider than tall, else portrait; the
    other orientation or a larger page if it does not fit) with the same raster placed at exactly its printed size
    (``square_m`` a square at 100 % scale) and a caption saying so.

    Arguments:
        out_dir: folder (created if missing).
        spec: the board.
        dpi: nominal resolution; rounded so that a square is a whole number of pixels.

    Returns:
        dict with ``png``, ``pdf``, ``json`` (paths) and ``dpi`` (the exact resolution used).

    Raises:
        WitherInputError: a board with fewer than `MIN_CORNERS` inner corners (no photo of it
            could be used).
    """
    from PIL import Image

    if spec.n_corners < MIN_CORNERS:
        raise WitherInputError(f"a {spec.squares_x}x{spec.squares_y} board has {spec.n_corners} inner corners; calibration needs at least {MIN_CORNERS} in every photo")
    inch = 0.0254
    n = max(8, round(spec.square_m / inch * dpi))
    exact_dpi = n / (spec.square_m / inch)
    margin = round(_MARGIN_M / inch * exact_dpi)
    # OpenCV draws a marker of b x b bits and a 1-bit border in at least b + 2 pixels.
    bits = _cv2().aruco.getPredefinedDictionary(getattr(_cv2().aruco, spec.dictionary)).markerSize
    marker_px = int(n * spec.marker_m / spec.square_m)
    if marker_px < bits + 2:
        raise WitherInputError(f"the marker ({spec.marker_m * 1000:g} mm) is {marker_px} px at {exact_dpi:.0f} dpi; a {bits}x{bits} marker "
                               f"needs at least {bits + 2} (make it at least {(bits + 2) / exact_dpi * inch * 1000:.2g} mm)")
    width, height = spec.squares_x * n + 2 * margin, spec.squares_y * n + 2 * margin
    # Measured: a 14k x 10k board (100 mm squares) peaked at 27 bytes a pixel (the PNG, the PDF's raster).
    check_memory(32.0 * width * height, f"a {spec.size_m[0] * 1000:g} x {spec.size_m[1] * 1000:g} mm board at {exact_dpi:.0f} dpi "
                 f"({width}x{height} px)", "print fewer or smaller squares")

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    image = board_image(spec, n, margin)
    paths = {"png": out / "board.png", "pdf": out / "board.pdf", "json": out / "board.json"}
    atomic_write(paths["png"], lambda p: Image.fromarray(image).save(p, format="PNG", dpi=(exact_dpi, exact_dpi)))
    atomic_write(paths["pdf"], lambda p: _write_pdf(p, spec, image, exact_dpi))
    atomic_write(paths["json"], lambda p: p.write_text(json.dumps(spec.to_dict(), indent=2) + "\n"))
    return {**paths, "dpi": exact_dpi}


def read_board(path) -> BoardSpec:
    """Read a ``board.json`` written by `write_board` (or by hand).

    Arguments:
        path: the JSON file, ``{"dictionary", "squares_x", "squares_y", "square_m", "marker_m"}``.

    Returns:
        The `BoardSpec`.

    Raises:
        WitherInputError: a missing or unreadable file, bad JSON, a missing or extra key, or
            values `BoardSpec` refuses (one line, naming the file).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise WitherInputError(f"{path}: board file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise WitherInputError(f"{path}: cannot read the board file ({e.__class__.__name__})") from None
    except json.JSONDecodeError as e:
        raise WitherInputError(f"{path}: not valid JSON ({e.msg} at line {e.lineno})") from None
    if not isinstance(data, dict):
        raise WitherInputError(f"{path}: expected a JSON object with keys {', '.join(_KEYS)}")
    missing, extra = [k for k in _KEYS if k not in data], sorted(set(data) - set(_KEYS))
    if missing or extra:
        what = "; ".join(s for s in (f"missing {', '.join(missing)}" if missing else "", f"unknown {', '.join(extra)}" if extra else "") if s)
        raise WitherInputError(f"{path}: board file keys must be {', '.join(_KEYS)} ({what})")
    if not isinstance(data["dictionary"], str):
        raise WitherInputError(f"{path}: dictionary must be a string, got {data['dictionary']!r}")
    try:
        check_board_fields(**{k: data[k] for k in _KEYS})  # before the dataclass: a string is said as such
        return BoardSpec(**{k: data[k] for k in _KEYS})
    except WitherInputError as e:
        raise WitherInputError(f"{path}: {e}") from None
