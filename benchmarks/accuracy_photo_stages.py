"""Which stage of `wither photos` biases Ks from the photos alone: each stage swapped for the truth's.

    python benchmarks/accuracy_photo_stages.py --fruit pear --seed 3                     # as it runs
    python benchmarks/accuracy_photo_stages.py --fruit pear --seed 3 --rest truth       # the truth's skin as rest mesh
    python benchmarks/accuracy_photo_stages.py --fruit pear --seed 3 --masks rendered --cameras true
    python benchmarks/accuracy_photo_stages.py --fruit pear --seed 3 --masks rendered --cameras true --shape-change-ks 46

The shoot is `bench_photos.py`'s (`data_synthetic.board_photos.drying_experiment`, 6 views x
days 0, 4, 8, no scale readings, 128 px fit views, 25 mm tets, float64, ``--rest-degree``). The
command is the one a person runs (`wither_cli.main`), with these stages replaced by the truth's
where asked (the functions of `fitting` that `wither photos` calls, swapped for the run):

* ``--cameras true``: `fitting.calibrate`'s intrinsics and photo poses replaced by the true cameras;
* ``--masks rendered``: each fit view's segmented mask replaced by the truth's skin that day,
  drawn hard (`fitting.silhouettes.hard_silhouette`) through that view's camera;
* ``--rest truth``: the rest surface is the truth's own day-0 skin (the refinement still runs,
  for its registration);
* ``--turns truth``: the refinement (or, with ``--rest truth``, the fit) starts every later day at
  its true turn and move;
* ``--shape-change-ks K``: the refinement is given the shape change (`refine_surface(shape_change=...)`)
  of the truth's model rolled out at Ks ``K`` (what a first fit's Ks would give).

Printed: Ks and its interval against the truth, the turns' and moves' errors, and each later
day's linear size against the truth's, from the refinement's free size and from the fitted
physics (as `bench_photos.py`); with ``--masks rendered``, each day's mean segmented-mask area
against the rendered one.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import bench_photos  # noqa: E402  (run as a script: its folder, benchmarks/, is on the path)

import fitting  # noqa: E402
from data_synthetic import board_photos  # noqa: E402

DAY = 86400.0


def _rolled_skins(fruit: str, ks: float, days) -> dict:
    """The experiment's model rolled out at ``ks``: per later day, its skins at day 0 and that day."""
    _, skins, _ = board_photos.experiment_skins(fruit, days, ks=ks)
    return {d * DAY: (skins[0], skin) for d, skin in zip(days[1:], skins[1:])}


def run(args) -> dict:
    days = [int(d) for d in args.days.split(",")]
    captured, notes = {}, []
    real = dict(experiment=bench_photos.drying_experiment, calibrate=fitting.calibrate, refine=fitting.refine_surface,
                observations=fitting.photos.photo_observations)

    def experiment(*a, **k):
        captured["truth"] = real["experiment"](*a, **k)
        return captured["truth"]

    def calibrate(paths, spec, *a, **k):
        cal = real["calibrate"](paths, spec, *a, **k)
        if args.cameras == "calibrated":
            return cal
        true = [c for day in captured["truth"]["truths"] for c in day]
        t = true[0]
        intr = dataclasses.replace(cal.intrinsics, fx=t.fx, fy=t.fy, cx=t.cx, cy=t.cy, k1=t.k1, k2=t.k2, k3=0.0, p1=0.0, p2=0.0)
        photos = tuple(dataclasses.replace(p, rotation=np.asarray(c.rotation), translation=-np.asarray(c.rotation) @ np.asarray(c.centre))
                       for p, c in zip(cal.photos, true))
        return dataclasses.replace(cal, intrinsics=intr, photos=photos)

    def observations(table, intrinsics, poses, masks, **k):
        cams, obs = real["observations"](table, intrinsics, poses, masks, **k)
        if args.masks == "segmented":
            return cams, obs
        import jax.numpy as jnp

        placed, times = captured["truth"]["placed"], sorted({o.time_s for o in obs})
        out, ratio = [], {}
        for o in obs:
            skin = placed[times.index(o.time_s)]
            drawn = np.asarray(fitting.silhouettes.hard_silhouette(jnp.asarray(skin.vertices), jnp.asarray(skin.faces), cams[o.camera]))
            ratio.setdefault(o.time_s / DAY, []).append(np.asarray(o.mask).sum() / drawn.sum() - 1)
            out.append(dataclasses.replace(o, mask=drawn))
        for d, r in sorted(ratio.items()):
            notes.append(f"day {d:g}: segmented mask area {np.mean(r):+.3%} on the rendered (photos {min(r):+.3%} ... {max(r):+.3%})")
        return cams, out

    def refine(surface, cameras, obs, **k):
        if args.turns == "truth":
            k["registration"] = fitting.Registration(tuple(d * DAY for d in days[1:]), bench_photos.true_poses(captured["truth"]),
                                                     pivot=tuple(float(v) for v in surface.centroid))
        if args.shape_change_ks is not None:
            k["shape_change"] = _rolled_skins(args.fruit, args.shape_change_ks, days)
        refined = real["refine"](surface, cameras, obs, **k)
        if args.rest == "truth":
            skin = captured["truth"]["placed"][0]
            refined = dataclasses.replace(refined, mesh=skin, volume_m3=float(skin.volume))
            if args.turns == "truth":
                refined = dataclasses.replace(refined, registration=dataclasses.replace(
                    refined.registration, start=bench_photos.true_poses(captured["truth"]), pivot=tuple(float(v) for v in skin.center_mass)))
        return refined

    bench_photos.drying_experiment, fitting.calibrate, fitting.refine_surface = experiment, calibrate, refine
    fitting.photos.photo_observations = observations
    try:
        with tempfile.TemporaryDirectory() as tmp:
            res = bench_photos.run_one(Path(tmp), days, args.views, args.seed, "128", 0.025, "ks", mass=False, fruit=args.fruit,
                                       rest_degree=args.rest_degree)
    finally:
        bench_photos.drying_experiment, fitting.calibrate, fitting.refine_surface = real["experiment"], real["calibrate"], real["refine"]
        fitting.photos.photo_observations = real["observations"]
    res["notes"] = notes
    return res


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fruit", default="pear", choices=tuple(board_photos.EXPERIMENT_FRUITS))
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--views", type=int, default=6)
    ap.add_argument("--days", default="0,4,8")
    ap.add_argument("--rest-degree", type=int, default=10)
    ap.add_argument("--rest", choices=("refined", "truth"), default="refined")
    ap.add_argument("--masks", choices=("segmented", "rendered"), default="segmented")
    ap.add_argument("--cameras", choices=("calibrated", "true"), default="calibrated")
    ap.add_argument("--turns", choices=("refined", "truth"), default="refined")
    ap.add_argument("--shape-change-ks", type=float, default=None, metavar="K")
    ap.add_argument("--json", default=None, help="also write the results here")
    args = ap.parse_args()
    res = run(args)
    for line in res["notes"]:
        print(line)
    lo, hi = res["ks_ci95"]
    print(f"{args.fruit} seed {args.seed}, rest {args.rest}, masks {args.masks}, cameras {args.cameras}, turns {args.turns}, "
          f"shape change {args.shape_change_ks or 'none (similarities)'}: Ks {res['ks']:.2f} ({res['ks_rel_err']:+.1%}), "
          f"95 % CI {lo:.2f} ... {hi:.2f} ({'covers' if res['covered'] else 'misses'}); rest volume {res['rest_volume_rel_err']:+.1%}")
    for p in res["poses"]:
        print(f"  day {p['day']:g}: turn {p['turn_err_deg']:+.1f} deg off, moved {p['move_err_mm']:.2f} mm off")
    for d, e in res["sizes"].items():
        refined = "-" if e["refined_rel_err"] is None else f"{e['refined_rel_err']:+.3%}"
        print(f"  day {d}: linear size off {e['fitted_rel_err']:+.3%} (fitted physics), {refined} (refinement)")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1, default=float))


if __name__ == "__main__":
    main()
