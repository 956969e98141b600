"""The package's shape (issue 24): layers without an import circle, short functions, formulations that read no raw config.

Read from the source with :mod:`ast`, nothing imported:

* an import is an edge wherever it is written: at the top of a module, inside a
  function, under ``if TYPE_CHECKING:``; importing ``chaosplan.a.b`` also runs
  ``chaosplan/a/__init__.py`` (and ``chaosplan/__init__.py``), so it is an edge to
  those packages too, except from a module inside that package (Python has run the
  package's ``__init__`` before it runs the module);
* a function or method is its lines from ``def`` to its last line (decorators not counted).
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = "chaosplan"
MAX_FUNCTION_LINES = 80


def _modules() -> dict[str, Path]:
    """Every module of the package by dotted name (a package by its own name: ``chaosplan.pce``)."""
    out = {}
    for path in sorted((SRC / PACKAGE).rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()
TREES = {name: ast.parse(path.read_text(), str(path)) for name, path in MODULES.items()}


def _absolute(module: str, node: ast.ImportFrom) -> str:
    """The module a ``from ... import`` names, relative imports resolved against ``module``."""
    if not node.level:
        return node.module or ""
    is_package = MODULES[module].name == "__init__.py"
    base = module.split(".")[: len(module.split(".")) - node.level + (1 if is_package else 0)]
    return ".".join(base + ([node.module] if node.module else []))


def _imported(module: str, tree: ast.Module) -> set[str]:
    """The package's modules ``module`` imports anywhere in its text (the names they import that are modules too)."""
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name in MODULES}
        elif isinstance(node, ast.ImportFrom):
            target = _absolute(module, node)
            for alias in node.names:
                full = f"{target}.{alias.name}"
                if full in MODULES:
                    out.add(full)
                elif target in MODULES:
                    out.add(target)
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the package's modules that importing it runs first (its imports and their packages' ``__init__``)."""
    graph: dict[str, set[str]] = defaultdict(set)
    for module, tree in TREES.items():
        for target in _imported(module, tree):
            parts = target.split(".")
            for i in range(1, len(parts) + 1):
                name = ".".join(parts[:i])
                if name in MODULES and name != module and not module.startswith(name + "."):
                    graph[module].add(name)
    return graph


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles: components of more than one module (Tarjan, iterative), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    for root in sorted(set(MODULES) | set(graph)):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, ()))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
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
    return out


def test_the_graph_sees_function_level_imports_and_packages() -> None:
    """The checker itself: an import inside a function is an edge, and so is the package a submodule's importer runs."""
    graph = import_graph()
    assert "chaosplan.pce.statistics" in graph["chaosplan.scenario"]  # inside build_scenario
    assert {"chaosplan.dynamics.numeric", "chaosplan.dynamics"} <= graph["chaosplan.viewer"]  # the package's __init__ runs first
    assert "chaosplan.formulations" not in graph["chaosplan.formulations.forward"]  # a submodule: its package ran before it
    assert strongly_connected({"a": {"b"}, "b": {"a", "c"}, "c": set()}) == [["a", "b"]]


def test_no_import_cycle() -> None:
    """Every module sits on a layer: nothing it imports (at any depth) imports it back."""
    graph = import_graph()
    cycles = strongly_connected(graph)
    lines = []
    for comp in cycles:
        lines.append(f"circle of {len(comp)}: {', '.join(comp)}")
        lines += [f"  {m} -> {', '.join(sorted(t for t in graph[m] if t in comp))}" for m in comp]
    assert not cycles, "import circles:\n" + "\n".join(lines)


def test_no_function_over_80_lines() -> None:
    """No function or method of the package is longer than 80 lines: what it does in steps has named steps."""
    long = sorted(
        f"{MODULES[m].relative_to(SRC)}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)"
        for m, tree in TREES.items()
        for node in ast.walk(tree)
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
    )
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines:\n" + "\n".join(long)


def test_formulations_read_no_raw_config() -> None:
    """The formulations read the resolved scenario, never the raw config (no ``.config`` attribute, e.g. ``scn.config``)."""
    reads = [
        f"{MODULES[m].relative_to(SRC)}:{line}: {text}"
        for m, line, text in sorted(
            (m, node.lineno, ast.unparse(node))
            for m, tree in TREES.items()
            if m == f"{PACKAGE}.formulations" or m.startswith(f"{PACKAGE}.formulations.")
            for node in ast.walk(tree)
            if isinstance(node, ast.Attribute) and node.attr == "config"
        )
    ]
    assert not reads, "formulations reading the raw config:\n" + "\n".join(reads)
