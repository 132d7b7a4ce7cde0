"""docs/architecture.md matches the code: the library's layers, its imports, no cycles.

Every module's imports are read with ``ast`` (lazy imports inside functions
included); the layer table is read from the page itself, so a unit added to the
library without a place in the table fails here.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LIBRARY = "swarm_relnav"
DOC = ROOT / "docs" / "architecture.md"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """Every dotted name a module imports, relative imports resolved (``from m import n``
    gives ``m.n``: a submodule ``n`` when there is one, else a name of ``m``)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.update(f"{module}.{alias.name}" for alias in node.names)
    return found


def _graph(top: str) -> dict[str, set[str]]:
    """Module -> the modules of the same tree it imports (a name resolved to the longest
    module it names: ``from pkg import f`` is an import of ``pkg``)."""
    paths = {_module_name(p): p for p in sorted((ROOT / top).rglob("*.py"))}
    graph: dict[str, set[str]] = {}
    for name, path in paths.items():
        targets = set()
        for imported in _imports(path):
            parts = imported.split(".")
            for n in range(len(parts), 0, -1):
                candidate = ".".join(parts[:n])
                if candidate in paths:
                    if candidate != name:
                        targets.add(candidate)
                    break
        graph[name] = targets
    return graph


def _unit(module: str) -> str | None:
    """The library unit a module belongs to: ``swarm_relnav.ekf.state`` -> ``ekf``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def _layers_from_doc() -> dict[str, int]:
    text = DOC.read_text()
    table = text.split("<!-- layers:", 1)[1]
    layers: dict[str, int] = {}
    for row in re.finditer(r"^\| (\d+) \| ([^|]+) \|", table, flags=re.MULTILINE):
        for unit in re.findall(r"`([a-z_]+)`", row.group(2)):
            layers[unit] = int(row.group(1))
    return layers


LIBRARY_GRAPH = _graph(LIBRARY)


def test_library_never_imports_agents():
    offenders = sorted(
        (_module_name(path), imported)
        for path in (ROOT / LIBRARY).rglob("*.py")
        for imported in _imports(path)
        if imported.split(".")[0] == "agents"
    )
    assert offenders == []


def test_every_library_unit_has_a_layer_in_the_doc():
    layers = _layers_from_doc()
    units = {_unit(m) for m in LIBRARY_GRAPH} - {None}
    assert units - set(layers) == set(), "units missing from docs/architecture.md's table"
    assert set(layers) - units == set(), "the table names units the library does not have"


def test_imports_run_down_the_layers():
    layers = _layers_from_doc()
    upward = sorted(
        (module, target)
        for module, targets in LIBRARY_GRAPH.items()
        for target in targets
        if _unit(module) is not None
        and _unit(target) is not None
        and _unit(module) != _unit(target)
        and layers[_unit(target)] >= layers[_unit(module)]
    )
    assert upward == []


def test_the_named_chains_run_down():
    """The house rules' chains, read in the doc's order: each unit below the next."""
    layers = _layers_from_doc()
    for chain in (["earth", "rotation", "ins", "ekf", "aiding"], ["wire", "bus"]):
        ranks = [layers[unit] for unit in chain]
        assert ranks == sorted(set(ranks)), chain


@pytest.mark.parametrize("top", [LIBRARY])
def test_no_import_cycles(top):
    graph = _graph(top)
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(module: str, stack: list[str]) -> None:
        state[module] = 1
        stack.append(module)
        for target in sorted(graph[module]):
            if state.get(target) == 1:
                cycles.append(stack[stack.index(target):] + [target])
            elif target not in state:
                visit(target, stack)
        stack.pop()
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [])
    assert cycles == []


def test_only_the_cli_imports_the_commands():
    graph = _graph("agents")
    importers = sorted(
        module
        for module, targets in graph.items()
        if not module.startswith("agents.commands")
        and any(t == "agents.commands" or t.startswith("agents.commands.") for t in targets)
    )
    assert importers == ["agents.cli"]
