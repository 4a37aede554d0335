"""The house rules of docs/architecture.md, read from the package's source with ``ast``: imports go
one way, down the layers, and no module imports itself back through others; no function is longer
than 60 lines; no module takes another's private names; each estimator is named in one module."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "stiffcli"

# lowest first; a module may import from its own layer and the ones before it (docs/architecture.md)
LAYERS = ("errors", "model", "estimators", "io", "config", "analysis", "sim", "anne", "app", "report", "cli")


def _module(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """The stiffcli modules ``path`` imports, at the top or inside functions."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = _module(path) if path.name == "__init__.py" else _module(path).rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] == "stiffcli")
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + [base]).rstrip(".")
            if base.split(".")[0] != "stiffcli":
                continue
            for alias in node.names:  # ``from stiffcli.io import csv`` may name a module
                out.add(f"{base}.{alias.name}" if _exists(f"{base}.{alias.name}") else base)
    return out


def _exists(module: str) -> bool:
    rel = Path(*module.split(".")[1:])
    return (PACKAGE / rel).with_suffix(".py").is_file() or (PACKAGE / rel / "__init__.py").is_file()


GRAPH = {_module(p): _imports(p) for p in sorted(PACKAGE.rglob("*.py"))}


def _layer(module: str) -> int:
    """The layer of a module: that of its first package below stiffcli (the root and __main__ are
    the lowest and the highest)."""
    parts = module.split(".")
    if len(parts) == 1:
        return 0  # stiffcli itself: the version
    top = parts[1]
    if top == "__main__":
        return len(LAYERS) - 1
    assert top in LAYERS, f"{module}: package {top!r} is in no layer of LAYERS (docs/architecture.md)"
    return LAYERS.index(top)


def test_every_module_is_in_a_layer():
    for module in GRAPH:
        _layer(module)


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_imports_go_down_the_layers(module):
    upward = [m for m in sorted(GRAPH[module]) if _layer(m) > _layer(module)]
    assert not upward, f"{module} ({LAYERS[_layer(module)]}) imports from higher layers: {upward}"


def _cycle_from(start: str) -> list[str] | None:
    """A path start -> ... -> start through the import graph, if there is one."""
    stack, seen = [(start, [start])], set()
    while stack:
        node, path = stack.pop()
        for nxt in GRAPH.get(node, ()):
            if nxt == start:
                return path + [start]
            if nxt not in seen and nxt in GRAPH:
                seen.add(nxt)
                stack.append((nxt, path + [nxt]))
    return None


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_no_import_circle(module):
    cycle = _cycle_from(module)
    assert cycle is None, "import circle: " + " -> ".join(cycle)


def test_the_checks_see_a_circle_and_an_upward_import():
    """The graph is read right: the CLI imports the application, and a circle is found when made."""
    assert "stiffcli.app.estimate" in GRAPH["stiffcli.cli.estimate"]
    assert _layer("stiffcli.cli.estimate") > _layer("stiffcli.app.estimate") > _layer("stiffcli.io")
    GRAPH["stiffcli.errors"].add("stiffcli.model.params")  # params imports errors: a circle
    try:
        assert _cycle_from("stiffcli.errors") is not None
    finally:
        GRAPH["stiffcli.errors"].discard("stiffcli.model.params")


def _string_constants(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    return {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)}


def test_each_estimator_is_named_in_one_module():
    """An estimator's name is a string in its own module only; everything else (the CLI's choices,
    config tables, colours, defaults) takes it from the registry or the class."""
    from stiffcli.estimators.registry import ESTIMATORS

    constants = {p: _string_constants(p) for p in PACKAGE.rglob("*.py")}
    for name, spec in ESTIMATORS.items():
        where = sorted(str(p.relative_to(PACKAGE)) for p, found in constants.items() if name in found)
        own = str(Path(sys.modules[spec.cls.__module__].__file__).resolve().relative_to(PACKAGE))
        assert where == [own], f"{name!r} is written in {where}, not only in {own}"


# --- the shape of the code ------------------------------------------------------------------------

MAX_LINES = 60  # from the def line to the function's last line, docstring included


def _sources() -> list[tuple[str, ast.Module]]:
    return [
        (path.relative_to(PACKAGE).as_posix(), ast.parse(path.read_text(encoding="utf-8"), filename=str(path)))
        for path in sorted(PACKAGE.rglob("*.py"))
    ]


def _long_functions(files: list[tuple[str, ast.Module]]) -> list[str]:
    return [
        f"stiffcli/{name}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)"
        for name, tree in files
        for node in ast.walk(tree)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        and node.end_lineno is not None
        and node.end_lineno - node.lineno + 1 > MAX_LINES
    ]


def test_the_checks_see_every_module_and_measure_from_the_def_line():
    files = dict(_sources())
    assert {"estimators/coba.py", "cli/estimate.py", "__init__.py"} <= set(files)
    tree = ast.parse("@decorator\ndef f():\n" + '    """doc"""\n' + "    x = 1\n" * (MAX_LINES - 2))
    assert _long_functions([("x.py", tree)]) == []
    tree = ast.parse("def f():\n" + '    """doc"""\n' + "    x = 1\n" * (MAX_LINES - 1))
    assert _long_functions([("x.py", tree)]) == [f"stiffcli/x.py:1 f ({MAX_LINES + 1} lines)"]


def test_no_function_is_longer_than_60_lines():
    offenders = _long_functions(_sources())
    assert not offenders, "split these functions by what they do:\n" + "\n".join(offenders)


def test_no_module_imports_another_modules_private_names():
    """A helper two modules share is public in a module both import (e.g. estimators.recursions)."""
    offenders = [
        f"stiffcli/{name}:{node.lineno} imports {alias.name} from {node.module}"
        for name, tree in _sources()
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("stiffcli")
        for alias in node.names
        if alias.name.startswith("_") and not alias.name.startswith("__")
    ]
    assert not offenders, "\n".join(offenders)
