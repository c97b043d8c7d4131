"""Benchmark: a volume-curve fit on the embedded ~5k-tet apple, compilation included.

    python benchmarks/bench_fit.py                 # k and D, constant mode, dt = 1 day, float32
    python benchmarks/bench_fit.py --dt 43200 --float64

Target: ``data_synthetic/targets/apple_volume_constant_noisy.csv`` (16 points
over 30 days, 1 % noise), made on the apple surface re-tetrahedralised at
~25k tets with dt = 1 h (data_synthetic/make_targets.py). Fitted: rate k and
diffusivity D from the start k = 1e-6 1/s, D = 5e-10 m^2/s with
Levenberg-Marquardt and a forward-mode Jacobian (one vectorised jacfwd per
step, cached for the solver's linear algebra). The wall time is measured in a
fresh process from before the first JAX call of the fit to the report, so
every compilation is in it. Goal: <= 20 s on 2 CPU cores.

The constant mode's k is a per-skin-tet rate, so it depends on the mesh's
skin layer and on dt: the values recovered on the 5k apple are not the truth
of the 25k apple (printed beside it); the benchmark is about time.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dt", type=float, default=86400.0, help="fit time step, s (default 1 day)")
    ap.add_argument("--float64", action="store_true")
    ap.add_argument("--target", default=str(ROOT / "data_synthetic" / "targets" / "apple_volume_constant_noisy.csv"))
    ap.add_argument("--fit", default="rate,diffusivity")
    ap.add_argument("--json", default=None, help="also write the results here")
    ap.add_argument("--quick", action="store_true", help="a smoke run (what `make bench` runs): the same single fit, seconds long")
    args = ap.parse_args(argv)

    t_start = time.perf_counter()
    import jax

    if args.float64:
        jax.config.update("jax_enable_x64", True)
    import wither_jax as wj

    import fitting

    model, fruit = wj.load_default_apple()
    target = fitting.load_curve(args.target)
    params = wj.make_params(model, fruit, mode="constant", rate=1e-6, diffusivity=5e-10, dt=args.dt,
                            dtype="float64" if args.float64 else "float32")
    t0 = time.perf_counter()
    report = fitting.fit_curve(model, params, target, args.fit)
    wall = time.perf_counter() - t0
    truth = json.loads((ROOT / "data_synthetic" / "targets" / "truth.json").read_text())["targets"].get("apple_volume_constant", {})
    out = {
        "mesh_tets": model.n_tets,
        "n_points": target.n,
        "dt_s": args.dt,
        "steps": report.stats["n_steps_simulated"],
        "dtype": report.stats["dtype"],
        "cpu_count": os.cpu_count(),
        "fit_wall_s_including_compile": wall,
        "process_wall_s": time.perf_counter() - t_start,
        "solver_steps": report.stats["num_steps"],
        "result": report.stats["result"],
        "values": report.values,
        "ci95": report.ci95,
        "truth_on_finer_mesh": {k: truth.get(k) for k in report.names},
        "rms_relative_residual": report.stats["rms_relative_residual"],
        "reduced_chi2": report.stats["reduced_chi2"],
        "warnings": report.warnings,
    }
    print(json.dumps(out, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    return out


if __name__ == "__main__":
    main()
