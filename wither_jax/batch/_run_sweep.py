"""A whole sweep: plan chunks, skip finished ones, run the rest, stream the results."""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import numpy as np

from .._errors import WitherInputError
from . import _distributed, _results
from ._runner import batch_params, bytes_per_run, local_mesh, run_batch

#: Runs vmapped together on each device when no chunk size is given.
RUNS_PER_DEVICE = 16


@dataclasses.dataclass
class SweepReport:
    """What `run_sweep` did.

    Attributes:
        out: the output folder.
        n_runs: runs in the sweep.
        n_chunks: chunks in the sweep.
        chunk: runs per chunk.
        computed: chunk ids this process computed now.
        skipped: chunk ids found finished and not recomputed.
        flagged: run ids flagged ``inverted`` or ``nonfinite`` among those computed now.
        seconds: wall time of the computing part.
        runs_computed: runs computed now.
    """

    out: Path
    n_runs: int
    n_chunks: int
    chunk: int
    computed: list
    skipped: list
    flagged: list
    seconds: float
    runs_computed: int = 0


def plan_chunks(sweep, chunk: int) -> list[np.ndarray]:
    """Split the runs into chunks of at most ``chunk`` runs, never mixing fruits (meshes).

    Returns:
        A list; chunk ``i`` is the (B,) array of its run ids.
    """
    chunks = []
    for name in dict.fromkeys(sweep.fruit.tolist()):
        ids = np.flatnonzero(sweep.fruit == name)
        chunks += [ids[i : i + chunk] for i in range(0, len(ids), chunk)]
    return chunks


def _memory_budget(memory_gb: float | None) -> float:
    if memory_gb is not None:
        return memory_gb * 1e9
    import jax

    limits = [(d.memory_stats() or {}).get("bytes_limit") for d in jax.local_devices()] if jax.default_backend() != "cpu" else []
    if limits and all(limits):
        return 0.8 * sum(limits)
    return 0.5 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def choose_chunk(sweep, model, chunk: int | None, n_devices: int, memory_gb: float | None = None) -> int:
    """Runs per chunk: given (0 = all runs of a fruit at once), or automatic; checked against memory.

    Raises `WitherInputError` when the chunk would not fit in the memory budget
    (``memory_gb``, the sweep's ``memory_gb``, or half the host memory / 80 % of
    the accelerators' memory).
    """
    chunk = sweep.chunk if chunk is None else chunk
    largest = max(int(np.sum(sweep.fruit == n)) for n in sweep.fruits)
    per_run = bytes_per_run(model, sweep.n_steps, sweep.save_every, sweep.dtype)
    budget = _memory_budget(memory_gb if memory_gb is not None else sweep.memory_gb)
    fits = max(1, int(budget // per_run))
    if chunk is None:
        chunk = min(largest, RUNS_PER_DEVICE * n_devices, fits)
        return max(n_devices, chunk - chunk % n_devices) if chunk >= n_devices else chunk
    if chunk < 0:
        raise WitherInputError(f"chunk must not be negative (0 = no chunking), got {chunk}")
    want = largest if chunk == 0 else min(chunk, largest)
    if want * per_run > budget:
        what = "without chunking" if chunk == 0 else f"in chunks of {chunk}"
        raise WitherInputError(
            f"{want} runs at once {what} need ~{want * per_run / 1e9:.2g} GB, over the {budget / 1e9:.2g} GB memory budget; "
            f"use chunk={fits} or less"
        )
    return want


def _models(sweep):
    """The `Model` of each fruit: the sweep's mesh, or the fruit's own packaged one (`wither_jax.fruit_model`:
    the embedded apple's, sized to the fruit, for a fruit without one)."""
    from .._loading import fruit_model, load_model

    return {name: load_model(sweep.mesh, scale=sweep.scale) if sweep.mesh is not None
            else fruit_model(fruit, scale=sweep.scale, any_size=True) for name, fruit in sweep.fruits.items()}


def run_sweep(
    sweep,
    out,
    *,
    chunk: int | None = None,
    resume: bool = False,
    memory_gb: float | None = None,
    inner: int | str | None = "auto",
    devices=None,
    progress: bool = True,
    source_text: str | None = None,
    on_chunk=None,
) -> SweepReport:
    """Run a sweep into a folder, chunk by chunk; resumable.

    Call `wither_jax.batch.initialize` first to share the chunks between
    processes (hosts): each then computes its share, and process 0 writes the
    final table once all are done.

    Arguments:
        sweep: the `Sweep` (`load_sweep`).
        out: output folder (see `wither_jax.batch` for its layout).
        chunk: runs per chunk (None: automatic; 0: all runs of a fruit at once).
        resume: continue a folder of the same sweep; finished chunks are skipped.
        memory_gb: memory budget for one chunk (default: see `choose_chunk`).
        inner: runs per ``lax.map`` group on a device (None: vmap the whole
            shard; ``"auto"``: `default_inner`, i.e. 1 on CPUs).
        devices: local devices to shard over (default: all local devices).
        progress: show a progress bar (runs/s, ETA).
        source_text: the sweep file's text, kept as ``sweep.toml`` in ``out``.
        on_chunk: optional ``f(chunk_id)`` called after each chunk is written
            (a hook for tests and monitoring).

    Returns:
        A `SweepReport`.
    """
    import jax
    from tqdm.auto import tqdm

    pid, nproc = jax.process_index(), jax.process_count()
    models = _models(sweep)
    mesh = local_mesh(devices)
    n_dev = mesh.devices.size
    biggest = max(models.values(), key=lambda m: m.n_tets)
    if resume and chunk is None and (Path(out) / "manifest.json").exists():
        import json

        chunk = json.loads((Path(out) / "manifest.json").read_text()).get("chunk", chunk)
    chunk = choose_chunk(sweep, biggest, chunk, n_dev, memory_gb)
    chunks = plan_chunks(sweep, chunk)
    if pid == 0:
        out = _results.prepare_output(out, sweep, chunk, len(chunks), resume, source_text)
    _distributed.barrier("wither-batch-prepared")
    if pid != 0:
        out = _results.prepare_output(out, sweep, chunk, len(chunks), True, source_text)
    done = _results.finished_chunks(out)
    mine = _distributed.my_chunks(range(len(chunks)), pid, nproc)
    todo = [c for c in mine if c not in done]
    table = _results.Table(out)
    if pid == 0:
        table.rebuild()
    report = SweepReport(out=Path(out), n_runs=sweep.n_runs, n_chunks=len(chunks), chunk=chunk, computed=[],
                         skipped=sorted(c for c in mine if c in done), flagged=[], seconds=0.0)
    t0 = time.perf_counter()
    n_todo = sum(len(chunks[c]) for c in todo)
    with tqdm(total=n_todo, unit="runs", desc=f"sweep {sweep.digest[:8]}" + (f" [{pid}/{nproc}]" if nproc > 1 else ""),
              disable=not progress, smoothing=0.3) as bar:
        for c in todo:
            ids = chunks[c]
            fruit = str(sweep.fruit[ids[0]])
            model = models[fruit]
            # Pad to the full chunk so every chunk of a mesh reuses one compilation.
            padded = np.concatenate([ids, np.repeat(ids[-1:], chunk - len(ids))]) if len(ids) < chunk else ids
            params = batch_params(model, sweep, padded)
            result = run_batch(model, params, sweep.run_seed(padded), sweep.n_steps, sweep.save_every, mesh=mesh, inner=inner)
            result = {k: (v if k == "step" else v[: len(ids)]) for k, v in result.items()}
            path = _results.write_chunk(out, c, sweep, ids, result, process=pid)
            rows = _results.chunk_rows(path)
            if pid == 0:
                table.append(rows)
            report.computed.append(c)
            report.runs_computed += len(ids)
            report.flagged += [r["run_id"] for r in rows if r["flag"] != "ok"]
            bar.update(len(ids))
            bar.set_postfix(flagged=len(report.flagged), refresh=False)
            if on_chunk is not None:
                on_chunk(c)
    report.seconds = time.perf_counter() - t0
    _distributed.barrier("wither-batch-done")
    if pid == 0:
        table.rebuild()
    return report

