"""The command-line package's structure: no import cycle among ``cli`` modules, each command in
its own module, the public command names unchanged."""

from __future__ import annotations

import ast
from pathlib import Path

import morphquad.cli

CLI = Path(morphquad.cli.__file__).parent


def _imports() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in CLI.glob("*.py"):
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("morphquad.cli"):
                if node.module == "morphquad.cli":
                    deps |= {a.name for a in node.names}
                else:
                    deps.add(node.module.split(".")[2])
            elif isinstance(node, ast.Import):
                deps |= {a.name.split(".")[2] for a in node.names if a.name.startswith("morphquad.cli.")}
        graph[path.stem] = deps - {path.stem}
    return graph


def test_no_import_cycle_in_cli():
    graph = _imports()
    state: dict[str, int] = {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                raise AssertionError("import cycle: " + " -> ".join([*stack, node, dep]))
            if dep not in state:
                visit(dep, [*stack, node])
        state[node] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n, [])


def test_plan_and_track_do_not_import_each_other():
    graph = _imports()
    assert "track" not in graph["plan"] and "plan" not in graph["track"]


def test_demo_and_reproduce_live_in_their_own_module():
    from morphquad.cli.main import app

    names = {c.name: c.callback.__module__ for c in app.registered_commands}
    assert names["demo"] == names["reproduce"] == "morphquad.cli.demo"
    assert set(names) == {
        "demo",
        "plan",
        "track",
        "fly",
        "compare",
        "scenarios",
        "bound",
        "reproduce",
        "identify",
        "import-togt",
        "sweep",
    }
