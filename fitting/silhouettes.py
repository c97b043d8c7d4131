"""Fit simulation parameters to silhouettes over time.

    python -m fitting.silhouettes --silhouettes manifest.json --mesh FILE [simulate flags] --fit ks,diffusivity|loss_field --out DIR

The simulate flags (``--mesh``, ``--fruit``, ``--mode``, ``--dt``,
``--temperature``, ...) fix what is not fitted and start what is; the mesh
stays where its file puts it (the manifest's cameras see it there). ``DIR``
gets ``fit.json`` (the curve fits' format, plus per-observation IoU),
``silhouette_overlay.png`` (target mask in grey, fitted outline in red, per
view and time) and ``fitted_curve.csv`` (time_days, volume_m3, mass_kg).
Exit status 0 (converged), 2 (bad input, one-line message), 3 (not
converged; results still written, ``"converged": false``).

`run_silhouette_fit(args)` is the entry point for ``wither fit --silhouettes``.
"""

from __future__ import annotations

import sys



def add_silhouette_arguments(p) -> None:
    """The flags of a silhouette fit: ``wither fit``'s plus ``--silhouettes`` and the rasteriser's."""
    from wither_jax.cli._fit_cmd import add_fit_arguments, add_silhouette_flags

    add_fit_arguments(p)
    add_silhouette_flags(p)


def run_silhouette_fit(args) -> int:
    """Run a silhouette fit from parsed ``wither fit``-style arguments; returns the exit status.

    Needs ``args.silhouettes`` and the other flags of `add_silhouette_flags`.
    Raises `WitherInputError` on bad input.
    """
    import numpy as np
    from wither_jax import WitherInputError
    from wither_jax.cli._output import atomic_output_dir, check_output_dir
    from wither_jax.cli._fit_cmd import check_fit_arguments
    from wither_jax.cli._simulate_cmd import setup_run

    import fitting
    from fitting._report import _atomic_write_text
    from fitting._silhouette_fit import fit_silhouettes, plot_overlays

    if args.silhouettes is None:
        raise WitherInputError("give the silhouettes with --silhouettes MANIFEST.json")
    out = check_output_dir(args.out, args.overwrite)
    names = fitting.parse_parameter_names(args.fit)
    cameras, observations = fitting.load_manifest(args.silhouettes)
    solver_kw = check_fit_arguments(args)
    sigma = float(args.sigma)
    if not sigma > 0:
        raise WitherInputError("--sigma must be > 0")
    model, fruit, params = setup_run(args)
    fit = fit_silhouettes(model, params, cameras, observations, names, method=args.solver, max_steps=args.max_steps,
                          patches=args.patches, sigma=sigma,
                          contour_weight=float(args.contour_weight), multistart=args.multistart,
                          seed=args.multistart_seed, intervals=args.intervals,
                          target=args.mask_target, **solver_kw)
    report = fit.report
    extra = {
        "silhouettes": {"manifest": str(args.silhouettes), "cameras": list(cameras), "n_observations": len(observations),
                        "iou": fit.iou},
        "run": {"fruit": fruit.name, "mesh": str(args.mesh) if args.mesh else "embedded apple", "tets": model.n_tets,
                "mode": args.mode, "dt_s": args.dt, "dtype": "float64" if args.float64 else "float32"},
    }
    with atomic_output_dir(out, args.overwrite) as tmp:
        fitting.write_fit_json(tmp / "fit.json", report, extra)
        plot_overlays(tmp, fit)
        c = fit.curve
        lines = ["time_days,volume_m3,mass_kg"] + [f"{t / 86400.0!r},{v!r},{m!r}" for t, v, m in
                                                   zip(c["time_s"].tolist(), c["volume_m3"].tolist(), c["mass_kg"].tolist())]
        _atomic_write_text(tmp / "fitted_curve.csv", "\n".join(lines) + "\n")
    for w in report.warnings:
        if not w.startswith("not converged"):
            print(f"warning: {w}", file=sys.stderr)
    if not args.quiet:
        for n in report.names:
            if n == "loss_field":
                v = np.asarray(report.values[n])
                print(f"loss_field: {len(v)} patch multipliers, largest {v.max():.3g} at patch {int(v.argmax())} (see fit.json)")
            else:
                lo, hi = report.ci95[n]
                print(f"{n} = {report.values[n]:.6g}  (95 % CI {lo:.6g} .. {hi:.6g})")
        st = report.stats
        print(f"{st['solver']}: {st['result']} in {st['num_steps']} steps, {st['wall_s']:.1f} s; mean IoU {st['mean_iou']:.4f}; "
              f"wrote {out}/ (fit.json, silhouette_overlay.png, fitted_curve.csv)")
    from fitting._report import exit_status

    return exit_status(report, out)


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    from ._report import script_main

    return script_main(argv, "python -m fitting.silhouettes", __doc__, add_silhouette_arguments, "silhouettes", run_silhouette_fit)


if __name__ == "__main__":
    sys.exit(main())
