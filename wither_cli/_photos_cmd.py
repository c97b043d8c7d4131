"""``wither photos``: from photos of a fruit on the printed board (and scale readings) to fitted parameters.

The chain (each step is also a function of `fitting`): calibrate every photo against the
board (one camera), undistort and segment each, carve the visual hull from the earliest day's
masks, refine it into a smooth surface against every photo (a size and pose per later day),
tetrahedralise it, and fit the physics to every photo's silhouette with a rigid pose per later
day (the fruit put back differently, started from the refinement's) and one shared sub-pixel
image offset, jointly with the scale readings if given. Writes, atomically, ``DIR/fit.json``,
``DIR/cameras.json``, ``DIR/masks/`` (each photo's mask and its outline on the photo),
``DIR/rest_mesh/surface.obj`` (and ``hull.obj``), ``DIR/fit_overlays/`` (fitted over observed silhouette, per
photo), ``DIR/fitted_curve.csv`` and, with ``--mass``, ``DIR/mass_fit.png``. Exit status as
``wither fit``: 0 converged, 2 bad input, 3 not converged.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from wither_jax import WitherInputError
from ._fit_cmd import EXIT_NOT_CONVERGED, _print_report
from ._output import atomic_out, check_out
from ._simulate_cmd import add_simulation_arguments, check_steps, fruit_from_flags, setup_run


def register(sub) -> None:
    p = sub.add_parser("photos", help="fit parameters to photos of a fruit on a printed ChArUco board (and scale readings)")
    p.add_argument("--photos", required=True, metavar="PHOTOS.csv", help="table of photos: path,time_days (paths relative to it)")
    p.add_argument("--board", required=True, metavar="board.json", help="the board in the photos (written by `wither board`)")
    p.add_argument("--out", required=True, help="output folder (refused if it exists, unless --overwrite)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.add_argument("--mass", default=None, metavar="MASS.csv", help="scale readings: time_days,mass_g (optional sigma_g), fitted with the masks")
    p.add_argument("--mass-sigma-g", type=float, default=0.5, help="scale noise where MASS.csv has no sigma column, g (default 0.5)")
    p.add_argument("--fit", default="ks", metavar="NAMES", help="comma-separated: ks, diffusivity, shrinkage, loss_multiplier, ... (default ks)")
    p.add_argument("--fruit-size-mm", default=None, metavar="W[,H]",
                   help="the fruit's rough width (and height), mm, to find it in the photos (default: the --fruit preset's)")
    p.add_argument("--fit-px", default="128", metavar="PX|auto",
                   help="each photo's fruit is fitted at this many pixels square (default 128); auto: the fruit's crop at the "
                        "photos' own resolution, at most 512 (fitting.photos.fit_px; on the 6 x 3 benchmark slower and no "
                        "more accurate, benchmarks/RESULTS.md)")
    p.add_argument("--band-px", type=float, default=8.0,
                   help="fit only the pixels within this many pixels of each mask's outline (default 8; 0: every pixel)")
    p.add_argument("--solver", default="auto", choices=("auto", "lm", "gauss-newton", "bfgs"), help="optimiser (default auto)")
    p.add_argument("--max-steps", type=int, default=100, help="solver step limit (default 100)")
    p.add_argument("--intervals", default="cluster", choices=("cluster", "gauss-newton"), help="95 %% intervals (default cluster-robust)")
    p.add_argument("--outline-error-px", type=float, default=None, metavar="PX",
                   help="the least outline error of each photo's mask in the intervals, photo pixels, independent between photos "
                        "(default: fitting.photos.PHOTO_OUTLINE_ERROR_PX, measured on synthetic shoots; 0: the residuals' alone)")
    p.add_argument("--rest-surface", default="refined", choices=("refined", "hull"),
                   help="rest mesh: the visual hull refined against every photo (default) or the hull as carved")
    p.add_argument("--rest-degree", type=int, default=6, metavar="L",
                   help="the refined rest surface's largest spherical-harmonic degree (default 6; a pear's neck needs more, "
                        "benchmarks/RESULTS.md)")
    p.add_argument("--day-size", default="auto", choices=("auto", "free", "physics"),
                   help="each later day's silhouette size: free (a nuisance; the physics from the scale readings) or "
                        "from the physics; auto (default): free with --mass (see docs/photos.md)")
    p.add_argument("--quiet", action="store_true", help="print only errors")
    add_simulation_arguments(p, contraction="solve")
    p.set_defaults(run=run)


def _fruit_size(args, fruit) -> tuple[float, float]:
    if args.fruit_size_mm is None:
        return float(fruit.diameter_m), float(fruit.diameter_m)  # height unknown: as tall as wide
    try:
        vals = [float(v) for v in args.fruit_size_mm.split(",")]
    except ValueError:
        vals = []
    if len(vals) not in (1, 2) or not all(math.isfinite(v) and v > 0 for v in vals):
        raise WitherInputError(f"--fruit-size-mm must be W or W,H in millimetres (positive), got {args.fruit_size_mm!r}")
    return vals[0] / 1e3, vals[-1] / 1e3


def run(args) -> int:
    import fitting

    say = (lambda *a: None) if args.quiet else (lambda *a: print(*a, flush=True))
    if args.mesh is not None:
        raise WitherInputError("wither photos builds the rest mesh from the photos; --mesh is not used here")
    out = check_out(args.out, args.overwrite)
    names = fitting.parse_parameter_names(args.fit)
    if args.max_steps < 1:
        raise WitherInputError("--max-steps must be at least 1")
    if args.fit_px != "auto":
        try:
            args.fit_px = int(args.fit_px)
        except ValueError:
            raise WitherInputError(f"--fit-px must be a number of pixels or auto, got {args.fit_px!r}") from None
        if args.fit_px < 32:
            raise WitherInputError(f"--fit-px must be at least 32, got {args.fit_px}")
    if not (math.isfinite(args.band_px) and (args.band_px == 0 or args.band_px >= math.sqrt(20.0))):
        raise WitherInputError(f"--band-px must be 0 (every pixel) or at least the rasteriser's cutoff sqrt(20) = 4.47 px, got {args.band_px:g}")
    if args.outline_error_px is not None and not (math.isfinite(args.outline_error_px) and args.outline_error_px >= 0):
        raise WitherInputError(f"--outline-error-px must be a number of pixels >= 0, got {args.outline_error_px:g}")
    if not 2 <= args.rest_degree <= 16:
        raise WitherInputError(f"--rest-degree must be 2 to 16, got {args.rest_degree}")
    if not (math.isfinite(args.mass_sigma_g) and args.mass_sigma_g > 0):
        raise WitherInputError(f"--mass-sigma-g must be a positive number of grams, got {args.mass_sigma_g:g}")
    table = fitting.read_photo_table(args.photos)
    spec = fitting.photos.read_board(args.board)
    mass = None
    if args.mass is not None:
        mass = fitting.load_curve(args.mass)
        if mass.quantity != "mass_kg":
            raise WitherInputError(f"{args.mass}: the scale readings need a mass column (mass_g or mass_kg), not a volume")
        mass = fitting.photos.on_photo_clock(mass, table)  # a reading and a photo of one day: one time of the fit
    days = sorted({t / 86400 for t in table.times_s})
    if len(days) < 2 and mass is None:
        raise WitherInputError(f"{args.photos}: every photo is of one day (day {table.origin_s / 86400:g}); one day's silhouettes "
                               f"show the fruit, not how it withers, and determine no {', '.join(names)}: add photos of later days, "
                               "or scale readings with --mass")
    free_size = args.day_size == "free" or (args.day_size == "auto" and mass is not None)
    if free_size and mass is None:
        raise WitherInputError("--day-size free needs --mass: with each day's size free, the scale readings measure the physics")
    preset = fruit_from_flags(args)  # before any compute: an unknown fruit is refused here
    size_m = _fruit_size(args, preset)
    last = max(table.times_s)
    check_steps(args, last, f"{args.photos}: the last photos (day {(last + table.origin_s) / 86400:g})")
    if mass is not None:
        check_steps(args, float(mass.times_s[-1]), f"{args.mass}: the last reading (day {(mass.times_s[-1] + table.origin_s) / 86400:g})")

    t0 = time.perf_counter()
    n = len(table.paths)
    say(f"calibrating {n} photos against the {spec.squares_x}x{spec.squares_y} board ...")
    cal = fitting.calibrate(table.paths, spec)
    calibration_s = time.perf_counter() - t0
    i = cal.intrinsics
    say(f"  fx {i.fx:.1f} fy {i.fy:.1f} cx {i.cx:.1f} cy {i.cy:.1f} px, k1 {i.k1:.4f} k2 {i.k2:.4f}; RMS {cal.rms_px:.3f} px")
    masks, images = [], []
    t_seg = time.perf_counter()
    for k, (path, pose) in enumerate(zip(table.paths, cal.photos)):
        image = fitting.photos.undistort(fitting.photos.read_photo(path), i)
        masks.append(fitting.segment_photo(image, i, pose, spec, size_m, name=str(path)))
        images.append(image)
        say(f"  segmented {k + 1}/{n}: {Path(path).name}")
    seg_s = time.perf_counter() - t_seg
    rest = table.at(table.rest_time_s)
    t_mesh = time.perf_counter()
    hull = fitting.visual_hull([masks[k] for k in rest], i, [cal.photos[k] for k in rest], names=[str(table.paths[k]) for k in rest])
    hull_s = time.perf_counter() - t_mesh
    say(f"rest mesh: visual hull of {len(rest)} views, {hull.volume * 1e6:.1f} ml")
    if mass is not None:  # before the meshing: wrong units are refused at once
        fitting.photos.check_mass_units(float(mass.values[0]), float(hull.volume), float(preset.density), str(args.mass))

    if args.fit_px == "auto":
        fit_px, fit_px_from = fitting.photos.fit_px(masks, i)
        fit_px_from = {"chosen": "auto: the largest fruit crop at the photos' own resolution", **fit_px_from}
    else:
        fit_px, fit_px_from = args.fit_px, {"chosen": "--fit-px"}
    cameras, observations = fitting.photos.photo_observations(table, i, cal.photos, masks, size=fit_px)
    refined, registration = None, None
    if args.rest_surface == "refined":
        say(f"refining the rest surface against all {len(observations)} photos (a smooth surface, a size and pose a day) ...")
        refined = fitting.refine_surface(hull, cameras, observations, degree=args.rest_degree, floor_z=0.0)  # the fruit stands on the board
        registration = refined.registration
        say(f"  {refined.volume_m3 * 1e6:.1f} ml ({refined.volume_m3 / hull.volume - 1:+.1%} on the hull), "
            f"mean IoU {sum(refined.iou_after) / len(refined.iou_after):.3f}; {refined.result} in {refined.num_steps} steps")
    refine_s = time.perf_counter() - t_mesh

    with atomic_out(out, args.overwrite) as tmp:
        (tmp / "rest_mesh").mkdir()
        surface = tmp / "rest_mesh" / "surface.obj"
        hull.export(tmp / "rest_mesh" / "hull.obj")
        (hull if refined is None else refined.mesh).export(surface)
        args.mesh = str(surface)
        model, fruit, params = setup_run(args)
        mesh_s = time.perf_counter() - t_mesh
        say(f"  {model.n_tets} tets")
        if registration is None:
            registration = fitting.initial_registration(cameras, observations)
        if free_size:
            registration = registration.with_scale()
        band = None if args.band_px == 0 else float(args.band_px)
        say(f"fitting {', '.join(names)} to {len(observations)} silhouettes ({fit_px} px" + (f", {band:g} px band" if band else "") + "), "
            f"{len(registration.times_s)} day poses" + (f" and {mass.n} scale readings" if mass is not None else "") + " ...")
        photo_px = fitting.photos.PHOTO_OUTLINE_ERROR_PX if args.outline_error_px is None else args.outline_error_px
        floor = fitting.photos.outline_floor_px(masks, i, fit_px, photo_px=photo_px)
        t_fit = time.perf_counter()
        fit = fitting.fit_silhouettes(model, params, cameras, observations, names, mass=mass,
                                      loss=fitting.LossOptions(mass_sigma_kg=args.mass_sigma_g / 1e3, band=band),
                                      nuisances=fitting.NuisanceOptions(image_offset="shared", registration=registration),
                                      solver=fitting.SolverOptions(method=args.solver, max_steps=args.max_steps),
                                      intervals=fitting.IntervalOptions(kind=args.intervals, outline_floor_px=floor, rest_from_first=True))
        fit_s = time.perf_counter() - t_fit
        report = fit.report
        extra = {
            "photos": {"table": str(args.photos), "n_photos": n, "days": sorted({t / 86400 for t in table.times_s}),
                       "fit_px": fit_px, "fit_px_from": fit_px_from,
                       "band_px": report.stats["band_px"], "band_fell_back": report.stats["band_fell_back"],
                       "n_rows": report.stats["n_rows"], "iou": dict(zip(cameras, fit.iou)),
                       "outline_error_floor": {"photo_px": photo_px, "fit_px": floor,
                                               "from": "--outline-error-px" if args.outline_error_px is not None
                                               else "fitting.photos.PHOTO_OUTLINE_ERROR_PX"}},
            "rest_mesh": {"views": len(rest), "hull_volume_m3": float(hull.volume), "tets": model.n_tets,
                          "surface": args.rest_surface, "volume_m3": float(hull.volume if refined is None else refined.volume_m3),
                          "refinement": None if refined is None else {
                              "photos": len(observations), "degree": refined.degree, "result": refined.result,
                              "num_steps": refined.num_steps, "band_px": refined.band, "mean_iou": sum(refined.iou_after) / len(refined.iou_after),
                              "below_board_m3": refined.below_floor_m3,
                              "scales": {f"{t / 86400:g}": v for t, v in refined.scales.items()}},
                          "limits": "a visual hull cannot see concavities (an apple's stem cavity): its volume is an upper bound"},
            "day_size": "free (a nuisance per later day)" if free_size else "from the physics",
            "run": {"fruit": fruit.name, "mode": args.mode, "dt_s": args.dt, "dtype": "float64" if args.float64 else "float32"},
            "timing_s": {"calibration_per_photo": calibration_s / n, "segmentation_per_photo": seg_s / n,
                         "rest_mesh": mesh_s - (refine_s - hull_s), "refine_surface": refine_s - hull_s, "fit": fit_s, "total": time.perf_counter() - t0},
        }
        fitting.photos.write_cameras(tmp / "cameras.json", cal)
        names_ = fitting.photos.photo_names(table)
        for name, image, m in zip(names_, images, masks):
            fitting.photos.write_overlay(tmp / "masks" / f"{name}.png", image, m)
            fitting.silhouettes.write_mask(tmp / "masks" / f"{name}_mask.png", m)
        fitting.photos.write_fit_overlays(tmp / "fit_overlays", fit)
        fitting.curves.write_silhouette_curve(tmp / "fitted_curve.csv", fit.curve)
        if mass is not None:
            fitting.photos.plot_mass_fit(tmp / "mass_fit.png", fit)
        fitting.write_fit_json(tmp / "fit.json", report, extra)
    _print_report(report, args.quiet)
    if not args.quiet:
        for t, pose in fit.poses.items():
            print(f"day {t / 86400:g}: turned {pose[0]:+.2f} deg, moved ({pose[1]:+.2f}, {pose[2]:+.2f}, {pose[3]:+.2f}) mm")
        st = report.stats
        print(f"{st['solver']}: {st['result']} in {st['num_steps']} steps; mean IoU {st['mean_iou']:.4f}; "
              f"{time.perf_counter() - t0:.0f} s in all; wrote {out}/")
    if not report.converged:
        print(f"error: the fit did not converge ({report.stats['result']}); what it reached is in {out}/fit.json", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    return 0

