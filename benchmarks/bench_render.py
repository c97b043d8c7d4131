"""Rendering benchmarks: a 512² shaded skin frame and texture baking at 1024².

    python benchmarks/bench_render.py [--reps 9]

Targets (issue 4, 2 CPU cores, Mesa llvmpipe): shaded 512² frame <= 100 ms,
baking 1024² textures <= 50 ms. Prints a table (median of the repetitions,
after two warm-up runs) and the machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402


def median_ms(fn, reps: int) -> tuple[float, float]:
    for _ in range(2):
        fn()
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ts), 1e3 * min(ts)


def machine(renderer_string: str) -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"{cpu}; {os.cpu_count()} logical CPUs; load avg {load:.1f}; Python {platform.python_version()}; "
            f"PYOPENGL_PLATFORM={os.environ.get('PYOPENGL_PLATFORM')}; GL: {renderer_string}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=9)
    ap.add_argument("--quick", action="store_true", help="a smoke run (what `make bench` runs): the fewest repetitions, 7")
    args = ap.parse_args(argv)
    reps = 7 if args.quick else max(7, args.reps)

    from wither_jax import load_default_apple
    from wither_jax.skin import Renderer, Skin, frame_camera, load_surface_obj, skin_mesh
    from wither_jax.skin._run import embedded_apple_surface
    from wither_jax.skin._textures import default_textures

    model, _ = load_default_apple()
    surface = load_surface_obj(embedded_apple_surface())
    tex = default_textures()
    # A withered-looking state: shrunk by 4 %, skin water down by 10 %.
    centre = model.rest_nodes.mean(0)
    x = centre + 0.96 * (model.rest_nodes - centre)
    ref = np.ones(model.n_tets)
    phi = 0.9 * ref

    rows = []
    skin512 = Skin.build(model.rest_nodes, model.tets, surface, tex, texture_size=512)
    frame = skin512.frame(x, phi, ref)
    with Renderer(512) as r:
        cam = frame_camera(skin512.rest_vertices)
        rows.append(("shaded frame 512² (upload 512² textures, draw, read back)", *median_ms(lambda: r.render([skin_mesh(frame)], cam), reps), 100.0))
        rows.append(("bake 512² + shaded frame 512² (all per-frame work)", *median_ms(lambda: r.render([skin_mesh(skin512.frame(x, phi, ref))], cam), reps), None))
        try:
            from OpenGL.GL import GL_RENDERER, glGetString

            gl = glGetString(GL_RENDERER)
            gl = gl.decode() if isinstance(gl, bytes) else str(gl)
        except Exception:  # the context may not be current outside render()
            gl = "unknown"
    skin1k = Skin.build(model.rest_nodes, model.tets, surface, tex, texture_size=1024)
    n = len(surface.vertices)
    d, c = np.full(n, 0.5), np.full(n, 0.02)
    rows.append(("bake 1024² textures (colour, normal, roughness)", *median_ms(lambda: skin1k.bake(d, c), reps), 50.0))
    rows.append(("skin frame 1024² (deform, crump, water, bake)", *median_ms(lambda: skin1k.frame(x, phi, ref), reps), None))

    print(f"{'benchmark':58s} {'median ms':>10s} {'min ms':>8s} {'target':>8s}")
    for name, med, best, target in rows:
        ok = "" if target is None else ("  ok" if med <= target else "  OVER")
        print(f"{name:58s} {med:10.1f} {best:8.1f} {('<= %g' % target) if target else '':>8s}{ok}")
    print(f"median of {reps} reps after 2 warm-ups; machine: {machine(gl)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
