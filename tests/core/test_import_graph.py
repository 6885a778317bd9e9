"""The package's import graph keeps its layers (docs/design.md §1.4): ``tracking/`` imports nothing of
``train/``, ``data/`` has no import cycle, and the one learning step imports no framework.

The graph is read from the sources with ``ast`` (every ``import`` and ``from ... import`` of every module,
those inside functions included: a deferred import is still a dependency), not from what happens to be
imported at run time."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import evdepth

PACKAGE = Path(evdepth.__file__).parent


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(("evdepth", *parts))


def _imports(path: Path) -> set[str]:
    """The evdepth modules ``path`` imports (a ``from pkg import name`` of a submodule counts as it)."""
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            found.add(base)
            found |= {f"{base}.{alias.name}" for alias in node.names}
    return {name for name in found if name.startswith("evdepth")}


def _graph(subpackage: str) -> dict[str, set[str]]:
    """Module -> the evdepth modules it imports, for every module under ``evdepth.<subpackage>``."""
    files = sorted((PACKAGE / subpackage.replace(".", "/")).rglob("*.py"))
    return {_module_name(f): _imports(f) for f in files}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle among the modules of ``graph`` (a path back to its start), None if there is none."""
    done: set[str] = set()

    def visit(module: str, path: list[str]) -> list[str] | None:
        if module in path:
            return [*path[path.index(module) :], module]
        if module in done:
            return None
        for target in sorted(graph[module]):
            if target in graph and target != module:
                found = visit(target, [*path, module])
                if found:
                    return found
        done.add(module)
        return None

    for start in sorted(graph):
        found = visit(start, [])
        if found:
            return found
    return None


def test_tracking_imports_nothing_of_train():
    upward = {
        m: sorted(t for t in ts if t.startswith("evdepth.train")) for m, ts in _graph("tracking").items()
    }
    assert not any(upward.values()), {m: ts for m, ts in upward.items() if ts}


def test_data_has_no_import_cycle():
    graph = _graph("data")
    assert "evdepth.data.store" in graph and "evdepth.data.converted" in graph
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))


def test_the_cycle_finder_finds_a_cycle():
    graph = {"a": {"b"}, "b": {"c", "x"}, "c": {"a"}, "d": {"a"}}
    assert _cycle(graph) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_the_learning_step_and_the_dataset_store_import_no_framework():
    """A machine with only PyTorch runs the benchmarks' learning step and reads the dataset store."""
    code = (
        "import sys; import evdepth.train.step, evdepth.data.cache, evdepth.bench.pipeline; "
        "print(sorted(m for m in ('lightning', 'hydra', 'mlflow') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
