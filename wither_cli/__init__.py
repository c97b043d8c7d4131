"""The ``wither`` command line: ``wither mesh|simulate|render|fit|masks|batch|board|calibrate|photos``.

Every user error ends as one line ``error: ...`` on stderr and exit status 2;
nothing already on disk is overwritten unless ``--overwrite`` is given.
"""

from __future__ import annotations

import argparse
import os
import re
import sys

from wither_jax import WitherInputError
from . import _mesh_cmd, _simulate_cmd
from ._compile_cache import enable_compile_cache

_COMMANDS = [_mesh_cmd, _simulate_cmd]


def _optional_commands():
    """Subcommands of higher layers (rendering, fitting, batches), if installed."""
    found = []
    for name in ("wither_cli._render_cmd", "wither_cli._fit_cmd", "wither_cli._masks_cmd", "wither_cli._batch_cmd",
                 "wither_cli._board_cmd", "wither_cli._photos_cmd"):
        try:
            found.append(__import__(name, fromlist=["register"]))
        except ModuleNotFoundError as e:
            if e.name != name:
                raise
    return found


_NUMBER = r"(?:(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?|inf|infinity|nan)"


class Parser(argparse.ArgumentParser):
    """An argparse parser that reads ``-1e-9``, ``-.5E3``, ``-inf`` and ``-30,-60`` as values, not flags.

    argparse's own pattern knows only ``-1`` and ``-1.5``, so ``--diffusivity -1e-9``
    ended in "expected one argument" instead of the value's own check ("must be positive").
    Subparsers are made of the same class.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(rf"^-{_NUMBER}(?:,[-+]?{_NUMBER})*$", re.IGNORECASE)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="wither", description="Differentiable fruit-withering simulator (JAX).")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in _COMMANDS + _optional_commands():
        module.register(sub)
    return parser




def main(argv: list[str] | None = None) -> int:
    """Entry point of ``wither``; returns the exit status."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    parser = build_parser()
    args = parser.parse_args(argv)
    enable_compile_cache()
    try:
        return int(args.run(args) or 0)
    except WitherInputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted; no output was written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
