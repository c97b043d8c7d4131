"""Benchmark: `wither photos` on a synthetic drying experiment, each step timed, accuracy against the truth.

    python benchmarks/bench_photos.py                      # 8 views x 6 days at 1024 x 768, seed 3
    python benchmarks/bench_photos.py --views 6 --days 0,4,8 --seeds 3,4,5
    python benchmarks/bench_photos.py --quick              # 6 views x 3 days
    python benchmarks/bench_photos.py --fruit pear --no-mass --seeds 3,4,5   # the pear, photos alone

The experiment is `data_synthetic.board_photos.drying_experiment` (``--fruit``: the oval apple or
the pear of `EXPERIMENT_FRUITS`, withering under a known Ks, photographed on the ChArUco board
each day, moved and turned between days, weighed to the gram); the pipeline is the command a
person runs, on the files alone. Printed per seed:
the time of calibration and segmentation per photo, of the rest mesh (visual hull and fTetWild)
and of the fit (from fit.json's ``timing_s``), the intrinsics' and camera centres' errors, the
hull's volume against the truth's, each day's pose error, each later day's linear size against
the truth's (relative to day 0; the rest-surface refinement's free per-day scale, and the fitted
physics' (V(t) / V(0))^(1/3) from fitted_curve.csv), and Ks with its interval. Goals
(issue 14): masks and calibration <= 1 s a photo, rest mesh <= 60 s, fit <= 10 min (2 cores).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)  # the truth runs in float64, as `wither photos --float64` fits
ROOT = Path(__file__).resolve().parents[1]

from data_synthetic.board_photos import EXPERIMENT_CLIMATE, EXPERIMENT_FRUITS, drying_experiment  # noqa: E402


def run_one(folder: Path, days, views: int, seed: int, fit_px: str, edge: float, fit_names: str, rest_surface: str = "refined",
            mass: bool = True, fruit: str = "apple", rest_degree: int = 6) -> dict:
    import wither_cli

    t0 = time.perf_counter()
    truth = drying_experiment(folder, days, views=views, seed=seed, fruit=fruit)
    render_s = time.perf_counter() - t0
    out = folder / "fit"
    argv = ["photos", "--photos", str(folder / "photos.csv"), "--board", str(folder / "board" / "board.json"),
            *(["--mass", str(folder / "mass.csv")] if mass else []), "--out", str(out), "--fit", fit_names, "--fruit", truth["fruit"], "--dt", "86400",
            "--float64", "--edge-length", str(edge), "--fit-px", str(fit_px), "--rest-surface", rest_surface, "--rest-degree", str(rest_degree), "--quiet",
            "--temperature", str(EXPERIMENT_CLIMATE["temperature"]), "--rh", str(EXPERIMENT_CLIMATE["rh"])]
    status = wither_cli.main(argv)
    if status != 0:
        raise SystemExit(f"seed {seed}: wither photos exited with {status}")
    fit = json.loads((out / "fit.json").read_text())
    cams = json.loads((out / "cameras.json").read_text())
    t = truth["truths"][0][0]
    intr_err = {k: cams["intrinsics"][k] / getattr(t, k) - 1 for k in ("fx", "fy", "cx", "cy")}
    centres = np.array([p["camera_centre_m"] for p in cams["photos"]])
    true_centres = np.array([c.centre for day in truth["truths"] for c in day])
    poses = []
    for p, (turn, *moved) in zip(fit["stats"]["poses"]["times"], true_poses(truth)):
        poses.append({"day": p["time_days"], "turn_err_deg": p["yaw_deg"] - turn,
                      "move_err_mm": float(np.abs(np.array([p["x_mm"], p["y_mm"], p["z_mm"]]) - moved).max())})
    radius = _radius_photo_px(out / "masks")
    sizes = _size_errors(fit, out / "fitted_curve.csv", truth["linear_size"])
    for e in sizes.values():
        e["refined_err_photo_px"] = None if e["refined_rel_err"] is None else e["refined_rel_err"] * radius
    lo, hi = fit["params"]["ks"]["ci95"]
    # The interval without the outline floor and the rest mesh's share (the residuals' outline error alone, as before issue
    # 29's calibration): Ks is fitted in log space, its interval exp(+-1.96 se) about the value.
    st = fit["stats"]
    se_before = float(np.hypot(st[f"stderr_{'cluster_robust' if st['intervals'] == 'cluster' else 'gauss_newton'}"][0],
                               st.get("stderr_outline_error_residuals", st["stderr_outline_error"])[0]))
    ks = fit["params"]["ks"]["value"]
    lo0, hi0 = ks * np.exp(-1.959964 * se_before), ks * np.exp(1.959964 * se_before)
    mass = fit["stats"]["mass"]
    if "masks_alone_values" not in mass:
        mass = {"masks_alone_values": None}
    return {"seed": seed, "photos": len(cams["photos"]), "masks_alone": mass.get("masks_alone_values"), "render_s": render_s, "timing_s": fit["timing_s"],
            "intrinsics_rel_err": intr_err, "camera_centre_err_mm_max": float(1e3 * np.linalg.norm(centres - true_centres, axis=1).max()),
            "hull_volume_rel_err": fit["rest_mesh"]["hull_volume_m3"] / truth["volume_m3"] - 1, "tets": fit["rest_mesh"]["tets"],
            "rest_volume_rel_err": fit["rest_mesh"]["volume_m3"] / truth["volume_m3"] - 1, "refinement": fit["rest_mesh"]["refinement"],
            "poses": poses, "ks": fit["params"]["ks"]["value"], "ks_ci95": [lo, hi], "ks_rel_err": fit["params"]["ks"]["value"] / truth["ks"] - 1,
            "covered": bool(lo < truth["ks"] < hi), "ks_ci95_residuals_only": [lo0, hi0], "covered_residuals_only": bool(lo0 < truth["ks"] < hi0), "fruit": fruit, "true_ks": truth["ks"], "sizes": sizes, "radius_photo_px": radius, "fit_px": fit["photos"]["fit_px"], "n_rows": fit["photos"].get("n_rows"), "params": {k: v["value"] for k, v in fit["params"].items()}, "converged": fit["converged"], "mean_iou": fit["stats"]["mean_iou"],
            "outline_error": fit["stats"]["outline_error"], "stderr": {k: fit["stats"][f"stderr_{k}"] for k in ("gauss_newton", "cluster_robust", "outline_error")}}


def true_poses(truth) -> tuple:
    """Each later day's true pose against day 0 in a `drying_experiment`: ``(turn_deg, x_mm, y_mm,
    z_mm)``, the turn planted and the skin's centre of mass moved (a `fitting.Registration` start)."""
    placed, turn0 = truth["placed"], truth["placements"][0][0]
    return tuple((float(turn - turn0), *(1e3 * (mesh.center_mass - placed[0].center_mass)).tolist())
                 for (turn, _, _), mesh in zip(truth["placements"][1:], placed[1:]))


def _radius_photo_px(mask_dir: Path) -> float:
    """The photos' masks' median 2 area / outline length, px: a size error e moves the outline by e times it."""
    import cv2
    from PIL import Image

    out = []
    for path in sorted(mask_dir.glob("*_mask.png")):
        m = (np.asarray(Image.open(path).convert("L")) > 127).astype(np.uint8)
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        out.append(2 * m.sum() / sum(cv2.arcLength(c, True) for c in contours))
    return float(np.median(out))


def _size_errors(fit: dict, curve_csv: Path, truth: dict) -> dict:
    """Per later day, the linear size relative to day 0 against the truth's (``truth``: day ->
    size): ``refined`` from the rest-surface refinement's free scale (fit.json), ``fitted`` from the
    fitted physics' volume, (V(t) / V(0))^(1/3) (the fitted curve at the photo days)."""
    curve = np.loadtxt(curve_csv, delimiter=",", skiprows=1, ndmin=2)
    t, vol = curve[:, 0], curve[:, 1]
    scales = (fit["rest_mesh"]["refinement"] or {}).get("scales", {})
    out = {}
    for day, size in truth.items():
        if day == min(truth):
            continue
        fitted = (np.interp(day, t, vol) / np.interp(min(truth), t, vol)) ** (1 / 3)
        refined = scales.get(f"{day:g}")
        out[f"{day:g}"] = {"truth": size, "fitted_rel_err": float(fitted / size - 1),
                           "refined_rel_err": None if refined is None else float(refined / size - 1)}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fruit", default="apple", choices=tuple(EXPERIMENT_FRUITS), help="the experiment's fruit (default apple)")
    ap.add_argument("--views", type=int, default=8)
    ap.add_argument("--days", default="0,2,4,6,8,10")
    ap.add_argument("--seeds", default="3")
    ap.add_argument("--fit-px", default="128", help="as wither photos (default 128; auto: the photos' own resolution)")
    ap.add_argument("--no-mass", action="store_true", help="photos alone: no scale readings")
    ap.add_argument("--edge", type=float, default=0.025, help="rest mesh tet edge length, m")
    ap.add_argument("--fit", default="ks", help="parameters fitted (default ks, as wither photos)")
    ap.add_argument("--rest-surface", default="refined", choices=("refined", "hull"), help="as wither photos (default refined)")
    ap.add_argument("--rest-degree", type=int, default=6, help="as wither photos (default 6)")
    ap.add_argument("--quick", action="store_true", help="6 views x 3 days (0, 4, 8)")
    ap.add_argument("--json", default=None, help="also write the results here")
    ap.add_argument("--keep", default=None, metavar="DIR", help="keep each seed's experiment and outputs in DIR/seed_<n>")
    args = ap.parse_args(argv)
    days = (0, 4, 8) if args.quick else tuple(int(d) for d in args.days.split(","))
    views = 6 if args.quick else args.views
    rows = []
    for seed in (int(s) for s in args.seeds.split(",")):
        if args.keep:
            folder = Path(args.keep) / f"seed_{seed}"
            folder.mkdir(parents=True, exist_ok=False)
            r = run_one(folder, days, views, seed, args.fit_px, args.edge, args.fit, args.rest_surface, not args.no_mass, args.fruit, args.rest_degree)
        else:
            with tempfile.TemporaryDirectory() as tmp:
                r = run_one(Path(tmp), days, views, seed, args.fit_px, args.edge, args.fit, args.rest_surface, not args.no_mass, args.fruit, args.rest_degree)
        rows.append(r)
        ts = r["timing_s"]
        print(f"seed {seed}: {r['photos']} photos at {r['fit_px']} px ({r['n_rows']} rows); calibration {ts['calibration_per_photo']:.2f} s/photo, segmentation "
              f"{ts['segmentation_per_photo']:.2f} s/photo, rest mesh {ts['rest_mesh']:.0f} s ({r['tets']} tets), refined surface "
              f"{ts.get('refine_surface', 0.0):.0f} s, fit {ts['fit']:.0f} s, "
              f"total {ts['total']:.0f} s (+ {r['render_s']:.0f} s rendering)")
        print(f"  intrinsics {', '.join(f'{k} {v:+.2%}' for k, v in r['intrinsics_rel_err'].items())}; camera centres <= "
              f"{r['camera_centre_err_mm_max']:.2f} mm; hull volume {r['hull_volume_rel_err']:+.1%}, fitted rest surface "
              f"{r['rest_volume_rel_err']:+.1%}" + (f" (refinement: {r['refinement']['result']} in {r['refinement']['num_steps']} steps, "
                                                    f"mean IoU {r['refinement']['mean_iou']:.3f})" if r["refinement"] else ""))
        print("  poses: " + "; ".join(f"day {p['day']:g} turn {p['turn_err_deg']:+.2f} deg, move <= {p['move_err_mm']:.2f} mm" for p in r["poses"]))
        print("  linear size vs truth: " + "; ".join(
            f"day {d} fitted {e['fitted_rel_err']:+.3%}" + ("" if e["refined_rel_err"] is None else f", refined {e['refined_rel_err']:+.3%}")
            for d, e in r["sizes"].items()))
        print(f"  Ks {r['ks']:.2f} ({r['ks_rel_err']:+.2%}), 95 % CI {r['ks_ci95'][0]:.2f} .. {r['ks_ci95'][1]:.2f} "
              f"({'covers' if r['covered'] else 'MISSES'} the truth; with the residuals' outline error alone {r['ks_ci95_residuals_only'][0]:.2f} .. "
              f"{r['ks_ci95_residuals_only'][1]:.2f}: {'covers' if r['covered_residuals_only'] else 'MISSES'}); mean IoU {r['mean_iou']:.4f}; fitted {r['params']}; masks alone {r['masks_alone']}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main()
