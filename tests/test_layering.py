"""Imports run one way: ``wither_jax`` (simulator, skin, batch) <- ``fitting`` <- the command line.

Read from the source with `ast` (function-level imports included), nothing is imported:

* no module of ``wither_jax`` outside the command-line layer (``wither_cli``)
  imports ``fitting`` or the command-line layer;
* ``fitting`` imports only the public API of ``wither_jax`` (no ``wither_jax._x``
  module, no ``wj._x`` attribute) and not the command-line layer;
* the command line (``wither_cli``) imports only the public API of ``wither_jax`` and
  ``fitting`` (no ``_x`` module of either), but for `SIMULATE_CMD_PRIVATE`, a temporary allow-list;
* ``fitting``'s subpackages import one way (`FITTING_LAYERS`): solvers, parameters <- curves <-
  silhouettes <- photos; its top level exports at most 30 names;
* no module of the three packages is over 500 lines;
* no import cycle between modules (strongly connected components of the import graph);
* libraries parse no arguments, pick no exit codes and print nothing (argparse, sys.exit,
  print: the CLI's; a library reports through return values, exceptions and ``log`` callables).
"""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("wither_jax", "fitting", "wither_cli")
CLI = "wither_cli"


def _modules(root: Path, packages=PACKAGES) -> dict[str, Path]:
    """{dotted module name: file} of every ``.py`` file of the packages (``__init__`` is the package)."""
    out = {}
    for pkg in packages:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _resolve(module: str, is_package: bool, level: int, name: str | None) -> str:
    """The absolute name of ``from <level dots><name> import ...`` written in ``module``."""
    if level == 0:
        return name or ""
    base = module.split(".")
    base = base if is_package else base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def imports(root: Path, packages=PACKAGES) -> dict[str, set[tuple[str, int]]]:
    """{module: {(imported module, line)}} over every import statement anywhere in the file.

    ``from a import b`` is an import of ``a.b`` when that is a module, else of ``a``;
    a string constant naming a dotted module of the packages (``__import__(name)``
    over a list of names) counts as an import of it.
    """
    mods = _modules(root, packages)
    graph: dict[str, set[tuple[str, int]]] = {}
    for mod, path in mods.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        is_pkg = path.name == "__init__.py"
        edges = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                edges.update((a.name, node.lineno) for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(mod, is_pkg, node.level, node.module)
                for a in node.names:
                    sub = f"{base}.{a.name}"
                    edges.add((sub if sub in mods else base, node.lineno))
            elif isinstance(node, ast.Constant) and isinstance(node.value, str) and "." in node.value and node.value in mods:
                edges.add((node.value, node.lineno))
        graph[mod] = {(m, line) for m, line in edges if m != mod}
    return graph


def _in(mod: str, pkg: str) -> bool:
    return mod == pkg or mod.startswith(pkg + ".")


def _is_private(mod: str) -> bool:
    return any(p.startswith("_") for p in mod.split(".")[1:])


def upward_imports(graph) -> list[str]:
    """Imports from a lower layer into a higher one, as ``module:line -> imported``."""
    bad = []
    for mod, edges in graph.items():
        for dep, line in sorted(edges):
            if _in(mod, "wither_jax") and not _in(mod, CLI) and (_in(dep, "fitting") or _in(dep, CLI)):
                bad.append(f"{mod}:{line} -> {dep}")
            if _in(mod, "fitting") and (_in(dep, CLI) or (_in(dep, "wither_jax") and _is_private(dep))):
                bad.append(f"{mod}:{line} -> {dep}")
    return sorted(bad)


# The private modules wither_cli/_simulate_cmd.py may import: none (it uses the public names).
SIMULATE_CMD_PRIVATE: set[str] = set()


def cli_private_imports(graph, allowed=None) -> list[str]:
    """Imports of a private module of ``wither_jax`` or ``fitting`` from the command line, as ``module:line -> imported``."""
    allowed = {"wither_cli._simulate_cmd": SIMULATE_CMD_PRIVATE} if allowed is None else allowed
    bad = []
    for mod, edges in graph.items():
        if not _in(mod, CLI):
            continue
        for dep, line in sorted(edges):
            if (_in(dep, "wither_jax") or _in(dep, "fitting")) and _is_private(dep) and dep not in allowed.get(mod, ()):
                bad.append(f"{mod}:{line} -> {dep}")
    return sorted(bad)


# fitting's subpackages, lowest first: a module may import its own subpackage and those of a lower rank.
FITTING_LAYERS = {"fitting.solvers": 0, "fitting.parameters": 0, "fitting.curves": 1, "fitting.silhouettes": 2, "fitting.photos": 3}


def _fitting_layer(mod: str) -> str | None:
    return next((sub for sub in FITTING_LAYERS if _in(mod, sub)), None)


def fitting_layer_imports(graph) -> list[str]:
    """Imports between fitting's subpackages that run up, or sideways between two of one rank."""
    bad = []
    for mod, edges in graph.items():
        here = _fitting_layer(mod)
        if here is None:
            continue
        for dep, line in sorted(edges):
            there = _fitting_layer(dep)
            if there is not None and there != here and FITTING_LAYERS[there] >= FITTING_LAYERS[here]:
                bad.append(f"{mod}:{line} -> {dep}")
    return sorted(bad)


def top_level_names(root: Path, package: str = "fitting") -> list[str]:
    """The names of a package's ``__all__`` (read from its source)."""
    tree = ast.parse((root / package / "__init__.py").read_text())
    for n in tree.body:
        if isinstance(n, ast.Assign) and any(getattr(t, "id", None) == "__all__" for t in n.targets):
            return [e.value for e in n.value.elts]
    return []


MAX_LINES = 500


def long_modules(root: Path) -> list[str]:
    """Modules of the packages over `MAX_LINES` lines."""
    return [f"{p.relative_to(root)}: {n} lines" for p in _modules(root).values() if (n := len(p.read_text().splitlines())) > MAX_LINES]


def private_attributes(root: Path, package: str = "fitting") -> list[str]:
    """``wj._x`` (an alias of ``wither_jax``, then a private attribute) in ``package``."""
    bad = []
    for mod, path in _modules(root, (package,)).items():
        tree = ast.parse(path.read_text(), filename=str(path))
        aliases = {a.asname or a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names if a.name == "wither_jax"}
        for n in ast.walk(tree):
            if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id in aliases and n.attr.startswith("_"):
                bad.append(f"{mod}:{n.lineno} -> {n.value.id}.{n.attr}")
    return bad


def cycles(graph) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), between the packages' modules."""
    nodes = sorted(graph)
    succ = {m: sorted({d for d, _ in graph[m] if d in graph}) for m in nodes}
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in succ[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in nodes:
        if v not in index:
            visit(v)
    return out


def application_code(root: Path, graph) -> list[str]:
    """Argument parsing, exit codes or prints in a library module (outside the CLI layer)."""
    bad = []
    for mod, edges in graph.items():
        if _in(mod, CLI):
            continue
        bad += [f"{mod}:{line} imports argparse" for dep, line in edges if dep == "argparse"]
    for mod, path in _modules(root).items():
        if _in(mod, CLI):
            continue
        for n in ast.walk(ast.parse(path.read_text())):
            if isinstance(n, ast.Attribute) and n.attr == "exit" and isinstance(n.value, ast.Name) and n.value.id == "sys":
                bad.append(f"{mod}:{n.lineno} calls sys.exit")
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "print":
                bad.append(f"{mod}:{n.lineno} prints")
    return bad


@pytest.fixture(scope="module")
def graph():
    return imports(ROOT)


def test_no_import_runs_up_a_layer(graph):
    assert upward_imports(graph) == []


def test_fitting_uses_only_the_public_api_of_wither_jax():
    assert private_attributes(ROOT) == []


def test_the_command_line_uses_only_the_public_api(graph):
    assert cli_private_imports(graph) == []
    assert private_attributes(ROOT, CLI) == []


def test_the_allow_list_is_only_what_simulate_cmd_still_imports(graph):
    """An entry that _simulate_cmd.py no longer imports leaves the list with it."""
    private = {d for d, _ in graph["wither_cli._simulate_cmd"] if _is_private(d) and (_in(d, "wither_jax") or _in(d, "fitting"))}
    assert SIMULATE_CMD_PRIVATE <= private, sorted(SIMULATE_CMD_PRIVATE - private)


def test_fitting_subpackages_import_one_way(graph):
    assert fitting_layer_imports(graph) == []


def test_fitting_exports_at_most_30_names_at_its_top():
    names = top_level_names(ROOT)
    assert 0 < len(names) <= 30, len(names)
    import fitting  # the rest of the old flat API is in the subpackages

    assert set(names) == set(fitting.__all__)


def test_no_module_is_over_500_lines():
    assert long_modules(ROOT) == []


def test_no_import_cycle(graph):
    assert cycles(graph) == []


def test_libraries_parse_no_arguments_and_pick_no_exit_codes(graph):
    assert application_code(ROOT, graph) == []


def test_the_checks_see_function_level_imports(tmp_path):
    """The checks on a small tree with today's old faults: a CLI <-> fitting cycle hidden in
    function-level imports, a library importing the CLI, fitting importing a private module,
    parsing arguments, printing and exiting."""
    files = {
        "wither_jax/__init__.py": "from ._errors import E\n",
        "wither_jax/_errors.py": "class E(Exception): pass\n",
        "wither_jax/skin/__init__.py": "def f():\n    from wither_cli._output import atomic\n",
        "wither_cli/__init__.py": "",
        "wither_cli/_output.py": "",
        "wither_cli/_fit_cmd.py": "def run():\n    from fitting.silhouettes import go\n",
        "fitting/__init__.py": "",
        "fitting/silhouettes.py": "def go():\n    from wither_cli._fit_cmd import run\n    from wither_jax._errors import E\n",
        "fitting/curves/_report.py": "import sys\n\n\ndef main():\n    import argparse\n    print('hi')\n    sys.exit(3)\n",
    }
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    g = imports(tmp_path)
    assert cycles(g) == [["fitting.silhouettes", "wither_cli._fit_cmd"]]
    assert upward_imports(g) == ["fitting.silhouettes:2 -> wither_cli._fit_cmd", "fitting.silhouettes:3 -> wither_jax._errors",
                                 "wither_jax.skin:2 -> wither_cli._output"]
    assert sorted(application_code(tmp_path, g)) == ["fitting.curves._report:5 imports argparse", "fitting.curves._report:6 prints", "fitting.curves._report:7 calls sys.exit"]


def test_the_cli_and_subpackage_checks_see_their_faults(tmp_path):
    """A command module reaching a private module (one allowed, one not), a subpackage importing
    one above it and one beside it, and a long module."""
    files = {
        "wither_jax/__init__.py": "", "wither_jax/_bounds.py": "", "wither_jax/_loading.py": "",
        "wither_cli/__init__.py": "", "wither_cli/_x_cmd.py": "def run():\n    from wither_jax._bounds import B\n    from wither_jax._loading import L\n",
        "fitting/__init__.py": "", "fitting/curves/__init__.py": "", "fitting/solvers/__init__.py": "",
        "fitting/parameters/__init__.py": "from ..solvers import S\n",
        "fitting/curves/_fit.py": "from ..photos import P\n", "fitting/photos/__init__.py": "\n" * 501,
    }
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    g = imports(tmp_path)
    assert cli_private_imports(g, {"wither_cli._x_cmd": {"wither_jax._bounds"}}) == ["wither_cli._x_cmd:3 -> wither_jax._loading"]
    assert fitting_layer_imports(g) == ["fitting.curves._fit:1 -> fitting.photos", "fitting.parameters:1 -> fitting.solvers"]
    assert long_modules(tmp_path) == ["fitting/photos/__init__.py: 501 lines"]


SHARED = "data_synthetic"  # synthetic fruits, meshes, photos and the peers: above the libraries, below tests
USERS = ("tests", "benchmarks", "notebooks", SHARED)


def _sources(root: Path):
    """(name, source) of every Python file and notebook code cell of the packages and their users."""
    for top in PACKAGES + USERS:
        for path in sorted((root / top).rglob("*.py")):
            yield str(path.relative_to(root)), path.read_text()
        for path in sorted((root / top).rglob("*.ipynb")):
            cells = json.loads(path.read_text())["cells"]
            for i, cell in enumerate(cells):
                if cell["cell_type"] == "code":
                    src = "".join(cell["source"])
                    yield f"{path.relative_to(root)}[{i}]", "\n".join(ln for ln in src.splitlines() if not ln.lstrip().startswith(("%", "!")))


def path_edits_and_library_reach(root: Path) -> list[str]:
    """Edits of ``sys.path`` anywhere, and imports of the tests' data (or of tests/benchmarks) from a library."""
    bad = []
    for name, src in _sources(root):
        tree = ast.parse(src, filename=name)
        for n in ast.walk(tree):
            if isinstance(n, ast.Attribute) and n.attr == "path" and isinstance(n.value, ast.Name) and n.value.id == "sys":
                bad.append(f"{name}:{n.lineno} edits sys.path")
        if name.split("/")[0] in PACKAGES:
            for n in ast.walk(tree):
                mods = [a.name for a in n.names] if isinstance(n, ast.Import) else [n.module or ""] if isinstance(n, ast.ImportFrom) and n.level == 0 else []
                bad += [f"{name}:{n.lineno} imports {m}" for m in mods if m.split(".")[0] in USERS]
    return bad


def test_nothing_edits_sys_path_and_libraries_import_no_test_data():
    """Tests, benchmarks and notebooks share code through the installed ``data_synthetic`` package."""
    assert path_edits_and_library_reach(ROOT) == []


def test_the_path_check_sees_an_edit(tmp_path):
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_x.py").write_text("import sys\nsys.path.insert(0, 'x')\n")
    (tmp_path / "fitting").mkdir()
    (tmp_path / "fitting" / "_y.py").write_text("def f():\n    from data_synthetic import meshes\n")
    assert path_edits_and_library_reach(tmp_path) == ["fitting/_y.py:2 imports data_synthetic", "tests/test_x.py:2 edits sys.path"]


def test_no_public_name_is_defined_in_two_files():
    """A public function, class or UPPER_CASE constant is defined once in the three packages
    (the command modules' `run` / `register` protocol aside)."""
    defs: dict[str, set[str]] = {}
    for pkg in ("wither_jax", "fitting", "wither_cli"):
        for path in (ROOT / pkg).rglob("*.py"):
            for node in ast.parse(path.read_text()).body:
                if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                    names = [node.name]
                elif isinstance(node, (ast.Assign, ast.AnnAssign)):
                    targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                    names = [t.id for t in targets if isinstance(t, ast.Name) and t.id.isupper()]
                else:
                    names = []
                for name in names:
                    if not name.startswith("_") and name not in ("run", "register"):
                        defs.setdefault(name, set()).add(str(path.relative_to(ROOT)))
    assert {n: sorted(f) for n, f in defs.items() if len(f) > 1} == {}
