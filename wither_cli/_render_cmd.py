"""``wither render``: stills, contact sheet, time-lapse, turntable and cut-away of a run folder."""

from __future__ import annotations

from wither_jax import WitherInputError
from ._output import check_out


def register(sub) -> None:
    p = sub.add_parser("render", help="render a run folder (wither simulate --out) as images and movies")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a folder written by wither simulate")
    p.add_argument("--out", required=True, help="output folder (refused if it exists, unless --overwrite)")
    p.add_argument("--size", type=int, default=512, help="image side in pixels (default: 512)")
    p.add_argument("--views", type=int, default=1, help="camera azimuths for stills and the contact sheet (default: 1)")
    p.add_argument("--turntable", action="store_true", help="also spin the last state around (36 frames)")
    p.add_argument("--gif", action="store_true", help="write GIF movies (time-lapse, turntable, cut-away)")
    p.add_argument("--mp4", action="store_true", help="write MP4 movies (needs imageio-ffmpeg)")
    p.add_argument("--format", default="", metavar="LIST", help="movie formats as a comma list (gif,mp4); frames are always PNG")
    p.add_argument("--cutaway", action="store_true", help="also render the tet mesh cut open, coloured by water")
    p.add_argument("--water-range", default=None, metavar="LO,HI", help="cut-away colour scale in %% of the initial water (default: 0,100, the thesis's scale; any other range is written on the image)")
    p.add_argument("--fps", type=float, default=8.0, help="movie frame rate (default: 8)")
    p.add_argument("--surface", default=None, help="skin OBJ with UVs (default: the run's surface)")
    p.add_argument("--fresh", default=None, help="fresh skin colour texture (with --withered)")
    p.add_argument("--withered", default=None, help="withered skin colour texture (with --fresh)")
    p.add_argument("--height", default=None, help="wrinkle height map (with --fresh/--withered)")
    p.add_argument("--texture-size", type=int, default=None, help="baked texture side (default: the image size, 256..1024)")
    p.add_argument("--withered-at", type=float, default=0.2, help="fraction of skin water lost at which the skin looks fully withered (default: 0.2)")
    p.add_argument("--spots", action="store_true", help="draw procedural dark decay spots where the skin is driest (default: off)")
    p.add_argument("--no-spots", action="store_true", help="no procedural dark spots (the default; kept for old scripts)")
    p.add_argument("--displacement", type=float, default=0.0, metavar="M", help="displace the skin by height x crump, metres at full crump (default: 0, bump map only)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors (no notes, no summary)")
    p.set_defaults(run=run)


def _water_range(text):
    if text is None:
        return None
    try:
        lo, hi = (float(x) / 100.0 for x in text.split(","))
    except ValueError:
        raise WitherInputError(f"--water-range must be LO,HI in percent (e.g. 0,100), got {text!r}") from None
    if not (0 <= lo < hi):
        raise WitherInputError(f"--water-range needs 0 <= LO < HI, got {text!r}")
    return lo, hi


def run(args) -> int:
    import math
    import sys

    from wither_jax.skin import SkinLook, render_run

    if not (math.isfinite(args.withered_at) and 0 < args.withered_at <= 1):
        raise WitherInputError(f"--withered-at must be in (0, 1], got {args.withered_at}")
    if not (math.isfinite(args.displacement) and args.displacement >= 0):
        raise WitherInputError(f"--displacement must be >= 0 metres, got {args.displacement}")
    if args.texture_size is not None and not 16 <= args.texture_size <= 4096:
        raise WitherInputError(f"--texture-size must be in 16..4096, got {args.texture_size}")
    if args.spots and args.no_spots:
        raise WitherInputError("give --spots or --no-spots, not both")
    if not 16 <= args.size <= 8192:
        raise WitherInputError(f"--size must be 16..8192 pixels (the renderer's largest frame), got {args.size}")
    if not 1 <= args.views <= 36:
        raise WitherInputError(f"--views must be in 1..36, got {args.views}")
    if not (math.isfinite(args.fps) and args.fps > 0):
        raise WitherInputError(f"--fps must be positive, got {args.fps}")
    if (args.fresh is None) != (args.withered is None):
        raise WitherInputError("give both the fresh and the withered texture (--fresh and --withered), or neither")
    if args.height is not None and args.fresh is None:
        raise WitherInputError("--height needs --fresh and --withered too")
    check_out(args.out, args.overwrite)
    formats = [f.strip() for f in args.format.split(",") if f.strip()]
    look = SkinLook(withered_at=args.withered_at, spots=args.spots, displacement_m=args.displacement)
    log = None if args.quiet else (lambda m: print(m, file=sys.stderr))
    info = render_run(args.run_dir, args.out, size=args.size, views=args.views, turntable=args.turntable, gif=args.gif, mp4=args.mp4,
                      formats=formats, cutaway=args.cutaway, water_range=_water_range(args.water_range), fps=args.fps,
                      surface=args.surface, fresh=args.fresh, withered=args.withered, height=args.height,
                      texture_size=args.texture_size, look=look, overwrite=args.overwrite, log=log)
    if not args.quiet:
        print(f"rendered {info['rows']} rows at {info['size']}px ({info['ms_per_frame']:.0f} ms/frame); wrote {info['out']}/ ({', '.join(info['files'])})")
    return 0
