"""Camera calibration from photos of a ChArUco board (OpenCV): intrinsics, distortion, poses.

Conventions (OpenCV's, kept as they are; they are *not* OpenGL's):

* Pixels: (u, v) = (0, 0) is the *centre* of the top-left pixel, u to the right, v down;
  pixel (i, j) covers [i - 0.5, i + 0.5] x [j - 0.5, j + 0.5]. (OpenGL and pyrender put
  pixel centres at +0.5 and y up; add 0.5 to u and v to go from OpenCV to window
  coordinates measured from the top-left image corner.)
* Camera frame: x right, y down, z forward (the camera looks along +z).
* Projection: x' = X/Z, y' = Y/Z, r^2 = x'^2 + y'^2,
  x'' = x'(1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x'y' + p2 (r^2 + 2 x'^2),
  y'' = y'(1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y'^2) + 2 p2 x'y',
  u = fx x'' + cx, v = fy y'' + cy.
* Poses map board-frame points (see `fitting.photos._board`: origin at the chessboard's centre,
  z up out of the paper, metres) into the camera: X_cam = R X_board + t; the camera
  centre in the board frame is -R^T t.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wither_jax import WitherInputError, atomic_write

from ._board import MIN_CORNERS, BoardSpec, _cv2, board_points
#: Fewest photos from which intrinsics are estimated (Zhang's method needs >= 3 views of a plane
#: in general position to fix fx, fy, cx, cy).
MIN_PHOTOS = 3

CONVENTIONS = ("OpenCV: pixel (0, 0) is the centre of the top-left pixel, u right, v down; camera frame x right, "
               "y down, z forward; X_cam = R X_board + t, camera centre = -R^T t; board frame: origin at the "
               "chessboard centre, x along squares_x, y towards the print's top edge, z up out of the paper; metres")


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera with OpenCV's 5-coefficient distortion (see the module docstring).

    Attributes:
        width, height: image size, pixels.
        fx, fy: focal lengths, pixels.
        cx, cy: principal point, pixels, OpenCV convention (pixel centres at integers, v down).
        k1, k2, k3: radial distortion; p1, p2: tangential distortion.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) camera matrix K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def distortion(self) -> np.ndarray:
        """(5,) distortion in OpenCV's order (k1, k2, p1, p2, k3)."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3])

    def to_dict(self) -> dict:
        """``{"width", "height", "fx", "fy", "cx", "cy", "distortion": {"k1", "k2", "p1", "p2", "k3"}}``."""
        return {"width": self.width, "height": self.height, "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
                "distortion": {k: getattr(self, k) for k in ("k1", "k2", "p1", "p2", "k3")}}


@dataclass(frozen=True)
class PhotoPose:
    """One photo's camera pose in the board frame, and how well the board reprojects.

    Attributes:
        path: the photo, as given.
        rotation: (3, 3) board-to-camera rotation R (OpenCV camera frame).
        translation: (3,) t, metres: X_cam = R X_board + t.
        rms_px: root-mean-square reprojection error of the board corners, pixels.
        n_corners: corners detected and used.
    """

    path: str
    rotation: np.ndarray
    translation: np.ndarray
    rms_px: float
    n_corners: int

    @property
    def camera_centre(self) -> np.ndarray:
        """(3,) the camera's optical centre in the board frame, metres (-R^T t)."""
        return -self.rotation.T @ self.translation


@dataclass(frozen=True)
class Calibration:
    """The result of `calibrate`.

    Attributes:
        intrinsics: the camera (estimated, or the one passed in).
        photos: one `PhotoPose` per photo, in the order given.
        board: the board used.
        rms_px: reprojection RMS over all corners of all photos, pixels.
        intrinsics_std: one-sigma uncertainties of fx, fy, cx, cy, k1, k2, p1, p2, k3 from OpenCV's
            calibration (empty when the intrinsics were given).
    """

    intrinsics: Intrinsics
    photos: tuple
    board: BoardSpec
    rms_px: float
    intrinsics_std: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The ``cameras.json`` content (see `write_cameras`)."""
        return {
            "conventions": CONVENTIONS,
            "image_size": [self.intrinsics.width, self.intrinsics.height],
            "intrinsics": {k: v for k, v in self.intrinsics.to_dict().items() if k != "distortion"},
            "distortion": self.intrinsics.to_dict()["distortion"],
            "intrinsics_std": dict(self.intrinsics_std),
            "board": self.board.to_dict(),
            "rms_px": self.rms_px,
            "photos": [{"path": p.path, "rotation": p.rotation.tolist(), "translation_m": p.translation.tolist(),
                        "camera_centre_m": p.camera_centre.tolist(), "rms_px": p.rms_px, "corners": p.n_corners}
                       for p in self.photos],
        }


def read_photo(path) -> np.ndarray:
    """Read a photo as RGB, turned upright by its EXIF orientation (as image viewers and OpenCV do).

    Arguments:
        path: an image file Pillow reads (JPEG, PNG, TIFF, ...).

    Returns:
        (H, W, 3) uint8 array.

    Raises:
        WitherInputError: the file is missing or not a readable image (one line, naming it).
    """
    from PIL import Image, ImageOps, UnidentifiedImageError

    path = Path(path)
    try:
        with Image.open(path) as im:
            im = ImageOps.exif_transpose(im)
            return np.asarray(im.convert("RGB"))
    except FileNotFoundError:
        raise WitherInputError(f"{path}: photo not found") from None
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as e:  # Pillow's errors for damaged files
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise WitherInputError(f"{path}: cannot read the image ({msg})") from None


def detect_board(image: np.ndarray, spec: BoardSpec) -> tuple[np.ndarray, np.ndarray]:
    """Find the ChArUco board's inner corners in a photo (sub-pixel).

    Arguments:
        image: (H, W, 3) RGB or (H, W) grey uint8 photo (as taken: distorted).
        spec: the board.

    Returns:
        ``(ids, corners)``: (N,) int corner ids (`board_points` numbering) and (N, 2) float64 pixel
        positions, OpenCV convention (pixel centres at integers, v down). N = 0 if no board.
    """
    cv2 = _cv2()
    grey = image if image.ndim == 2 else cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
    detector = cv2.aruco.CharucoDetector(spec.cv_board())
    corners, ids, _, _ = detector.detectBoard(grey)
    if ids is None or len(ids) == 0:
        return np.zeros(0, int), np.zeros((0, 2))
    return np.asarray(ids, int).ravel(), np.asarray(corners, np.float64).reshape(-1, 2)


def _rms(obj, img, rvec, tvec, intr: Intrinsics) -> float:
    proj, _ = _cv2().projectPoints(obj, rvec, tvec, intr.matrix, intr.distortion)
    return float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))


def check_distinct_photos(paths, where=None) -> None:
    """Refuse a photo given twice (the same file, or a copy of its bytes): a repeat is no new view,
    and calibrating on it weighs one pose twice (one photo three times gave fx 1445 for 912).

    Arguments:
        paths: the photo files (missing ones are left to the reader that opens them).
        where: how to say photo ``k`` in the error (default: its path).

    Raises:
        WitherInputError: the first repeat, naming both.
    """
    import hashlib

    where = where or (lambda k: str(paths[k]))
    seen = {}
    for k, p in enumerate(paths):
        try:
            digest = hashlib.sha256(Path(p).read_bytes()).hexdigest()
        except OSError:
            continue
        if digest in seen:
            j = seen[digest]
            same = "is the same photo as" if Path(p).resolve() == Path(paths[j]).resolve() else "is a copy of"
            raise WitherInputError(f"{where(k)} {same} {where(j)}; give each photo once (a repeat is no new view)")
        seen[digest] = k


def calibrate(photo_paths, spec: BoardSpec, *, intrinsics: Intrinsics | None = None, min_corners: int = MIN_CORNERS,
              tangential: bool = False, estimate_k3: bool = False) -> Calibration:
    """Calibrate a camera from photos of a ChArUco board, and pose every photo in the board frame.

    Without ``intrinsics``, fx, fy, cx, cy, k1, k2 are estimated from the photos themselves; p1, p2
    (tangential) only if ``tangential`` and k3 only if ``estimate_k3``, else they are held at 0. The
    defaults suit phone and ordinary lenses: tangential terms are small there, and from a board
    that covers the middle of the frame they trade off against the principal point (measured on
    the synthetic photos of tests/test_calibration.py, 8 photos, 3 seeds, a lens without tangential
    terms: estimating p1, p2 puts cy off by up to 1.8 % and the camera centres by up to 3.5 mm,
    holding them at 0 keeps them within 0.6 % and 1.3 mm); k3 likewise trades off against k1, k2. The estimate is OpenCV's ``calibrateCamera`` (Zhang's
    method, then Levenberg-Marquardt on the reprojection error), which also poses every photo. With
    ``intrinsics`` (e.g. from a separate calibration set), only the poses are estimated
    (``solvePnP``, iterative).

    Arguments:
        photo_paths: photo files, all the same size (as taken: not undistorted).
        spec: the board in the photos.
        intrinsics: a known camera; its size must match the photos'.
        min_corners: fewest board corners a photo must show (default `MIN_CORNERS`).
        tangential: also estimate the tangential distortion p1, p2.
        estimate_k3: also estimate the sixth-order radial term k3.

    Returns:
        The `Calibration` (conventions: module docstring).

    Raises:
        WitherInputError: no photos, or fewer than `MIN_PHOTOS` when estimating intrinsics; a
            photo that cannot be read, is not the size of the first (or of ``intrinsics``),
            shows no board, fewer than ``min_corners`` corners or only corners on one line, or a
            photo given twice (one line, naming the file).
    """
    cv2 = _cv2()
    paths = [str(p) for p in photo_paths]
    if not paths:
        raise WitherInputError("no photos to calibrate from")
    if intrinsics is None and len(paths) < MIN_PHOTOS:
        raise WitherInputError(f"{len(paths)} photo(s) given; estimating the camera needs at least {MIN_PHOTOS} of the board from different angles")
    if min_corners < 4:
        raise WitherInputError(f"min_corners must be at least 4, got {min_corners}")
    check_distinct_photos(paths)
    board = spec.cv_board()
    size = None if intrinsics is None else (intrinsics.width, intrinsics.height)
    size_from = "the given intrinsics"
    objs, imgs = [], []
    for p in paths:
        image = read_photo(p)
        hw = (image.shape[1], image.shape[0])
        if size is None:
            size, size_from = hw, p
        elif hw != size:
            raise WitherInputError(f"{p}: {hw[0]}x{hw[1]} pixels, but {size_from} is {size[0]}x{size[1]}; all photos must have the same size")
        ids, corners = detect_board(image, spec)
        if len(ids) == 0:
            raise WitherInputError(f"{p}: board not found (no ChArUco corners of a {spec.squares_x}x{spec.squares_y} {spec.dictionary} board)")
        if len(ids) < min_corners:
            raise WitherInputError(f"{p}: only {len(ids)} board corners found; need at least {min_corners}")
        if board.checkCharucoCornersCollinear(ids.reshape(-1, 1).astype(np.int32)):
            raise WitherInputError(f"{p}: the {len(ids)} board corners found lie on one line; the pose is undetermined")
        objs.append(board_points(spec, ids).astype(np.float32))
        imgs.append(corners.astype(np.float32))

    std = {}
    if intrinsics is None:
        flags = (0 if estimate_k3 else cv2.CALIB_FIX_K3) | (0 if tangential else cv2.CALIB_ZERO_TANGENT_DIST)
        criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
        try:
            _, K, dist, rvecs, tvecs, std_intr, _, _ = cv2.calibrateCameraExtended(objs, imgs, size, None, None, flags=flags, criteria=criteria)
        except cv2.error as e:  # degenerate views (e.g. all photos of the board from the same angle)
            raise WitherInputError(f"calibration failed on {len(paths)} photos ({e.err or 'OpenCV error'}); take the board from more varied angles") from None
        dist = np.asarray(dist, np.float64).ravel()
        intrinsics = Intrinsics(int(size[0]), int(size[1]), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                                *(float(d) for d in dist[:5]))
        s = np.asarray(std_intr, np.float64).ravel()
        std = {k: float(v) for k, v in zip(("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"), s[:9])}
    else:
        rvecs, tvecs = [], []
        for o, i in zip(objs, imgs):
            ok, rvec, tvec = cv2.solvePnP(o, i, intrinsics.matrix, intrinsics.distortion, flags=cv2.SOLVEPNP_ITERATIVE)
            if not ok:
                raise WitherInputError(f"{paths[len(rvecs)]}: no camera pose fits the board corners")
            rvecs.append(rvec)
            tvecs.append(tvec)

    photos, sq, n = [], 0.0, 0
    for p, o, i, rvec, tvec in zip(paths, objs, imgs, rvecs, tvecs):
        rms = _rms(o.astype(np.float64), i.astype(np.float64), rvec, tvec, intrinsics)
        R, _ = cv2.Rodrigues(np.asarray(rvec, np.float64))
        photos.append(PhotoPose(p, R, np.asarray(tvec, np.float64).ravel(), rms, len(o)))
        sq, n = sq + rms ** 2 * len(o), n + len(o)
    return Calibration(intrinsics, tuple(photos), spec, math.sqrt(sq / n), std)


def undistort(image: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Remove the lens distortion: the image an ideal pinhole camera with the same K would take.

    The output keeps the size and the camera matrix (fx, fy, cx, cy) of ``intrinsics``, so points
    in it project with K alone (no distortion); pixels whose source falls outside the photo are
    black. Bilinear interpolation.

    Arguments:
        image: (H, W) or (H, W, C) photo as taken, H, W = ``intrinsics.height, width``.
        intrinsics: the camera that took it.

    Returns:
        The undistorted image, same shape and dtype.

    Raises:
        WitherInputError: the image size is not the calibrated one.
    """
    cv2 = _cv2()
    image = np.asarray(image)
    if image.shape[:2] != (intrinsics.height, intrinsics.width):
        raise WitherInputError(f"image is {image.shape[1]}x{image.shape[0]} pixels but the camera was calibrated at {intrinsics.width}x{intrinsics.height}")
    K = intrinsics.matrix
    return cv2.undistort(np.ascontiguousarray(image), K, intrinsics.distortion, None, K)


def write_cameras(path, calibration: Calibration) -> Path:
    """Write ``cameras.json`` (temporary file, then rename: an existing file is replaced whole).

    Content: ``conventions`` (a sentence), ``image_size`` [w, h], ``intrinsics`` {width, height, fx,
    fy, cx, cy}, ``distortion`` {k1, k2, p1, p2, k3}, ``intrinsics_std``, ``board`` (as ``board.json``),
    ``rms_px``, and ``photos``: per photo ``path``, ``rotation`` (3x3 R), ``translation_m`` (t),
    ``camera_centre_m``, ``rms_px``, ``corners``.

    Arguments:
        path: the JSON file to write.
        calibration: what `calibrate` returned.

    Returns:
        The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(calibration.to_dict(), indent=2) + "\n"
    atomic_write(path, lambda p: p.write_text(text))
    return path


def read_cameras(path) -> Calibration:
    """Read a ``cameras.json`` written by `write_cameras`.

    Arguments:
        path: the JSON file.

    Returns:
        The `Calibration`.

    Raises:
        WitherInputError: a missing file, bad JSON or missing fields (one line, naming the file).
    """
    path = Path(path)
    try:
        d = json.loads(path.read_text())
        intr = Intrinsics(int(d["intrinsics"]["width"]), int(d["intrinsics"]["height"]),
                          *(float(d["intrinsics"][k]) for k in ("fx", "fy", "cx", "cy")),
                          *(float(d["distortion"][k]) for k in ("k1", "k2", "p1", "p2", "k3")))
        photos = tuple(PhotoPose(str(p["path"]), np.asarray(p["rotation"], np.float64).reshape(3, 3),
                                 np.asarray(p["translation_m"], np.float64).reshape(3), float(p["rms_px"]), int(p["corners"]))
                       for p in d["photos"])
        board = BoardSpec(**d["board"])
        return Calibration(intr, photos, board, float(d["rms_px"]), {k: float(v) for k, v in d.get("intrinsics_std", {}).items()})
    except FileNotFoundError:
        raise WitherInputError(f"{path}: cameras file not found") from None
    except json.JSONDecodeError as e:
        raise WitherInputError(f"{path}: not valid JSON ({e.msg} at line {e.lineno})") from None
    except (OSError, UnicodeDecodeError) as e:
        raise WitherInputError(f"{path}: cannot read the cameras file ({type(e).__name__})") from None
    except (KeyError, TypeError, ValueError) as e:
        raise WitherInputError(f"{path}: not a cameras file written by `wither calibrate` ({type(e).__name__}: {e})") from None
