"""Batch sweeps: thousands of withering runs, jitted and sharded over devices and hosts.

Three lines from a sweep file to a table::

    from wither_jax import batch
    sweep = batch.load_sweep("sweep.toml")           # validated before any compute
    batch.run_sweep(sweep, "out/")                    # out/runs.csv + out/chunks/*.npz; resumable
    table = batch.read_table("out/")                  # NumPy columns, one row per run

Runs are grouped by mesh (fruit), cut into chunks (bounded memory), and every
chunk is one jitted ``shard_map`` over the local devices of
`wither_jax.rollout` (scanned run by run on CPUs, vmapped on accelerators; on a
CPU, one JAX device per core -- ``jax_num_cpu_devices`` -- is what makes it fast).
With `initialize` (``jax.distributed``) several
processes share the chunks. The command line is ``wither batch``.
"""

from ._distributed import barrier as barrier, check_processes as check_processes, initialize as initialize, set_cpu_devices as set_cpu_devices
from ._results import (
    COLUMNS as COLUMNS,
    OBSERVABLES as OBSERVABLES,
    finished_chunks as finished_chunks,
    load_curves as load_curves,
    read_table as read_table,
)
from ._run_sweep import SweepReport as SweepReport, choose_chunk as choose_chunk, plan_chunks as plan_chunks, run_sweep as run_sweep
from ._runner import batch_params as batch_params, default_inner as default_inner, local_mesh as local_mesh, run_batch as run_batch, saved_steps as saved_steps
from ._sweep import METHODS as METHODS, SWEPT_PARAMETERS as SWEPT_PARAMETERS, Sweep as Sweep, load_sweep as load_sweep, parse_sweep as parse_sweep
