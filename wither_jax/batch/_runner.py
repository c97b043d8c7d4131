"""Many rollouts at once: one jitted, vmapped rollout per mesh, sharded over local devices.

A batch of runs of one `Model` is split along its run axis over a 1-D device
mesh (axis ``"runs"``) with `jax.shard_map`; on each device the runs of its
shard go through `wither_jax.rollout` one after another (``inner=1``, the
default on CPUs), under ``jax.vmap`` (``inner=None``, the default on
accelerators) or ``jax.lax.map`` over vmapped groups of ``inner`` runs. On a CPU
a vmapped step is slower than the single-run step (its 1-D gathers become
batched gathers, XLA's slow path), so there the speed comes from devices: split
the CPU into one JAX device per core (``jax_num_cpu_devices``, `wither batch
--cpu-devices`) and each core runs its own shard. Runs never talk to each other, so
the program has no collectives, and a run that goes NaN or inverts tets is
only flagged: the others are unaffected.
"""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .._errors import WitherInputError
from .._params import Params, make_params
from .._rollout import rollout
from .._state import init_state
from .._topology import Model

AXIS = "runs"


def local_mesh(devices=None) -> Mesh:
    """A 1-D mesh (axis ``"runs"``) over this process's devices.

    Arguments:
        devices: the devices to use (default: ``jax.local_devices()``; every
            process of a multi-host job computes its own chunks on its own devices).

    Returns:
        The `jax.sharding.Mesh`.
    """
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise WitherInputError("no devices to run on")
    return jax.make_mesh((len(devices),), (AXIS,), devices=devices)


def batch_params(model: Model, sweep, run_ids) -> Params:
    """Params of some runs of a sweep, with a leading run axis on every leaf.

    Arguments:
        model: the `Model` of the runs' fruit (all runs must share it).
        sweep: the `Sweep`.
        run_ids: (B,) run indices (all of one fruit).

    Returns:
        A batched `Params` (leaves of shape (B, ...)).
    """
    run_ids = np.asarray(run_ids)
    names = np.unique(sweep.fruit[run_ids])
    if len(names) != 1:
        raise WitherInputError("a batch must hold runs of one fruit (one mesh)")
    v = {k: sweep.values[k][run_ids] for k in sweep.values}
    # One validated template (the fixed settings); the swept leaves are set below.
    template = make_params(
        model, sweep.fruits[str(names[0])], mode=sweep.mode, contraction=sweep.contraction,
        ks=float(v["ks"][0]), rate=float(v["rate"][0]), diffusivity=float(v["diffusivity"][0]),
        shrinkage=float(v["shrinkage"][0]), temperature=float(v["temperature"][0]), rh=float(v["rh"][0]),
        vpl=sweep.vpl, phi_min=sweep.phi_min, dt=sweep.dt, dtype=sweep.dtype,
    )
    dtype = template.dt.dtype
    b = len(run_ids)
    swept = {k: jnp.asarray(v[k], dtype) for k in ("ks", "rate", "diffusivity", "shrinkage", "temperature", "rh")}
    rest = {k: jnp.broadcast_to(getattr(template, k), (b,)) for k in ("vpl", "water_content", "density", "phi_min", "dt")}
    lm = jnp.asarray(v["loss_multiplier"], dtype)[:, None] * template.loss_multiplier[None, :]
    return Params(loss_multiplier=lm, mode=template.mode, contraction=template.contraction,
                  volume_iterations=template.volume_iterations, **swept, **rest)


def _one_run(model, n_steps, save_every, params, seed):
    state = init_state(model, params, seed=seed)
    final, curve = rollout(model, params, state, n_steps, save_every)
    o = curve.observables
    finite = jnp.all(jnp.isfinite(final.positions)) & jnp.all(jnp.isfinite(final.phi))
    for leaf in (o.volume_m3, o.water_fraction, o.mass_kg):
        finite = finite & jnp.all(jnp.isfinite(leaf))
    out = {k: getattr(o, k) for k in ("time_s", "volume_m3", "water_fraction", "water_mass_kg", "mass_kg", "skin_water", "skin_area_m2", "inverted_tets")}
    out["nonfinite"] = ~finite
    return out


@functools.lru_cache(maxsize=16)
def _compiled(model: Model, n_steps: int, save_every: int, mesh: Mesh, inner: int | None):
    one = functools.partial(_one_run, model, n_steps, save_every)

    def per_device(params, seeds):
        if inner is None:
            return jax.vmap(one)(params, seeds)
        if inner == 1:  # a plain scan over runs: no size-1 vmap, so the step's gathers stay 1-D
            return jax.lax.map(lambda a: one(*a), (params, seeds))
        return jax.lax.map(lambda a: one(*a), (params, seeds), batch_size=inner)

    spec = PartitionSpec(AXIS)
    # Runs are independent: no collectives, so no varying-axes checks needed
    # (the CG solve's custom_linear_solve does not carry them).
    sharded = jax.shard_map(per_device, mesh=mesh, in_specs=(spec, spec), out_specs=spec, check_vma=False)
    return eqx.filter_jit(sharded)


def default_inner(mesh: Mesh) -> int | None:
    """The fastest per-device layout measured (`benchmarks/bench_batch.py`).

    Returns:
        1 (runs one after another) on CPU devices, where vmap made a 5k-tet
        batch 2x slower than single runs; None (vmap the shard) elsewhere.
    """
    return 1 if mesh.devices.flat[0].platform == "cpu" else None


def saved_steps(n_steps: int, save_every: int) -> np.ndarray:
    """Step numbers of the rows `wither_jax.rollout` saves."""
    n_full, tail = divmod(n_steps, save_every)
    steps = np.arange(n_full + 1) * save_every
    return np.append(steps, n_steps) if tail else steps


def run_batch(
    model: Model,
    params: Params,
    seeds,
    n_steps: int,
    save_every: int,
    *,
    mesh: Mesh | None = None,
    inner: int | str | None = "auto",
) -> dict[str, np.ndarray]:
    """Roll out a batch of runs of one model, sharded over a device mesh.

    Arguments:
        model: the static `Model`.
        params: batched `Params` (leading axis B), e.g. from `batch_params`.
        seeds: (B,) integer seeds of each run's random-mode key.
        n_steps: steps per run.
        save_every: steps between saved rows.
        mesh: device mesh (default `local_mesh()`); B is padded to a multiple
            of its size by repeating the last run (the padding is dropped).
        inner: runs per group on a device (``lax.map`` batch size): 1 runs
            them one after another, None vmaps all the device's runs at once,
            ``"auto"`` (default) is `default_inner` of the mesh's platform.

    Returns:
        ``step`` (S,), the observables as (B, S) arrays (``time_s``,
        ``volume_m3``, ``water_fraction``, ``water_mass_kg``, ``mass_kg``,
        ``skin_water``, ``skin_area_m2``, ``inverted_tets``) and
        ``nonfinite`` (B,): the run produced NaN or infinity.
    """
    mesh = local_mesh() if mesh is None else mesh
    seeds = np.asarray(seeds, np.int64)
    b = len(seeds)
    n_dev = mesh.devices.size
    pad = -b % n_dev
    if pad:
        params = jax.tree.map(lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)]), params)
        seeds = np.concatenate([seeds, np.repeat(seeds[-1:], pad)])
    per_dev = (b + pad) // n_dev
    if inner == "auto":
        inner = default_inner(mesh)
    if inner is not None and (inner < 1 or per_dev % inner):
        inner = math.gcd(per_dev, max(1, inner))
    sharding = NamedSharding(mesh, PartitionSpec(AXIS))
    params, seeds_dev = jax.device_put((params, jnp.asarray(seeds, jnp.int32)), sharding)
    out = _compiled(model, n_steps, save_every, mesh, inner)(params, seeds_dev)
    out = {k: np.asarray(v)[:b] for k, v in out.items()}
    out["step"] = saved_steps(n_steps, save_every)
    return out


def bytes_per_run(model: Model, n_steps: int, save_every: int, dtype: str) -> int:
    """Rough peak memory of one run inside a vmapped batch, bytes.

    Calibrated on ``Compiled.memory_analysis()`` of the embedded apple: about
    100 floats per tet (corners, polar iterates, targets) and the saved rows.
    """
    item = 8 if dtype == "float64" else 4
    rows = n_steps // save_every + 2
    return int(item * (100 * model.n_tets + 40 * model.n_nodes + 12 * model.n_faces + 10 * rows))
