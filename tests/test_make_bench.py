"""`make bench` runs every ``benchmarks/bench_*.py`` with ``--quick``: each must declare the flag
(argparse would refuse it otherwise, and the loop stops at the first refusal)."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _declared_flags(path: Path) -> set[str]:
    flags = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "add_argument":
            flags |= {a.value for a in node.args if isinstance(a, ast.Constant) and isinstance(a.value, str)}
    return flags


def test_make_bench_passes_quick_to_every_benchmark():
    recipe = re.search(r"^bench:.*?(?=^\S)", (ROOT / "Makefile").read_text(), flags=re.S | re.M).group(0)
    assert "benchmarks/bench_*.py" in recipe and "--quick" in recipe


def test_every_benchmark_declares_quick():
    scripts = sorted((ROOT / "benchmarks").glob("bench_*.py"))
    assert len(scripts) >= 10
    missing = [p.name for p in scripts if "--quick" not in _declared_flags(p)]
    assert not missing, missing
