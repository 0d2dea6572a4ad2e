"""The code rules of slicer/: no function longer than 60 lines, no parameter list longer than 8.

Numba kernels (``@njit``/``@jit``: they take plain arrays) are exempt from the parameter
count.  Lines count from ``def`` to the function's last line, docstring included.
"""
import ast
from pathlib import Path

import pytest

SLICER = Path(__file__).resolve().parent.parent / "slicer"
MAX_LINES, MAX_PARAMS = 60, 8
#: Functions exempt from the rule while they are being rewritten (none today).
PENDING = set()


def _functions():
    for path in sorted(SLICER.rglob("*.py")):        # subpackages (slicer/readers) too
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield path.relative_to(SLICER).as_posix(), node


def _params(node):
    a = node.args
    names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
    return [n for n in names if n not in ("self", "cls")]


def test_the_checker_sees_the_functions():
    names = {(f, n.name) for f, n in _functions()}
    assert ("engine/renderer.py", "render") in names and ("planning/frameplan.py", "plan") in names
    assert len(names) > 150


@pytest.mark.parametrize("rule", ["lines", "params"])
def test_slicer_functions_follow_the_size_rules(rule):
    bad = []
    for name, node in _functions():
        if (name, node.name) in PENDING:
            continue
        if rule == "lines" and node.end_lineno - node.lineno + 1 > MAX_LINES:
            bad.append(f"{name}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)")
        numba = any("jit" in ast.unparse(d) for d in node.decorator_list)
        if rule == "params" and not numba and len(_params(node)) > MAX_PARAMS:
            bad.append(f"{name}:{node.lineno} {node.name} ({len(_params(node))} parameters)")
    assert not bad, "; ".join(bad)
