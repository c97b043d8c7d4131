"""Several processes (hosts) on one sweep, with ``jax.distributed``: who does which chunk.

Every process runs the same command; process ``p`` of ``P`` computes the chunks
whose id is ``p`` modulo ``P`` on its own devices, writes them into the shared
output folder, and waits at a barrier (a tiny all-reduce over every process's
devices, over JAX's CPU collectives -- gloo -- on CPUs); process 0 then writes
the complete table.
"""

from __future__ import annotations

import os

from .._errors import WitherInputError


def cpu_cores() -> int:
    """Cores this process may run on (its affinity mask, else ``os.cpu_count()``)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def set_cpu_devices(n: int | str | None) -> None:
    """Split the host CPU into ``n`` JAX devices (must run before JAX starts its backends).

    One device per core is what makes a sweep fast on a CPU: each device runs
    its shard of runs on its own thread (2.2x on 2 cores, `benchmarks/bench_batch.py`),
    while a single run's step leaves the second core mostly idle.

    Arguments:
        n: number of CPU devices; None or 0 leaves JAX's default (one);
            ``"auto"``: one per core, silently skipped once JAX's backends
            have started (e.g. inside a notebook or a test process).
    """
    import jax

    if not n:
        return
    auto = n == "auto"
    if not auto and n < 0:
        raise WitherInputError(f"set_cpu_devices: n must be 0 or more (0: JAX's default), got {n}")
    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return  # the user chose already
    try:
        jax.config.update("jax_num_cpu_devices", cpu_cores() if auto else int(n))
    except RuntimeError as e:  # backends already started (e.g. inside a notebook)
        if not auto:
            raise WitherInputError(f"cannot set the number of CPU devices now: {e}") from None


def check_processes(coordinator: str | None, num_processes: int | None, process_id: int | None) -> bool:
    """Check a multi-process layout (the arguments of `initialize`) before any work.

    Returns:
        True for a multi-process job, False for a single process.

    Raises:
        WitherInputError: a coordinator or process id without ``num_processes > 1``, a
            negative count, an id out of range, or a coordinator that is not ``host:port``.
    """
    if not num_processes or num_processes == 1:
        if coordinator is not None or process_id not in (None, 0):
            raise WitherInputError("coordinator and process_id need num_processes > 1")
        return False
    if num_processes < 1:
        raise WitherInputError(f"num_processes must be positive, got {num_processes}")
    if process_id is not None and not 0 <= process_id < num_processes:
        raise WitherInputError(f"process_id must be in 0..{num_processes - 1}, got {process_id}")
    if coordinator is not None and (":" not in coordinator or not coordinator.rsplit(":", 1)[1].isdigit()):
        raise WitherInputError(f"coordinator must be host:port, got {coordinator!r}")
    return True


def initialize(coordinator: str | None, num_processes: int | None, process_id: int | None) -> tuple[int, int]:
    """Join a multi-process job (``jax.distributed.initialize``), or stay alone.

    Arguments:
        coordinator: ``host:port`` of process 0 (None: single process, unless
            JAX can detect a cluster (Slurm, Open MPI) and ``num_processes`` is
            given).
        num_processes: number of processes (None or 1: single process).
        process_id: this process's id, 0 ... num_processes - 1.

    Returns:
        ``(process_id, num_processes)``.
    """
    import jax

    if not check_processes(coordinator, num_processes, process_id):
        return 0, 1
    if not jax.distributed.is_initialized():
        jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes, process_id=process_id)
    return jax.process_index(), jax.process_count()


def my_chunks(chunk_ids, process_id: int, num_processes: int) -> list[int]:
    """The chunk ids this process computes (round robin)."""
    return [c for c in chunk_ids if c % num_processes == process_id]


def barrier(name: str) -> None:
    """Wait until every process gets here (no-op for a single process)."""
    import jax

    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)
