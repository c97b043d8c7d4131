"""``wither fit``: fit simulation parameters to a mass/volume curve or to silhouettes over time.

The simulate flags fix everything that is not fitted and give the start of
what is. ``--target CURVE.csv`` writes ``DIR/fit.json``, ``fitted_curve.csv``,
``residuals.csv`` and the plots; ``--silhouettes MANIFEST.json`` writes
``fit.json`` (plus per-observation IoU), ``silhouette_overlay.png`` and
``fitted_curve.csv`` (time_days, volume_m3, mass_kg); both atomically. Exit
status: 0 converged, 2 bad input, 3 the fit did not converge (what it reached
is still written, marked ``"converged": false``).
"""

from __future__ import annotations

import math
import sys

from wither_jax import WitherInputError
from ._output import atomic_out, check_out
from ._simulate_cmd import add_simulation_arguments, check_run_flags, check_steps, run_record, setup_run



EXIT_NOT_CONVERGED = 3


def add_fit_arguments(p) -> None:
    """The flags of a fit (curve or silhouettes)."""
    add_simulation_arguments(p, contraction="solve")
    p.add_argument("--target", default=None, metavar="CURVE.csv", help="mass/volume curve: time_days|time_h|time_s, mass_kg|mass_g|volume_m3|volume_ml, optional sigma")
    p.add_argument("--fit", required=True, metavar="NAMES", help="comma-separated: ks, rate, diffusivity, shrinkage, temperature, rh, loss_multiplier")
    p.add_argument("--out", required=True, help="output folder (refused if it exists, unless --overwrite)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.add_argument("--solver", default="auto", choices=("auto", "lm", "gauss-newton", "bfgs"), help="optimiser (default auto: LM, BFGS for loss_multiplier)")
    p.add_argument("--max-steps", type=int, default=100, help="solver step limit per start (default 100)")
    p.add_argument("--multistart", type=int, default=0, metavar="N", help="extra starts from a Latin hypercube (default 0)")
    p.add_argument("--multistart-seed", type=int, default=0, help="seed of the hypercube and of the skin patches")
    p.add_argument("--patches", type=int, default=32, help="skin patches of loss_multiplier (default 32)")
    p.add_argument("--smoothness", type=float, default=None,
                   help="loss_multiplier smoothness weight (default 1 for curves; for silhouettes 1e-5 at 128^2, scaled by 128^2/pixels: fitting.silhouette_smoothness)")
    p.add_argument("--save-every", type=int, default=1, help="rollout steps between interpolated rows (default 1)")
    p.add_argument("--absolute", action="store_true", help="compare absolute values (default: the fruit-to-mesh size ratio is fitted in closed form)")
    p.add_argument("--quiet", action="store_true", help="print only errors")


def register(sub) -> None:
    p = sub.add_parser("fit", help="fit parameters to a mass/volume curve (and silhouettes)")
    add_silhouette_flags(p)
    add_fit_arguments(p)
    p.set_defaults(run=run)


def add_silhouette_flags(p) -> None:
    """The flags only a silhouette fit reads."""
    p.add_argument("--silhouettes", default=None, metavar="MANIFEST.json", help="silhouette manifest: cameras and timed masks (fits silhouettes instead of a curve)")
    p.add_argument("--sigma", type=float, default=1.0, help="soft-rasteriser blur for --silhouettes, px^2 (default 1)")
    p.add_argument("--contour-weight", type=float, default=0.0, help="weight of the distance-transform contour term for --silhouettes (default 0)")
    p.add_argument("--intervals", default="cluster", choices=("cluster", "gauss-newton"),
                   help="--silhouettes 95 %% intervals: cluster-robust over 16-px tiles (default) or Gauss-Newton (pixels independent)")
    p.add_argument("--mask-target", default="soft", choices=("soft", "binary"),
                   help="--silhouettes: compare with each mask drawn in the rasteriser's blur (default; unbiased) or with the binary mask")
    p.add_argument("--no-image-offset", action="store_true",
                   help="--silhouettes: do not fit each camera's sub-pixel image offset (a nuisance, fitted by default; fit.json stats.image_offset)")


def fit_names(args) -> tuple[str, ...]:
    """The parameter names of ``--fit``, validated (an empty list said with the flag)."""
    import fitting

    if not any(n.strip() for n in args.fit.split(",")):
        raise WitherInputError("--fit needs at least one parameter name")
    return fitting.parse_parameter_names(args.fit)


def check_fit_arguments(args) -> dict:
    """The checks both kinds of fit share, before any compute.

    Returns:
        The keywords the flags set (``smoothness`` only when given, so that each fit keeps its
        own default: 1 for curves, `fitting.silhouette_smoothness` for silhouettes).
    """
    if args.max_steps < 1:
        raise WitherInputError("--max-steps must be at least 1")
    if args.multistart < 0:
        raise WitherInputError("--multistart must be >= 0")
    if args.smoothness is None:
        return {}
    if not (math.isfinite(args.smoothness) and args.smoothness >= 0):
        raise WitherInputError(f"--smoothness must be a number >= 0, got {args.smoothness:g}")
    return {"smoothness": args.smoothness}


def run(args) -> int:
    """Run a fit from parsed arguments; returns the exit status."""
    if getattr(args, "silhouettes", None) is not None:
        if args.target is not None:
            raise WitherInputError("give --target or --silhouettes, not both (a joint fit is not implemented)")
        return run_silhouette_fit(args)
    if args.target is None:
        raise WitherInputError("give a target curve with --target CURVE.csv")
    import fitting

    out = check_out(args.out, args.overwrite)
    names = fit_names(args)
    target = fitting.load_curve(args.target)
    loss_kw = check_fit_arguments(args)
    if args.save_every < 1:
        raise WitherInputError("--save-every must be at least 1")
    check_run_flags(args)
    check_steps(args, float(target.times_s[-1]), f"{args.target}: the last time")
    n_unknown = (args.patches if "loss_multiplier" in names else 0) + len([n for n in names if n != "loss_multiplier"]) + (0 if args.absolute else 1)
    if target.n <= n_unknown and "loss_multiplier" not in names:
        raise WitherInputError(f"{target.source}: {target.n} points cannot determine {n_unknown} unknowns (with the size ratio); give more points")
    model, fruit, params = setup_run(args)
    report = fitting.fit_curve(
        model, params, target, names, patches=args.patches,
        curve=fitting.curves.CurveOptions(save_every=args.save_every, fit_scale=not args.absolute, **loss_kw),
        solver=fitting.SolverOptions(method=args.solver, max_steps=args.max_steps, multistart=args.multistart, seed=args.multistart_seed))
    extra = {
        "target": {"path": str(args.target), "quantity": target.quantity, "n_points": target.n, "has_sigma": target.sigma is not None},
        "run": run_record(args, fruit, model),
    }
    with atomic_out(out, args.overwrite) as tmp:
        fitting.write_fit_json(tmp / "fit.json", report, extra)
        fitting.curves.write_fitted_curve(tmp / "fitted_curve.csv", report, target)
        fitting.curves.write_residuals(tmp / "residuals.csv", report, target)
        fitting.curves.plot_fit(tmp, report, target, title=f"{fruit.name}, {args.mode} mode")
    _print_report(report, args.quiet)
    if not args.quiet:
        st = report.stats
        print(f"{st['solver']}: {st['result']} in {st['num_steps']} steps, {st['wall_s']:.1f} s; wrote {out}/ (fit.json, fitted_curve.csv, residuals.csv, fit_overlay.png, fit_residuals.png)")
    return exit_status(report, out)


def run_silhouette_fit(args) -> int:
    """``wither fit --silhouettes``: parsed arguments in, exit status out.

    The mesh stays where its file puts it (the manifest's cameras see it there).
    """

    import fitting

    if args.silhouettes is None:
        raise WitherInputError("give the silhouettes with --silhouettes MANIFEST.json")
    out = check_out(args.out, args.overwrite)
    names = fit_names(args)
    cameras, observations = fitting.load_manifest(args.silhouettes)
    loss_kw = check_fit_arguments(args)
    sigma = float(args.sigma)
    if not (math.isfinite(sigma) and sigma > 0):
        raise WitherInputError(f"--sigma must be a positive number of px^2, got {args.sigma:g}")
    if not (math.isfinite(args.contour_weight) and args.contour_weight >= 0):
        raise WitherInputError(f"--contour-weight must be a number >= 0, got {args.contour_weight:g}")
    check_run_flags(args)
    check_steps(args, max(o.time_s for o in observations), f"{args.silhouettes}: the last observation")
    model, fruit, params = setup_run(args)
    fit = fitting.fit_silhouettes(
        model, params, cameras, observations, names, patches=args.patches,
        loss=fitting.LossOptions(sigma=sigma, contour_weight=float(args.contour_weight), target=args.mask_target, **loss_kw),
        nuisances=fitting.NuisanceOptions(image_offset=not args.no_image_offset),
        solver=fitting.SolverOptions(method=args.solver, max_steps=args.max_steps, multistart=args.multistart, seed=args.multistart_seed),
        intervals=fitting.IntervalOptions(kind=args.intervals))
    report = fit.report
    extra = {
        "silhouettes": {"manifest": str(args.silhouettes), "cameras": list(cameras), "n_observations": len(observations),
                        "iou": fit.iou},
        "run": run_record(args, fruit, model),
    }
    with atomic_out(out, args.overwrite) as tmp:
        fitting.write_fit_json(tmp / "fit.json", report, extra)
        fitting.silhouettes.plot_overlays(tmp, fit)
        fitting.curves.write_silhouette_curve(tmp / "fitted_curve.csv", fit.curve)
    _print_report(report, args.quiet)
    if not args.quiet:
        st = report.stats
        print(f"{st['solver']}: {st['result']} in {st['num_steps']} steps, {st['wall_s']:.1f} s; mean IoU {st['mean_iou']:.4f}; "
              f"wrote {out}/ (fit.json, silhouette_overlay.png, fitted_curve.csv)")
    return exit_status(report, out)


def _print_report(report, quiet: bool) -> None:
    """Warnings (not the convergence one: `exit_status` says it) on stderr; values and intervals on stdout."""
    import numpy as np

    for w in report.warnings:
        if not w.startswith("not converged"):
            print(f"warning: {w}", file=sys.stderr)
    if quiet:
        return
    for n in report.names:
        if n == "loss_multiplier":
            v = np.asarray(report.values[n])
            print(f"loss_multiplier: {len(v)} patch multipliers, largest {v.max():.3g} at patch {int(v.argmax())} (see fit.json)")
        else:
            lo, hi = report.ci95[n]
            print(f"{n} = {report.values[n]:.6g}  (95 % CI {lo:.6g} .. {hi:.6g})")


def exit_status(report, out) -> int:
    """0 when the fit converged; else say so on stderr (what it reached is on disk) and return 3."""
    if report.converged:
        return 0
    st = report.stats
    print(f"error: the fit did not converge ({st['result']} after {st['num_steps']} of {st['max_steps']} steps); "
          f"wrote what it reached to {out}/ with \"converged\": false", file=sys.stderr)
    return EXIT_NOT_CONVERGED
