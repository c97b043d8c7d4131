"""Fit simulation parameters to a mass or volume curve.

    python -m fitting.volume_curve --target curve.csv [simulate flags] --fit ks,diffusivity --out DIR

The same fit as ``wither fit --target``: the simulate flags (``--mesh``,
``--mode``, ``--dt``, ``--temperature``, ...) fix what is not fitted and start
what is; ``DIR`` gets ``fit.json``, ``fitted_curve.csv``, ``residuals.csv``,
``fit_overlay.png`` and ``fit_residuals.png``. Exit status 0 (converged),
2 (bad input, one-line message), 3 (not converged; results still written).
"""

from __future__ import annotations

import argparse
import os
import sys


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    from wither_jax import WitherInputError
    from wither_jax.cli._fit_cmd import add_fit_arguments, run

    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    parser = argparse.ArgumentParser(prog="python -m fitting.volume_curve", description=__doc__.split("\n")[0])
    add_fit_arguments(parser)
    args = parser.parse_args(argv)
    if args.target is None:
        parser.error("--target is required")
    try:
        return int(run(args) or 0)
    except WitherInputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
