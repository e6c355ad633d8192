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


def _assert_acyclic(graph: dict[str, set[str]]) -> None:
    """A depth-first walk of ``graph``: the first cycle fails with its path."""
    state: dict[str, str] = {}

    def visit(module, path):
        state[module] = "open"
        for dep in sorted(graph.get(module, ())):
            assert state.get(dep) != "open", " -> ".join([*path, module, dep])
            if dep not in state:
                visit(dep, [*path, module])
        state[module] = "done"

    for module in sorted(graph):
        if module not in state:
            visit(module, [])


def test_no_import_cycle_among_the_training_modules():
    _assert_acyclic(_imports())


def test_the_drivers_do_not_import_the_trainer():
    graph = _imports()
    for module in ("host", "deep_driver", "deep_step", "compile"):
        assert "deep" not in graph[module], module
    assert {"deep_step", "compile"} <= graph["host"] and {"deep_step", "compile"} <= graph["deep_driver"]


def _package_graph() -> dict[str, set[str]]:
    """Every qlearn module's top-level imports of other qlearn modules (a function's own imports,
    the lazy ones, are not edges; nor is a submodule's import of its own package)."""
    root = Path(qlearn.__file__).parent
    modules = {}
    for path in root.rglob("*.py"):
        parts = ("qlearn",) + path.relative_to(root).with_suffix("").parts
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph = {}
    for name, path in modules.items():
        deps = set()
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("qlearn"):
                deps.add(node.module)
                deps |= {f"{node.module}.{a.name}" for a in node.names}
            elif isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name.startswith("qlearn")}
        graph[name] = {d for d in deps if d in modules and d != name and not name.startswith(d + ".")}
    return graph


def test_no_import_cycle_in_the_whole_package():
    _assert_acyclic(_package_graph())


def test_the_core_layers_do_not_import_the_shell():
    """core, envs, planning and replay are below the trainers and the shell: none of their
    modules imports train, cli, sweeps, io or distributed at import time."""
    shell = ("qlearn.train", "qlearn.cli", "qlearn.sweeps", "qlearn.io", "qlearn.distributed")
    for module, deps in _package_graph().items():
        if module.startswith(("qlearn.core", "qlearn.envs", "qlearn.planning", "qlearn.replay")):
            bad = sorted(d for d in deps if d.startswith(shell))
            assert not bad, (module, bad)
