"""Fit simulation parameters to a mass or volume curve.

    python -m fitting.volume_curve --target curve.csv [simulate flags] --fit ks,diffusivity --out DIR

The same fit as ``wither fit --target``: the simulate flags (``--mesh``,
``--mode``, ``--dt``, ``--temperature``, ...) fix what is not fitted and start
what is; ``DIR`` gets ``fit.json``, ``fitted_curve.csv``, ``residuals.csv``,
``fit_overlay.png`` and ``fit_residuals.png``. Exit status 0 (converged),
2 (bad input, one-line message), 3 (not converged; results still written).
"""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    from wither_jax.cli._fit_cmd import add_fit_arguments, run

    from ._report import script_main

    return script_main(argv, "python -m fitting.volume_curve", __doc__, add_fit_arguments, "target", run)


if __name__ == "__main__":
    sys.exit(main())
