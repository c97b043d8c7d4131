"""Tiled soft silhouette: forward and forward+gradient timings (CPU).

    python benchmarks/bench_raster.py [--reps 9]

A 5120-face deformed icosphere at 128x128 (faces binned into a flat, tile-sorted
list of (tile, face) pairs sized by `tile_pairs` + 25 %), and a smaller case where the
brute-force (every face x every pixel) silhouette is affordable, for the
ratio, and the icosphere at 512x512 (the size of the silhouette fits' benchmark), culled. Times are medians after compilation, float32 (the library default).
With the contour aggregation, also forward mode (what the fits' Jacobians use): 16 tangents at
once (``vmap`` of ``jvp``) through the hand-written JVP and through JAX's own JVP of the plain
expression, in the same process.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np
import trimesh

from fitting.silhouettes import camera_from_description, pair_capacity, soft_iou_loss, soft_silhouette, tile_occupancy, tile_pairs  # noqa: E402
from fitting.silhouettes._raster import _soft_silhouette_dense  # noqa: E402


def _mesh(subdivisions: int):
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=0.6)
    rng = np.random.default_rng(0)
    v = m.vertices * (1.0 + 0.05 * np.sin(3 * m.vertices[:, :1]) + 0.01 * rng.normal(size=(len(m.vertices), 1)))
    v[:, 1] *= 1.2
    return jnp.asarray(v, jnp.float32), jnp.asarray(m.faces, jnp.int32)


def _median_ms(fn, *args, reps: int) -> float:
    jax.block_until_ready(fn(*args))  # compile
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        ts.append(time.perf_counter() - t)
    return 1e3 * float(np.median(ts))


def _case(subdivisions, size, reps, sigma, with_dense, cull, aggregate="contour"):
    v, f = _mesh(subdivisions)
    cam = camera_from_description(3.0, 20.0, 30.0, 0.8, size, size)
    occ = tile_occupancy(v, f, cam, sigma=sigma, cull_backfaces=cull)
    pairs = tile_pairs(v, f, cam, sigma=sigma, cull_backfaces=cull)
    cap = pair_capacity(pairs, 1.25)  # a margin for vertices that move during a fit
    target = np.asarray(soft_silhouette(v * 0.9, f, cam, sigma=sigma)) > 0.5
    kw = dict(sigma=sigma, max_pairs=cap, cull_backfaces=cull, aggregate=aggregate)
    fwd = jax.jit(lambda x: soft_silhouette(x, f, cam, **kw))
    vg = jax.jit(jax.value_and_grad(lambda x: soft_iou_loss(soft_silhouette(x, f, cam, **kw), target)))
    row = dict(faces=int(f.shape[0]), size=size, cull=cull, cap=cap, occ=occ, pairs=pairs,
               fwd=_median_ms(fwd, v, reps=reps), grad=_median_ms(vg, v, reps=reps))
    if with_dense:
        dfwd = jax.jit(lambda x: _soft_silhouette_dense(x, f, cam, sigma=sigma, cull_backfaces=cull, aggregate=aggregate))
        dvg = jax.jit(jax.value_and_grad(
            lambda x: soft_iou_loss(_soft_silhouette_dense(x, f, cam, sigma=sigma, cull_backfaces=cull, aggregate=aggregate), target)))
        row["dense_fwd"] = _median_ms(dfwd, v, reps=max(3, reps // 3))
        row["dense_grad"] = _median_ms(dvg, v, reps=max(3, reps // 3))
        err = float(jnp.max(jnp.abs(fwd(v) - dfwd(v))))
        row["max_abs_diff"] = err
    return row


def _forward_mode(subdivisions, size, reps, sigma, cull, n_tangents=16):
    """(rule ms, plain JAX ms, largest difference / largest value) of ``n_tangents`` JVPs of one silhouette."""
    import fitting.silhouettes._raster_pairs as raster  # where `_pair_function` looks the rule up

    v, f = _mesh(subdivisions)
    cam = camera_from_description(3.0, 20.0, 30.0, 0.8, size, size)
    cap = pair_capacity(tile_pairs(v, f, cam, sigma=sigma, cull_backfaces=cull), 1.25)
    t = jnp.asarray(np.random.default_rng(1).normal(size=(n_tangents,) + v.shape), v.dtype)
    sil = lambda x: soft_silhouette(x, f, cam, sigma=sigma, max_pairs=cap, cull_backfaces=cull, autodiff="forward")  # noqa: E731
    out = {}
    rule = raster._contour_pairs_forward
    try:
        for name, fn in (("rule", rule), ("plain", raster._contour_pairs_plain)):
            raster._contour_pairs_forward = fn
            jax.clear_caches()  # the rasteriser's program holds the pair function it was traced with
            jvps = jax.jit(lambda x, t: jax.vmap(lambda d: jax.jvp(sil, (x,), (d,))[1])(t))
            out[name] = (_median_ms(jvps, v, t, reps=reps), np.asarray(jvps(v, t)))
    finally:
        raster._contour_pairs_forward = rule
        jax.clear_caches()
    return out["rule"][0], out["plain"][0], float(np.abs(out["rule"][1] - out["plain"][1]).max() / np.abs(out["plain"][1]).max())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=9)
    ap.add_argument("--sigma", type=float, default=0.5)
    ap.add_argument("--aggregate", default="contour", choices=("contour", "softras"))
    ap.add_argument("--quick", action="store_true", help="a smoke run (what `make bench` runs): 3 repetitions")
    args = ap.parse_args()
    if args.quick:
        args.reps = min(args.reps, 3)
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, jax {jax.__version__}, "
          f"{jax.devices()[0].platform}, load average {os.getloadavg()[0]:.2f}, sigma={args.sigma} px^2, aggregate={args.aggregate}")
    rows = [
        _case(4, 128, args.reps, args.sigma, True, False, args.aggregate),
        _case(4, 128, args.reps, args.sigma, False, True, args.aggregate),
        _case(3, 64, args.reps, args.sigma, True, False, args.aggregate),
        _case(4, 512, args.reps, args.sigma, False, True, args.aggregate),  # the silhouette fits' size
    ]
    print("| faces | image | cull | pair capacity (pairs; busiest tile) | forward ms | fwd+grad ms | brute fwd ms | brute fwd+grad ms "
          "| speed-up fwd / fwd+grad | max abs diff |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        dense = ("%.1f | %.1f | %.0fx / %.0fx | %.1e" % (r["dense_fwd"], r["dense_grad"], r["dense_fwd"] / r["fwd"],
                                                      r["dense_grad"] / r["grad"], r["max_abs_diff"])
                 if "dense_fwd" in r else "- | - | - | -")
        print(f"| {r['faces']} | {r['size']}x{r['size']} | {r['cull']} | {r['cap']} ({r['pairs']}; {r['occ']}) | {r['fwd']:.1f} "
              f"| {r['grad']:.1f} | {dense} |")
    if args.aggregate == "contour":
        print("\n| faces | image | cull | 16 JVPs, hand-written rule ms | 16 JVPs, JAX's own ms | speed-up | max diff / max |")
        print("|---|---|---|---|---|---|---|")
        for sub, size, cull in ((4, 128, False), (4, 128, True), (4, 512, True)):
            a, b, err = _forward_mode(sub, size, args.reps, args.sigma, cull)
            print(f"| {20 * 4 ** sub} | {size}x{size} | {cull} | {a:.1f} | {b:.1f} | {b / a:.1f}x | {err:.1e} |")


if __name__ == "__main__":
    main()
