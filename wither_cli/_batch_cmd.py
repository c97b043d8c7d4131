"""``wither batch``: a parameter sweep, chunked, sharded over devices and hosts, resumable."""

from __future__ import annotations

import json
from pathlib import Path

from wither_jax import WitherInputError
from ._output import said_as_flags


def register(sub) -> None:
    p = sub.add_parser("batch", help="run a sweep of many fruits (grid / random / Latin hypercube) into a table")
    p.add_argument("sweep", metavar="SWEEP.toml", help="sweep file (see wither_jax.batch)")
    p.add_argument("--out", required=True, help="output folder: runs.csv, chunks/*.npz, manifest.json")
    p.add_argument("--chunk", type=int, default=None, help="runs per chunk (default: automatic; 0: no chunking)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted sweep in --out (finished chunks are kept)")
    p.add_argument("--memory-gb", type=float, default=None, help="memory budget of one chunk (default: half the RAM)")
    p.add_argument("--inner", type=int, default=None,
                   help="runs per lax.map group on a device; 0 vmaps the whole shard (default: 1 on CPUs, 0 on accelerators)")
    p.add_argument("--cpu-devices", type=int, default=None,
                   help="split the CPU into N JAX devices whose shards run in parallel (default: one per core)")
    p.add_argument("--coordinator", default=None, metavar="HOST:PORT", help="multi-host: address of process 0")
    p.add_argument("--num-processes", type=int, default=None, help="multi-host: number of processes")
    p.add_argument("--process-id", type=int, default=None, help="multi-host: this process's id (0 = writes the table)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors (no progress bar, no summary)")
    p.set_defaults(run=run)


def check_layout_flags(args) -> None:
    """The flags of chunks, devices and processes (said as flags; the library checks the same as arguments)."""
    if args.chunk is not None and args.chunk < 0:
        raise WitherInputError(f"--chunk must not be negative (0 = no chunking), got {args.chunk}")
    if args.memory_gb is not None and not args.memory_gb > 0:
        raise WitherInputError(f"--memory-gb must be positive, got {args.memory_gb}")
    if args.inner is not None and args.inner < 0:
        raise WitherInputError(f"--inner must be 0 or more, got {args.inner}")
    if args.cpu_devices is not None and args.cpu_devices < 0:
        raise WitherInputError(f"--cpu-devices must be 0 or more (0: JAX's default), got {args.cpu_devices}")
    from wither_jax.batch import check_processes

    try:
        check_processes(args.coordinator, args.num_processes, args.process_id)
    except WitherInputError as e:
        raise said_with_flags(e) from None


def check_out_flags(args) -> None:
    """``--out`` against ``--resume`` and ``--chunk``, before any compute (process 0; the others join its folder)."""
    out = Path(args.out)
    if not out.is_dir() or not any(out.iterdir()):
        return
    manifest = out / "manifest.json"
    if not manifest.is_file():
        raise WitherInputError(f"output folder {out} exists and is not a sweep folder; choose another --out")
    if not args.resume:
        raise WitherInputError(f"output folder {out} holds a sweep; pass --resume to continue it")
    try:
        chunk = json.loads(manifest.read_text()).get("chunk")
    except (OSError, ValueError, AttributeError):
        return  # the library says what is wrong with the manifest
    if args.chunk is not None and chunk is not None and args.chunk != chunk:
        raise WitherInputError(f"{out} was written in chunks of {chunk} runs; resume with --chunk {chunk}")


def said_with_flags(e: WitherInputError) -> WitherInputError:
    """A library message with its arguments said as flags (``use chunk=4 or less``: ``use --chunk 4 or
    less``; ``num_processes must be positive``: ``--num-processes must be positive``)."""
    return said_as_flags(e, {"chunk": "--chunk", "memory_gb": "--memory-gb", "resume": "--resume", "coordinator": "--coordinator",
                             "num_processes": "--num-processes", "process_id": "--process-id"},
                         bare=("coordinator", "num_processes", "process_id"))


def run(args) -> int:
    from wither_jax import batch

    sweep = batch.load_sweep(args.sweep)  # every check of the file, before JAX starts
    check_layout_flags(args)
    inner = "auto" if args.inner is None else (args.inner or None)
    if sweep.dtype == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)
    batch.set_cpu_devices("auto" if args.cpu_devices is None else args.cpu_devices)
    pid, nproc = batch.initialize(args.coordinator, args.num_processes, args.process_id)
    if pid == 0:
        check_out_flags(args)
    try:
        report = batch.run_sweep(
            sweep, args.out, chunk=args.chunk, resume=args.resume, memory_gb=args.memory_gb, inner=inner,
            progress=not args.quiet, source_text=Path(args.sweep).read_text(),
        )
    except WitherInputError as e:
        raise said_with_flags(e) from None
    if args.quiet:
        return 0
    rate = f", {report.runs_computed / report.seconds:.1f} runs/s" if report.runs_computed and report.seconds else ""
    print(
        f"process {pid}/{nproc}: computed {len(report.computed)} chunk(s) ({report.runs_computed} runs), "
        f"skipped {len(report.skipped)} finished, {len(report.flagged)} run(s) flagged, {report.seconds:.1f} s{rate}"
    )
    if pid == 0:
        print(f"wrote {report.out}/runs.csv ({report.n_runs} runs in {report.n_chunks} chunks of {report.chunk})")
    return 0
