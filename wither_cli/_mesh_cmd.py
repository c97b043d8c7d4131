"""``wither mesh``: a surface OBJ in, TetGen ``.node/.ele/.face`` out."""

from __future__ import annotations

from wither_jax import WitherInputError
from ._output import atomic_out, check_out
from ._simulate_cmd import add_mesh_arguments, check_mesh_flags


def register(sub) -> None:
    p = sub.add_parser("mesh", help="tetrahedralise a surface mesh (fTetWild) into TetGen files")
    p.add_argument("input", help="closed surface mesh (.obj/.ply/.stl)")
    p.add_argument("--out", required=True, help="output folder")
    add_mesh_arguments(p)
    p.add_argument("--name", default="mesh", help="base name of the TetGen files (default: mesh)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.set_defaults(run=run)


def run(args) -> int:

    from wither_jax import load_model, write_tetgen

    if args.edge_length is not None and not args.edge_length > 0:
        raise WitherInputError("--edge-length must be positive")
    check_mesh_flags(args, args.input)
    out = check_out(args.out, args.overwrite)
    with atomic_out(out, args.overwrite) as tmp:
        model = load_model(args.input, scale=args.scale, size=args.size, edge_length=args.edge_length, core=args.core, cache_dir=out.parent / ".wither-cache")
        write_tetgen(tmp / args.name, model.rest_nodes, model.tets, faces=model.boundary_faces, tet_attributes=model.material[:, None].astype(float))
    s = model.stats()
    print(f"wrote {out / args.name}.node/.ele/.face: {s['nodes']} nodes, {s['tets']} tets ({s['core_tets']} core), {s['skin_faces']} skin faces, mean edge {s['edge_length_mean_m'] * 1e3:.2f} mm")
    return 0
