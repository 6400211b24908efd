"""Imports flow one way: no cycle between morphquad's modules, and the planner's layers
(``src/morphquad/planning/README.md``) import only the layers below them.

The import graph is read from the sources (every ``import``, at module level or inside a
function, except those under ``if TYPE_CHECKING:``), so a lazy import counts as a dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import morphquad

PACKAGE = Path(morphquad.__file__).resolve().parent

KNOWN_CYCLES: set[frozenset[str]] = {
    # issue 26 (flight logs): the package's __init__ holds the samples and helpers its readers
    # import, and imports the readers; moving the shared part into its own module removes it
    frozenset({"morphquad.flight_logs", "morphquad.flight_logs.rosbag", "morphquad.flight_logs.ulog"}),
}

# planning's layers, lowest first: a module may import its own layer and the ones before it
LAYERS = (
    ("base", ("options", "solver_options", "result", "polynomial", "plan_file")),
    ("kernels", ("kernels",)),
    ("problem", ("problem",)),
    ("solve", ("solve",)),
    ("reference", ("reference",)),
)


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    tree = ast.parse(path.read_text())
    typing_only = {
        id(sub)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
        for sub in ast.walk(node)
    }
    raw: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            raw.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                base = base[: len(base) - node.level + (1 if path.name == "__init__.py" else 0)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            subs = {f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in modules}
            raw.update(subs)
            if len(subs) < len(node.names):
                raw.add(mod)
    out = set()
    for target in raw:
        while target and target not in modules:
            target = target.rpartition(".")[0]
        if target and target != name and target.startswith("morphquad"):
            out.add(target)
    return out


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def _cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = set()
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.add(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        found.append(frozenset(comp))
    return found


def test_the_cycle_finder_finds_a_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(g) == [frozenset({"a", "b", "c"})]


def test_no_import_cycle(graph):
    cycles = set(_cycles(graph))
    assert cycles <= KNOWN_CYCLES, sorted(sorted(c) for c in cycles - KNOWN_CYCLES)


def _layer(module: str) -> int | None:
    parts = module.split(".")
    if parts[:2] != ["morphquad", "planning"] or len(parts) < 3:
        return None
    for rank, (_, heads) in enumerate(LAYERS):
        if parts[2] in heads:
            return rank
    return None


def test_planning_layers_import_downward(graph):
    wrong = []
    for module, targets in graph.items():
        rank = _layer(module)
        if rank is None:
            continue
        for target in targets:
            other = _layer(target)
            if other is not None and other > rank:
                wrong.append(f"{module} ({LAYERS[rank][0]}) imports {target} ({LAYERS[other][0]})")
    assert not wrong, wrong


def test_every_planning_module_has_a_layer(graph):
    skip = {"morphquad.planning"}
    loose = [m for m in graph if m.startswith("morphquad.planning.") and m not in skip and _layer(m) is None]
    assert not loose, loose


def _functions(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef):
            kernel = any("jit" in ast.unparse(d) for d in node.decorator_list)
            a = node.args
            yield node, kernel, len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs)


@pytest.mark.parametrize("folder", ["planning", "flatness"])
def test_files_functions_and_kernels_stay_small(folder):
    """Files <= 500 lines, functions outside the compiled kernels <= 80 lines, kernels <= 10
    arguments (they pass named bundles: :mod:`morphquad.planning.kernels.bundles`,
    :mod:`morphquad.flatness.kernels`)."""
    big, long, wide = [], [], []
    for path in sorted((PACKAGE / folder).rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if path.read_text().count("\n") > 500:
            big.append(rel)
        for node, kernel, nargs in _functions(path):
            if kernel and nargs > 10:
                wide.append(f"{rel}:{node.name} ({nargs} arguments)")
            if not kernel and node.end_lineno - node.lineno + 1 > 80:
                long.append(f"{rel}:{node.name} ({node.end_lineno - node.lineno + 1} lines)")
    assert not (big or long or wide), (big, long, wide)
