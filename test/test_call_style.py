"""A call of the project's own code passes at most three arguments by position; the rest by keyword.

Checked on the source: every call whose callee is a function, method or class defined in the three
packages (matched by name) is counted. The numba kernels are exempt: their callers are other kernels, and
numba compiles positional calls only.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("terrain_mapping", "radar_sim", "scan_controller")
MAX_POSITIONAL = 3


def _is_numba(node: ast.FunctionDef) -> bool:
    return any("njit" in ast.unparse(d) or "numba" in ast.unparse(d) for d in node.decorator_list)


def project_callables(trees: list[ast.Module]) -> set[str]:
    names, kernels = set(), set()
    for tree in trees:
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                (kernels if isinstance(node, ast.FunctionDef) and _is_numba(node) else names).add(node.name)
    return names - kernels


def long_positional_calls(tree: ast.Module, callables: set[str]) -> list[tuple[int, str, int]]:
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", None)
        positional = sum(not isinstance(a, ast.Starred) for a in node.args)
        if name in callables and positional > MAX_POSITIONAL:
            out.append((node.lineno, name, positional))
    return out


def test_calls_of_project_code_pass_at_most_three_arguments_by_position():
    files = sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))
    trees = {p: ast.parse(p.read_text()) for p in files}
    callables = project_callables(list(trees.values()))
    assert {"fit_gmm_sweep", "TerrainMapper", "write_geotiff"} <= callables
    offenders = [f"{p.relative_to(ROOT)}:{line}: {name}(...) with {n} positional arguments"
                 for p, tree in trees.items() for line, name, n in long_positional_calls(tree, callables)]
    assert not offenders, "pass the arguments after the third by keyword:\n" + "\n".join(offenders)


def test_the_rule_sees_a_long_positional_call_and_spares_kernels_and_keywords():
    tree = ast.parse("@njit\ndef k(a, b, c, d): pass\ndef f(a, b, c, d): pass\n"
                     "f(1, 2, 3, 4)\nf(1, 2, 3, d=4)\nk(1, 2, 3, 4)\nprint(1, 2, 3, 4)\n")
    assert long_positional_calls(tree, project_callables([tree])) == [(4, "f", 4)]
