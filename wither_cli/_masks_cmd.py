"""``wither masks``: photos of a fruit on a plain background -> masks + silhouette manifest."""

from __future__ import annotations

import math

from wither_jax import WitherInputError
from ._output import atomic_out, check_out


def register(sub) -> None:
    p = sub.add_parser("masks", help="turn photos of a fruit against a plain background into masks and a silhouette manifest")
    p.add_argument("photos", nargs="+", help="photo files (all the same size), in time order")
    p.add_argument("--out", required=True, help="output folder (masks/*.png, manifest.json)")
    p.add_argument("--distance", type=float, required=True, help="camera distance from the fruit's centre, m")
    p.add_argument("--elevation", type=float, default=0.0, help="camera elevation, degrees (default 0)")
    p.add_argument("--azimuth", default="0", help="comma-separated azimuths, degrees, one per photo or one for all (default 0)")
    p.add_argument("--turntable", type=int, default=None, metavar="N", help="photos cycle through N views evenly spaced in azimuth (instead of --azimuth)")
    p.add_argument("--yfov", type=float, required=True, help="vertical field of view, degrees")
    p.add_argument("--times", default=None, help="comma-separated photo times in days (default: one photo a day from 0)")
    p.add_argument("--method", choices=("auto", "otsu", "color"), default="auto", help="segmentation (default auto)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.set_defaults(run=run)


def _floats(text: str, what: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise WitherInputError(f"{what} must be comma-separated numbers, got {text!r}") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise WitherInputError(f"{what} must be finite numbers, got {text!r}")
    return values


def run(args) -> int:
    from fitting.silhouettes import masks_from_photos

    check_out(args.out, args.overwrite)
    n = len(args.photos)
    if not (math.isfinite(args.distance) and args.distance > 0):
        raise WitherInputError("--distance must be positive")
    if not 0 < args.yfov < 180:
        raise WitherInputError("--yfov must be in (0, 180) degrees")
    yfov = math.radians(args.yfov)
    if args.turntable is not None:
        if args.turntable < 1:
            raise WitherInputError("--turntable must be at least 1")
        description = {"turntable": args.turntable, "distance": args.distance, "elevation_deg": args.elevation, "yfov": yfov}
    else:
        az = _floats(args.azimuth, "--azimuth")
        if len(az) not in (1, n):
            raise WitherInputError(f"--azimuth needs 1 or {n} values, got {len(az)}")
        az = az * n if len(az) == 1 else az
        description = {"views": [{"azimuth_deg": a, "name": f"az{a:g}"} for a in az], "distance": args.distance, "elevation_deg": args.elevation, "yfov": yfov}
    days = list(range(n)) if args.times is None else _floats(args.times, "--times")
    if len(days) != n:
        raise WitherInputError(f"--times needs {n} values (one per photo), got {len(days)}")
    if any(b < a for a, b in zip(days, days[1:])) or days[0] < 0:
        raise WitherInputError("--times must be non-negative and non-decreasing")
    with atomic_out(args.out, args.overwrite) as tmp:
        masks_from_photos(args.photos, tmp, description, times_s=[d * 86400.0 for d in days], method=args.method)
    print(f"wrote {n} masks and {args.out}/manifest.json (use it with: wither fit --silhouettes {args.out}/manifest.json ...)")
    return 0
