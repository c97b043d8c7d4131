"""``wither simulate``: one withering run, written to a run folder."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from wither_jax import CONTRACTIONS, PARAMETERS, SECONDS_PER_DAY, SKIN_PARAMETERS, ParameterError, WitherInputError, check_parameters, package_versions
from ._output import atomic_out, check_out

# The fruit whose properties a run takes when --fruit is not given.
DEFAULT_FRUIT = "apple"

def add_mesh_arguments(p) -> None:
    """How a surface becomes tets (shared by ``mesh`` and the simulation flags)."""
    p.add_argument("--scale", type=float, default=None, help="multiply mesh coordinates by this")
    p.add_argument("--size", type=float, default=None, help="rescale a surface so its largest extent is this many metres")
    p.add_argument("--edge-length", type=float, default=None, help="target tet edge length after scaling, m (default: 1/20 of the diagonal)")
    p.add_argument("--core", default=None, help="inner closed surface (pit/core): material 1")
    p.add_argument("--allow-any-size", action="store_true",
                   help="take a mesh of any size as it is (default: a mesh outside 1 mm .. 3 m across is refused as in other units)")

def add_simulation_arguments(p, contraction: str = "shape") -> None:
    """The flags that define a run (shared by ``simulate``, ``fit`` and ``batch``; ``fit``
    defaults to the ``solve`` contraction, whose result does not depend on the mesh)."""
    p.add_argument("--fruit", default=None, help=f"fruit name: apple, grape, orange, pear, plum (each with its own packaged mesh and "
                                                 f"skin), or one in --fruits (default: {DEFAULT_FRUIT})")
    p.add_argument("--fruits", default=None, metavar="FILE.toml", help="TOML file of extra fruits")
    p.add_argument("--mesh", default=None, help="surface .obj (tetrahedralised, cached) or TetGen .node (used as it is); default: the fruit's packaged "
                        "mesh (the embedded apple's, rescaled, for a fruit of --fruits without one)")
    add_mesh_arguments(p)
    p.add_argument("--mode", choices=("physical", "constant", "random"), default="physical", help="water-loss law (default: physical)")
    p.add_argument("--contraction", choices=CONTRACTIONS, default=contraction,
                   help=f"shape: one mean of rotated rest-shape targets per step (fast); solve: those targets met by the "
                        f"whole mesh each step (mesh-independent, 11-18x slower); thesis: the thesis's shrink-only mean "
                        f"(default: {contraction})")
    p.add_argument("--volume-iterations", type=int, default=0, help="volume-projection sweeps after the shape/solve step (default 0)")
    for row in PARAMETERS.values():  # the physical parameters: flag, default and help from the one table
        if row.flag is not None:
            p.add_argument(row.flag, type=float, default=row.default_for(), help=row.flag_help())
    p.add_argument("--seed", type=int, default=0, help="seed of the random mode (default: 0)")
    p.add_argument("--float64", action="store_true", help="compute in float64 (default float32)")

def register(sub) -> None:
    p = sub.add_parser("simulate", help="simulate a withering fruit and write curves, frames and surfaces")
    add_simulation_arguments(p)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--days", type=float, default=None, help="simulated time in days (default: 30)")
    g.add_argument("--steps", type=int, default=None, help="number of steps")
    p.add_argument("--save-every", type=int, default=None, help="steps between saved rows (default: ~30 rows)")
    p.add_argument("--out", required=True, help="output folder (refused if it exists, unless --overwrite)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    add_skin_arguments(p)
    p.set_defaults(run=run)

def add_skin_arguments(p) -> None:
    """The skin model: today's texture skin, or an elastic shell that wrinkles (`wither_jax.shell`)."""
    p.add_argument("--skin", choices=("texture", "shell"), default="texture",
                   help="texture: the skin follows the flesh, wrinkles are a bump map (default); shell: a thin elastic "
                        "shell relaxed on the flesh at every saved row, so it buckles into wrinkles and folds")
    for row in SKIN_PARAMETERS.values():  # the mechanics: flag, help and bounds from the one table
        p.add_argument(row.flag, type=float, default=None, metavar=row.units.upper() if row.units != "1" else "X",
                       help=row.flag_help())
    p.add_argument("--skin-solver", choices=("newton", "lbfgs"), default="newton",
                   help="newton: Newton steps on the sparse Hessian, rows converged to force balance and stability "
                        "(default); lbfgs: L-BFGS, for comparison")
    p.add_argument("--skin-contact", choices=("on", "off"), default="on",
                   help="on: the skin cannot pass through itself (IPC barrier and collision-free steps; default)")
    p.add_argument("--skin-edge", type=float, default=None, metavar="M",
                   help="skin mesh edge length, m (default: predicted wavelength / 8, capped at --skin-max-faces)")
    p.add_argument("--skin-max-faces", type=int, default=100_000, help="cap on the skin mesh's triangles (default: 100000)")
    p.add_argument("--skin-seed", type=int, default=0, help="seed of the symmetry-breaking perturbation (default: 0)")

def _skin_flag_values(args) -> dict:
    """The mechanics flags given, by `ShellSettings` field."""
    return {name: getattr(args, row.flag[2:].replace("-", "_")) for name, row in SKIN_PARAMETERS.items()
            if getattr(args, row.flag[2:].replace("-", "_")) is not None}

def shell_settings(args, fruit):
    """`ShellSettings` from the flags and the fruit's preset (checked before any compute)."""
    from wither_jax.shell import ShellSettings, check_max_faces

    given = _skin_flag_values(args)
    if args.skin_edge is not None and not (math.isfinite(args.skin_edge) and 0 < args.skin_edge <= 0.05):
        raise WitherInputError(f"--skin-edge must be a length in (0, 0.05] m, got {args.skin_edge}")
    required = ("thickness_m", "skin_modulus_pa", "skin_poisson", "flesh_modulus_pa", "flesh_poisson", "skin_shrinkage")
    missing = [SKIN_PARAMETERS[n].flag for n in required
               if n not in given and getattr(fruit, "skin_" + n if n == "thickness_m" else n, None) is None]
    if missing:
        raise WitherInputError(f"fruit {fruit.name!r} has no skin preset for {', '.join(missing)}; give them as flags or in its fruits file")
    if args.skin_solver == "lbfgs" and args.skin_contact == "on":
        raise WitherInputError("--skin-contact on needs --skin-solver newton (give --skin-contact off with lbfgs)")
    check_max_faces(args.skin_max_faces, "--skin-max-faces")
    try:  # the table's bounds, checked by ShellSettings, said about the flags
        return ShellSettings.from_fruit(fruit, **given, edge_m=args.skin_edge, seed=args.skin_seed,
                                        max_faces=args.skin_max_faces, solver=args.skin_solver,
                                        contact=args.skin_contact == "on")
    except ParameterError as e:
        raise WitherInputError(f"{SKIN_PARAMETERS[e.subject[0]].flag} {e.detail}") from None

def shell_surface(args, model, fruit):
    """The skin surface the shell is refined from: the run's OBJ (the fruit's packaged one without
    ``--mesh``) if it matches the mesh, else the tet boundary."""
    import numpy as np

    from wither_jax.skin import fit_to_mesh, load_surface_obj

    if args.mesh is None:
        path = packaged_files(fruit).surface
    else:
        path = args.mesh if str(args.mesh).lower().endswith(".obj") else None
    if path is not None:
        surface = load_surface_obj(path)
        fitted = fit_to_mesh(surface, model.rest_nodes) if surface is not None else None
        if fitted is not None:
            return fitted.vertices, fitted.faces, str(path)
    faces = model.boundary_faces
    used, inverse = np.unique(faces, return_inverse=True)
    return model.rest_nodes[used], inverse.reshape(-1, 3), "tet-mesh boundary"

def fruit_from_flags(args):
    """The `Fruit` of ``--fruit`` (default: the apple) and ``--fruits``; an unknown name is said with the flags."""
    from wither_jax import builtin_fruits, load_fruit

    name = args.fruit or DEFAULT_FRUIT
    if args.fruits is None and name not in builtin_fruits():
        raise WitherInputError(f"unknown fruit {name!r}; known: {', '.join(sorted(builtin_fruits()))} (add one with --fruits FILE.toml)")
    return load_fruit(name, args.fruits)

def check_mesh_flags(args, mesh) -> None:
    """The mesh flags' numbers, and ``--size``/``--edge-length``/``--core`` refused for a TetGen mesh
    (used as it is) or without one (``mesh`` None: the fruit's packaged mesh), before loading it."""
    for name in ("size", "edge_length", "scale"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise WitherInputError(f"--{name.replace('_', '-')} must be a positive number, got {v}")
    if args.size is not None and args.scale is not None:
        raise WitherInputError("give --scale or --size, not both")
    if mesh is None:
        if args.size is not None or args.edge_length is not None or args.core is not None:
            raise WitherInputError("--size, --edge-length and --core need a surface --mesh")
        return
    if Path(mesh).suffix.lower() in (".node", ".ele", ".face", "") and (
            args.size is not None or args.edge_length is not None or args.core is not None):
        raise WitherInputError("--size, --edge-length and --core apply to surface meshes, not to TetGen files")

def check_run_flags(args):
    """The shared flags' checks that need no mesh (the fruit, the mesh flags, the physical
    parameters), before any work; returns the `Fruit` and the physical flags given."""
    fruit = fruit_from_flags(args)
    physical = {n: getattr(args, n) for n, row in PARAMETERS.items() if row.flag is not None}
    try:
        check_parameters({n: v for n, v in physical.items() if v is not None}, args.mode)  # before any mesh is loaded
    except ParameterError as e:
        raise flag_error(e) from None
    check_mesh_flags(args, args.mesh)
    return fruit, physical

def check_steps(args, t_max_s: float, what: str) -> int:
    """The steps of ``--dt`` that reach ``t_max_s`` (``what``: the time as said in the error),
    refused past what a rollout holds (`wither_jax.steps_to_reach`), before any work."""
    from wither_jax import steps_to_reach

    if not (math.isfinite(args.dt) and args.dt > 0):
        raise WitherInputError(f"--dt must be a positive number, got {args.dt}")
    return steps_to_reach(t_max_s, args.dt, what)

def setup_run(args):
    """Model, fruit and Params from the shared flags (validated before any compute)."""
    import jax

    from wither_jax import fruit_model, load_model, make_params

    if args.float64:
        # The CLI is an application: it may choose the precision (a library import never does).
        jax.config.update("jax_enable_x64", True)
    fruit, physical = check_run_flags(args)
    if args.mesh is None:  # the fruit's packaged mesh; the embedded apple's, rescaled, for a fruit without one
        model = fruit_model(fruit, scale=args.scale, any_size=args.allow_any_size)
    else:
        model = load_model(args.mesh, scale=args.scale, size=args.size, edge_length=args.edge_length, core=args.core,
                           any_size=args.allow_any_size)
    try:
        params = make_params(model, fruit, mode=args.mode, contraction=args.contraction,
                             volume_iterations=args.volume_iterations, dtype="float64" if args.float64 else "float32",
                             **physical)
    except ParameterError as e:  # also the fruit's own values (ks, water_content, density)
        raise flag_error(e) from None
    return model, fruit, params

def check_rows_memory(model, n_steps: int, save_every: int) -> None:
    """Refuse a run whose saved rows (positions and water of every node and tet, float32, on the
    device and again on the host) would not fit in memory, before it starts."""
    from wither_jax import check_memory

    rows = n_steps // save_every + 2
    check_memory(2 * rows * 4 * (3 * model.n_nodes + model.n_tets),
                 f"saving {rows} rows of the {model.n_tets}-tet mesh", "save fewer rows with a larger --save-every")

def flag_error(e: ParameterError) -> WitherInputError:
    """A message about `make_params` arguments, said about the flags (``--phi-min must be < 1, got 2``)."""
    flags = [PARAMETERS[n].flag or n for n in e.subject]
    subject = flags[0] if len(flags) == 1 else f"{'*'.join(e.subject)} of {' and '.join(flags)}"
    return WitherInputError(f"{subject} {e.detail}")

def packaged_files(fruit):
    """The packaged `wither_jax.FruitFiles` a run without ``--mesh`` takes: the fruit's own, or the default
    fruit's (the embedded apple's, rescaled by `wither_jax.fruit_model`) for a fruit without any."""
    from wither_jax import fruit_files

    return fruit_files(fruit.name) or fruit_files(DEFAULT_FRUIT)

def mesh_source(args, fruit) -> str:
    """The run's mesh as ``summary.json`` names it: the ``--mesh`` path, else `wither_jax.FruitFiles.source`
    (``"embedded grape"``), or ``"embedded apple"`` for a fruit without a packaged mesh."""
    return str(args.mesh) if args.mesh else packaged_files(fruit).source

def run_record(args, fruit, model) -> dict:
    """What a fit's ``fit.json`` says of the run it fitted: fruit, mesh, tets, mode, step and float type."""
    return {"fruit": fruit.name, "mesh": mesh_source(args, fruit), "tets": model.n_tets,
            "mode": args.mode, "dt_s": args.dt, "dtype": "float64" if args.float64 else "float32"}

def describe_run(args, fruit) -> str:
    """What a run is of: the mesh and whose properties it takes, the default said as such."""
    if args.mesh is None:
        from wither_jax import fruit_files

        if fruit_files(fruit.name) is None:
            return f"{fruit.name} (the embedded apple mesh, rescaled)"
        return fruit.name if args.scale is None else f"{fruit.name} (its embedded mesh, scaled by {args.scale:g})"
    whose = f"{fruit.name}'s properties" + ("" if args.fruit else " (the default fruit; choose one with --fruit)")
    return f"{Path(args.mesh).name} with {whose}"

def echo_inputs(args, params) -> dict:
    """The physical inputs as the user gave them; the defaults Params resolved (Ks of the fruit,
    the ideal shrinkage, ...) at the shortest decimal that gives the same number in its dtype
    (0.6, not float32's 0.6000000238418579)."""
    import numpy as np

    def shortest(v):
        v = np.asarray(v)
        return float(np.format_float_positional(v.item() if v.dtype == np.float64 else np.float32(v), unique=True, trim="-"))

    out = {}
    for k in ("ks", "rate", "diffusivity", "shrinkage", "temperature", "rh", "vpl", "phi_min", "water_content", "density"):
        given = getattr(args, k, None)
        out[k] = float(given) if given is not None else shortest(getattr(params, k))
    return out

def run(args) -> int:
    import numpy as np

    from wither_jax import init_state, simulate, write_run

    from wither_jax import MAX_STEPS

    out = check_out(args.out, args.overwrite)
    if args.steps is not None:
        if not 1 <= args.steps <= MAX_STEPS:
            raise WitherInputError(f"--steps must be in 1..{MAX_STEPS} (what a run holds), got {args.steps}")
        n_steps = args.steps
    else:
        days = 30.0 if args.days is None else args.days
        if not (math.isfinite(days) and days > 0):
            raise WitherInputError(f"--days must be positive, got {days}")
        check_steps(args, days * SECONDS_PER_DAY, "--days")
        n_steps = max(1, round(days * SECONDS_PER_DAY / args.dt))
    save_every = args.save_every if args.save_every is not None else max(1, n_steps // 30)
    if save_every < 1:
        raise WitherInputError("--save-every must be at least 1")
    shell = None
    if args.skin == "shell":
        import jax

        settings = shell_settings(args, fruit_from_flags(args))
        # The shell's energy is solved in float64 (the CLI is an application and may choose).
        jax.config.update("jax_enable_x64", True)
    elif _skin_flag_values(args) or args.skin_edge is not None:
        raise WitherInputError("the --skin-*/--flesh-*/--turgor-*/--cell-*/--wall-* flags need --skin shell")
    model, fruit, params = setup_run(args)
    check_rows_memory(model, n_steps, save_every)
    if args.skin == "shell":
        from wither_jax.shell import MAX_FACES, estimated_faces

        surf_v, surf_f, surf_source = shell_surface(args, model, fruit)
        n_faces = estimated_faces(surf_v, surf_f, settings, check=False)
        if args.skin_edge is not None and n_faces > settings.max_faces:  # an edge that needs too many triangles
            raise WitherInputError(f"--skin-edge {args.skin_edge:g} m needs ~{n_faces} triangles on this skin, more than the cap "
                                   f"{settings.max_faces} (raise --skin-max-faces, at most {MAX_FACES}, or coarsen the edge)")

    t0 = time.perf_counter()
    timing: dict = {}
    state, curve = simulate(model, params, init_state(model, params, seed=args.seed), n_steps, save_every, save_fields=True, progress=not args.quiet, timing=timing)
    if args.skin == "shell":
        from wither_jax.shell import relax_run

        mass = np.asarray(curve.observables.mass_kg, np.float64)
        shell = relax_run(model.rest_nodes, model.tets, np.asarray(curve.positions), surf_v, surf_f, settings,
                          phi_rows=np.asarray(curve.phi), mass_loss_percent=100.0 * (1.0 - mass / mass[0]),
                          progress=not args.quiet, log=(lambda _m: None) if args.quiet else print)
        shell.summary["surface"] = surf_source
    wall = time.perf_counter() - t0
    o = curve.observables
    v0, v1 = float(o.volume_m3[0]), float(o.volume_m3[-1])
    wf = float(o.water_fraction[-1])
    beta = float(params.shrinkage)
    implied = float(model.rest_volume.sum()) * (1 - beta * (1 - wf))
    final = {
        "time_days": float(o.time_s[-1]) / SECONDS_PER_DAY,
        "volume_m3": v1,
        "volume_ratio": v1 / v0,
        "water_implied_volume_m3": implied,
        "volume_vs_water_implied": v1 / implied - 1.0,
        "water_fraction": wf,
        "mass_kg": float(o.mass_kg[-1]),
        "mass_loss_percent": 100.0 * (1 - float(o.mass_kg[-1]) / float(o.mass_kg[0])),
        "inverted_tets_max": int(np.max(o.inverted_tets)),
        "non_finite": bool(not np.all(np.isfinite(np.asarray(curve.positions[-1])))),
    }
    summary = {
        "title": f"{describe_run(args, fruit)}, {args.mode} mode, {args.temperature:g} C, RH {args.rh:g}",
        "fruit": fruit.__dict__,
        "mesh": {"source": mesh_source(args, fruit), **model.stats()},
        "inputs": {
            "mode": args.mode,
            "contraction": args.contraction,
            "steps": n_steps,
            "save_every": save_every,
            "dt_s": args.dt,
            "seed": args.seed,
            "dtype": "float64" if args.float64 else "float32",
            "fruit_given": args.fruit is not None,
            **echo_inputs(args, params),
        },
        "final": final,
        "skin": shell.summary if shell is not None else {"model": "texture"},
        "ms_per_step": timing.get("ms_per_step"),
        "wall_s": wall,
        "versions": package_versions(("wither-jax", "jax", "jaxlib", "equinox", "numpy", "trimesh", "pytetwild")),
    }
    with atomic_out(out, args.overwrite) as tmp:
        write_run(tmp, model, curve, summary, shell=shell)
    if final["inverted_tets_max"]:
        first = int(np.argmax(np.asarray(o.inverted_tets) > 0))
        print(f"warning: {final['inverted_tets_max']} of {model.n_tets} tets inverted (the first on day "
              f"{float(o.time_s[first]) / SECONDS_PER_DAY:.1f}, at {100 * (1 - float(o.volume_m3[first]) / v0):.0f} % volume "
              f"lost): the flesh is crushed there (around a stone that does not shrink, or by very fast drying); "
              f"its volumes and the skin over it are not to be trusted (try --contraction solve)", file=sys.stderr)
    if args.quiet:
        return 0
    print(
        f"{describe_run(args, fruit)}: {final['time_days']:.1f} days, volume {100 * (final['volume_ratio'] - 1):+.2f} %, "
        f"mass {-final['mass_loss_percent']:+.2f} %, water left {100 * wf:.1f} %, "
        f"inverted tets {final['inverted_tets_max']}, {summary['ms_per_step'] or float('nan'):.2f} ms/step"
    )
    if shell is not None:
        sk = shell.summary
        mm = (lambda v: "n/a (unconverged)" if v is None else f"{1e3 * v:.2f} mm")  # noqa: E731
        solver = sk["solver"]
        wavelength = (mm(sk["wavelength_m"]) if sk["wavelength_resolved"] else
                      f"n/a (finer than the mesh's {1e3 * sk['edge_m']:.3g} mm edges)")
        print(f"skin shell: {sk['faces']} triangles, mismatch {100 * sk['mismatch_strain']:.1f} % "
              f"(onset {100 * sk['predicted_onset_strain']:.2f} %), wavelength {wavelength} "
              f"(predicted {1e3 * sk['predicted_wavelength_m']:.2f} mm), amplitude {mm(sk['amplitude_m'])}, "
              f"fold depth {mm(sk['fold_depth_m'])}, {solver['iterations_total']} {args.skin_solver} iterations, "
              f"{'all rows converged' if solver['all_converged'] else 'NOT all rows converged'}, "
              f"{sk['self_intersections']} self-intersections")
    print(f"wrote {out}/ (curve.csv, summary.json, frames.npz, surface_final.obj/.ply, curves.png"
          + (", skin_shell.npz)" if shell is not None else ")"))
    return 0
