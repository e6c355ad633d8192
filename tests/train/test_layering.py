"""The training modules import each other without a cycle: the two deep drivers (the jitted one
and the Gymnasium host loop) share ``deep_step`` and ``compile`` and neither imports the trainer."""

from __future__ import annotations

import ast
from pathlib import Path

import qlearn

TRAIN = Path(qlearn.__file__).parent / "train"


def _imports() -> dict[str, set[str]]:
    graph = {}
    for path in TRAIN.glob("*.py"):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module == "qlearn.train":
                names |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("qlearn.train."):
                names.add(node.module.split(".")[2])
            elif isinstance(node, ast.Import):
                names |= {a.name.split(".")[2] for a in node.names if a.name.startswith("qlearn.train.")}
        graph[path.stem] = names
    return graph


def test_no_import_cycle_among_the_training_modules():
    graph = _imports()
    state: dict[str, str] = {}

    def visit(module, path):
        state[module] = "open"
        for dep in graph.get(module, ()):
            assert state.get(dep) != "open", " -> ".join([*path, module, dep])
            if dep not in state:
                visit(dep, [*path, module])
        state[module] = "done"

    for module in graph:
        if module not in state:
            visit(module, [])


def test_the_drivers_do_not_import_the_trainer():
    graph = _imports()
    for module in ("host", "deep_driver", "deep_step", "compile"):
        assert "deep" not in graph[module], module
    assert {"deep_step", "compile"} <= graph["host"] and {"deep_step", "compile"} <= graph["deep_driver"]
