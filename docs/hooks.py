"""mkdocs hook: the API pages list every public name of a package whose ``__init__`` re-exports
them as ``from ._x import A as A`` (no ``__all__``: `wither_jax` and its subpackages).

mkdocstrings renders the objects a module imports only when named (``__all__`` or ``members``);
this names them, read from the ``__init__``'s source, so that the page follows the package.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def public_reexports(module: str) -> list[str]:
    """Names a package's ``__init__`` re-exports as ``import X as X`` (the typing convention), in order."""
    init = ROOT.joinpath(*module.split(".")) / "__init__.py"
    names = []
    for n in ast.parse(init.read_text()).body:
        if isinstance(n, ast.ImportFrom):
            names += [a.asname for a in n.names if a.asname and a.asname == a.name and not a.name.startswith("_")]
    return names


def on_page_markdown(markdown: str, **kwargs) -> str:
    out = []
    for line in markdown.splitlines():
        out.append(line)
        if line.startswith("::: wither_jax"):
            names = public_reexports(line[4:].strip())
            if names:
                out += ["    options:", f"      members: [{', '.join(names)}]"]
    return "\n".join(out) + "\n"
