"""The package's layers, read from the modules' top-level imports: no import cycle anywhere; the
core layers (core, envs, planning, replay) import no trainer or shell module; ``train/`` is one
subpackage per family beside the modules every family shares, which import no family; a
family imports another only where it is built on it (games on tabular); the two deep drivers
(the jitted one and the Gymnasium host loop) share ``deep.step`` and ``compile`` and neither
imports the trainer."""

from __future__ import annotations

import ast
from pathlib import Path

import qlearn

FAMILIES = ("tabular", "games", "deep", "marl")
SHARED = ("api", "compile", "contract", "run", "stats", "trainer")
BUILT_ON = {"games": {"tabular"}}  # a family -> the families it builds on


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


def _package_graph(lazy: bool = False) -> dict[str, set[str]]:
    """Every qlearn module's top-level imports of other qlearn modules (a function's own imports,
    the lazy ones, are edges only with ``lazy``; a submodule's import of its own package is not)."""
    root = Path(qlearn.__file__).parent
    modules = {}
    for path in root.rglob("*.py"):
        parts = ("qlearn",) + path.relative_to(root).with_suffix("").parts
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph = {}
    for name, path in modules.items():
        deps = set()
        tree = ast.parse(path.read_text())
        for node in (ast.walk(tree) if lazy else tree.body):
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


def test_train_is_one_subpackage_per_family_beside_the_shared_modules():
    train = Path(qlearn.__file__).parent / "train"
    assert sorted(p.stem for p in train.glob("*.py") if p.stem != "__init__") == sorted(SHARED)
    assert sorted(p.name for p in train.iterdir() if p.is_dir() and (p / "__init__.py").exists()) == sorted(FAMILIES)


def test_the_shared_modules_import_no_family_and_families_only_what_they_build_on():
    graph = _package_graph(lazy=True)
    for module, deps in graph.items():
        parts = module.split(".")
        if parts[:2] != ["qlearn", "train"] or len(parts) < 3:
            continue
        families = {d.split(".")[2] for d in deps if d.startswith("qlearn.train.") and d.split(".")[2] in FAMILIES}
        own = parts[2] if parts[2] in FAMILIES else None
        allowed = set() if own is None else {own} | BUILT_ON.get(own, set())
        assert families <= allowed, (module, sorted(families - allowed))


def test_the_deep_drivers_do_not_import_the_trainer():
    graph = _package_graph()
    for module in ("host", "driver", "step"):
        assert "qlearn.train.deep.trainer" not in graph[f"qlearn.train.deep.{module}"], module
    for module in ("host", "driver"):
        assert {"qlearn.train.deep.step", "qlearn.train.compile"} <= graph[f"qlearn.train.deep.{module}"], module
