"""The learners' modules import each other one way: no module of options_rl.learners imports,
at any depth and at any place (function-level imports included), a module that imports it
back, and none hides an import behind TYPE_CHECKING."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "options_rl"
PACKAGE = "options_rl.learners"


def learner_modules() -> dict[str, Path]:
    out = {}
    for path in sorted((ROOT / "learners").rglob("*.py")):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def imports_of(path: Path, modules: dict[str, Path]) -> set[str]:
    """The learner modules that `path` imports anywhere in its body (package re-exports aside)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            found |= {node.module} | {f"{node.module}.{alias.name}" for alias in node.names}
        elif isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
    return {name for name in found if name in modules and name != PACKAGE}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_no_learner_module_imports_one_that_imports_it_back():
    modules = learner_modules()
    graph = {name: imports_of(path, modules) for name, path in modules.items() if name != PACKAGE}
    assert "options_rl.learners.selectors" in graph and graph["options_rl.learners.selectors"]
    assert cycles(graph) == []


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_learner_module_imports_under_type_checking():
    hidden = [str(path.relative_to(ROOT)) for path in learner_modules().values() if "TYPE_CHECKING" in path.read_text()]
    assert hidden == []
