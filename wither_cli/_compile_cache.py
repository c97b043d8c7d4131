"""The command line's persistent cache of compiled XLA programs.

A ``wither`` command compiles its programs (the rollout, the shell's energy and
Hessians, the small set-up operations) on its first run, ~10 s of a 5k-triangle
shell run on 2 cores; later runs with the same shapes load them from disk instead
(JAX's persistent compilation cache). The cache lives in ``$WITHER_JAX_CACHE``, else
``$XDG_CACHE_HOME/wither-jax/xla``, else ``~/.cache/wither-jax/xla``; it keeps the
most recently used programs within `MAX_BYTES`. ``WITHER_JAX_CACHE=off`` turns it off.
A cache already configured (``JAX_COMPILATION_CACHE_DIR``, or ``jax.config`` set by the
caller, as the test suite does) is left as it is. JAX keys each program by its
computation, shapes, flags and JAX/XLA versions, so a stale entry is never loaded.
"""

from __future__ import annotations

import os
from pathlib import Path

#: The cache's size limit, bytes: beyond it, the least recently used programs are deleted.
MAX_BYTES = 512 * 2**20


def cache_folder() -> Path | None:
    """Where the command line keeps compiled programs, or None when ``WITHER_JAX_CACHE=off``."""
    chosen = os.environ.get("WITHER_JAX_CACHE", "").strip()
    if chosen.lower() in ("off", "0", "no", "false"):
        return None
    if chosen:
        return Path(chosen).expanduser()
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "wither-jax" / "xla"


def enable_compile_cache() -> Path | None:
    """Point JAX's persistent compilation cache at `cache_folder` unless one is configured already.

    Returns the folder in use (None: none). A folder that cannot be created leaves the
    cache off: compiling again is slower, never wrong.
    """
    import jax

    configured = os.environ.get("JAX_COMPILATION_CACHE_DIR") or jax.config.jax_compilation_cache_dir
    if configured:
        return Path(configured)
    folder = cache_folder()
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    if not os.access(folder, os.W_OK):
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    # Every program, however quickly it compiled: a run's ~150 small set-up programs cost ~4 s together.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_compilation_cache_max_size", MAX_BYTES)
    return folder
