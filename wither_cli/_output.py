"""The ``--out`` folder, in the words of the command line (the folders themselves:
`wither_jax.check_output_dir`, `wither_jax.atomic_output_dir`), and library messages said with the
flags a user typed (`said_as_flags`)."""

from __future__ import annotations

import contextlib
import re
from pathlib import Path

import wither_jax as wj
from wither_jax import WitherInputError


def said_as_flags(e: WitherInputError, flags: dict[str, str], bare=None) -> WitherInputError:
    """A library message with its argument names said as the flags they come from.

    ``flags`` maps an argument name to its flag (``{"chunk": "--chunk", "overwrite": "--overwrite"}``):
    ``chunk=4`` becomes ``--chunk 4``, ``overwrite=True`` ``--overwrite`` and a bare ``chunk``
    ``--chunk`` (a name inside a path or a longer word is left alone); ``bare``: the names said as
    flags where they stand alone too (default: all; a common word, "chunk", only in ``chunk=4``).
    """
    if not flags:
        return e
    names = "|".join(sorted(map(re.escape, flags), key=len, reverse=True))
    alone = "|".join(sorted(map(re.escape, flags if bare is None else bare), key=len, reverse=True))
    text = re.sub(rf"(?<![\w./-])({names})=True\b", lambda m: flags[m[1]], str(e))
    text = re.sub(rf"(?<![\w./-])({names})=(\S+?)(?=[\s,;)]|$)", lambda m: f"{flags[m[1]]} {m[2]}", text)
    if alone:
        text = re.sub(rf"(?<![\w./-])({alone})\b(?![\w.-])", lambda m: flags[m[1]], text)
    return WitherInputError(text)


_OUTPUT_FLAGS = {"overwrite": "--overwrite"}


def check_out(out: str | Path, overwrite: bool) -> Path:
    """Refuse an existing ``--out`` unless ``--overwrite`` (before any work)."""
    if Path(out).is_dir() and not overwrite:
        raise WitherInputError(f"output folder {out} exists; pass --overwrite to replace it")
    try:
        return wj.check_output_dir(out, overwrite)
    except WitherInputError as e:
        raise said_as_flags(e, _OUTPUT_FLAGS) from None


@contextlib.contextmanager
def atomic_out(out: str | Path, overwrite: bool = False):
    """`wither_jax.atomic_output_dir` for ``--out``, its refusals said with the flags."""
    check_out(out, overwrite)
    with wj.atomic_output_dir(out, overwrite) as tmp:
        yield tmp
