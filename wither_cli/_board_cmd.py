"""``wither board`` (print a ChArUco board) and ``wither calibrate`` (cameras from photos of it)."""

from __future__ import annotations

import math
import re
from pathlib import Path

from wither_jax import WitherInputError
from ._output import atomic_out, check_out, said_as_flags


def register(sub) -> None:
    p = sub.add_parser("board", help="write a printable ChArUco calibration board (board.png, board.pdf at true size, board.json)")
    p.add_argument("--out", required=True, help="output folder (refused if it exists, unless --overwrite)")
    p.add_argument("--squares", default="7x5", help="chessboard squares, WIDTHxHEIGHT (default 7x5)")
    p.add_argument("--square-mm", type=float, default=30.0, help="side of a square as printed, mm (default 30)")
    p.add_argument("--marker-mm", type=float, default=22.0, help="side of an ArUco marker, mm (default 22)")
    p.add_argument("--dictionary", default="DICT_5X5_100", help="OpenCV ArUco dictionary (default DICT_5X5_100)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.set_defaults(run=run_board)

    c = sub.add_parser("calibrate", help="camera intrinsics, distortion and per-photo poses from photos of a ChArUco board")
    c.add_argument("photos", nargs="+", help="photos of the board (all the same size, as taken)")
    c.add_argument("--board", required=True, help="board.json written by `wither board`")
    c.add_argument("--out", required=True, help="cameras.json to write (refused if it exists, unless --overwrite)")
    c.add_argument("--min-corners", type=int, default=None, help="fewest board corners a photo must show (default 8)")
    c.add_argument("--tangential", action="store_true", help="also estimate the tangential distortion p1, p2 (default: held at 0)")
    c.add_argument("--k3", action="store_true", help="also estimate the radial term k3 (default: held at 0)")
    c.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    c.set_defaults(run=run_calibrate)


def _squares(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise WitherInputError(f"--squares must look like 7x5 (width x height in squares), got {text!r}")
    return int(m.group(1)), int(m.group(2))


#: The board's fields as `wither board` takes them (`fitting.photos.check_board_fields`).
BOARD_FLAGS = {"dictionary": "--dictionary", "squares_x": "--squares (its width)", "squares_y": "--squares (its height)",
               "square_m": "--square-mm", "marker_m": "--marker-mm"}


def run_board(args) -> int:
    from fitting import BoardSpec
    from fitting.photos import check_board_fields, write_board

    check_out(args.out, args.overwrite)
    sx, sy = _squares(args.squares)
    for name, value in (("--square-mm", args.square_mm), ("--marker-mm", args.marker_mm)):
        if not (math.isfinite(value) and value > 0):
            raise WitherInputError(f"{name} must be a positive number of millimetres, got {value:g}")
    fields = (args.dictionary, sx, sy, args.square_mm / 1000.0, args.marker_mm / 1000.0)
    check_board_fields(*fields, names=BOARD_FLAGS, unit="mm")
    spec = BoardSpec(*fields)
    with atomic_out(args.out, args.overwrite) as tmp:
        info = write_board(tmp, spec)
    w, h = spec.size_m
    print(f"wrote {args.out}/board.pdf (print at 100 %: {w * 1000:g} x {h * 1000:g} mm, {info['dpi']:.1f} dpi), board.png and board.json")
    return 0


def run_calibrate(args) -> int:
    from fitting.photos import MIN_CORNERS, read_board, write_cameras
    from fitting import calibrate

    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise WitherInputError(f"output file {out} exists; pass --overwrite to replace it")
    if out.is_dir():
        raise WitherInputError(f"output path {out} is a folder; give the cameras.json file to write")
    spec = read_board(args.board)
    min_corners = MIN_CORNERS if args.min_corners is None else args.min_corners
    try:
        cal = calibrate(args.photos, spec, min_corners=min_corners, tangential=args.tangential, estimate_k3=args.k3)
    except WitherInputError as e:
        raise said_as_flags(e, {"min_corners": "--min-corners"}) from None
    write_cameras(out, cal)
    i = cal.intrinsics
    worst = max(cal.photos, key=lambda p: p.rms_px)
    print(f"calibrated {len(cal.photos)} photos ({i.width}x{i.height}): fx {i.fx:.1f} fy {i.fy:.1f} cx {i.cx:.1f} cy {i.cy:.1f} px, "
          f"k1 {i.k1:.4f} k2 {i.k2:.4f}; reprojection RMS {cal.rms_px:.3f} px (worst {worst.rms_px:.3f} px: {worst.path}); wrote {out}")
    return 0
