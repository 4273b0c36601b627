"""The import graph of the project's code: no circle anywhere (inside a layer or between layers, a
deferred import counted as any other), the pipeline's groups one-way, and Hydra's config objects
confined to the orchestrator and the config group."""

from __future__ import annotations

import ast
from pathlib import Path

from helpers import ROOT

PACKAGES = ("methods", "plants", "pipeline", "hydra_plugins")
#: The pipeline's groups from the bottom up: each may import only those below it.
PIPELINE_GROUPS = ("pipeline.data", "pipeline.config", "pipeline.stages", "pipeline.record", "pipeline.tracking",
                   "pipeline.tools", "pipeline")


def _module(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _files() -> dict[str, Path]:
    return {_module(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def import_graph() -> dict[str, set[str]]:
    """Module → the project's modules it imports, at the top, inside a function or for type checking.

    ``from a.b import c`` is an edge to ``a.b.c`` when that is a module, else to ``a.b``; importing a
    module of another package also runs that package's ``__init__``, which is an edge too.
    """
    files = _files()
    graph: dict[str, set[str]] = {m: set() for m in files}
    for module, path in files.items():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in files else base for a in node.names]
            for target in targets:
                while target and target not in files:
                    target = target.rpartition(".")[0]
                if not target or target == module:
                    continue
                graph[module].add(target)
                parent = target.rpartition(".")[0]
                while parent:  # the packages the import passes through, outside the importer's own
                    if parent in files and not module.startswith(parent + ".") and parent != module:
                        graph[module].add(parent)
                    parent = parent.rpartition(".")[0]
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_graph_sees_deferred_and_package_imports():
    graph = import_graph()
    assert "methods.predict" in graph["methods.base"]  # (imported inside Method.predict)
    assert "methods.vtiger" in graph["methods.predict.virtual"]  # (the package face runs first)
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_circle():
    found = circles(import_graph())
    assert not found, "import circles: " + "; ".join(" ↔ ".join(c) for c in found)


def _group(module: str) -> str | None:
    return next((g for g in PIPELINE_GROUPS if module == g or module.startswith(g + ".")), None)


def test_pipeline_groups_import_one_way():
    """data ← config ← stages ← record ← tracking ← tools ← the orchestrator."""
    rank = {g: i for i, g in enumerate(PIPELINE_GROUPS)}
    wrong = []
    for module, targets in import_graph().items():
        here = _group(module)
        if here is None:
            continue
        for target in targets:
            there = _group(target)
            if there is not None and there != here and rank[there] > rank[here]:
                wrong.append(f"{module} -> {target}")
    assert not wrong, wrong


def test_layers_import_downwards_only():
    """methods.core imports no other part; methods no plant or pipeline; plants no pipeline."""
    below = {"methods.core": ("methods.core",), "methods": ("methods",), "plants": ("methods.core", "plants")}
    graph, files = import_graph(), _files()
    # (a package's __init__ that imports nothing brings nothing)
    faces = {m for m, targets in graph.items() if not targets and files[m].name == "__init__.py"}
    wrong = []
    for module, targets in graph.items():
        layer = next((k for k in below if module == k or module.startswith(k + ".")), None)
        if layer is None:
            continue
        wrong += [f"{module} -> {t}" for t in targets - faces
                  if not any(t == a or t.startswith(a + ".") for a in below[layer])]
    assert not wrong, wrong


#: Where Hydra's config objects may be read: the config group, the orchestrator, and Hydra's own hooks
#: (the callback Hydra hands its config, the Ray launcher plugin's job configs).
HYDRA_READERS = ("pipeline/config/", "pipeline/job.py", "pipeline/__main__.py", "pipeline/tracking/callbacks.py",
                 "pipeline/tracking/launchers.py")


def _external_imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and not node.level:
            found.add(node.module or "")
    return found


def test_no_hydra_config_below_the_orchestrator():
    """Nothing below the orchestrator imports omegaconf or Hydra, or names a DictConfig."""
    wrong = []
    for pkg in ("methods", "plants", "pipeline"):
        for path in (ROOT / pkg).rglob("*.py"):
            rel = str(path.relative_to(ROOT))
            if rel.startswith(HYDRA_READERS):
                continue
            used = {m for m in _external_imports(path) if m.split(".")[0] in ("omegaconf", "hydra")}
            if used or "DictConfig" in path.read_text():
                wrong.append(f"{rel}: {sorted(used) or 'DictConfig'}")
    assert not wrong, wrong
