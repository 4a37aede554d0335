"""Rules for the shape of the package's code, checked on its source with ``ast``."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "stiffcli"
MAX_LINES = 60  # from the def line to the function's last line, docstring included

# Files being restructured in other branches (and all of io/); their long functions are split
# there. Checked apart (below) so that a long function anywhere else fails at once.
RESTRUCTURED_ELSEWHERE = frozenset(
    {
        "io/",
        "cli.py",
        "config.py",
        "pipeline.py",
        "report/compare.py",
        "report/metrics.py",
        "report/summary.py",
    }
)


def _elsewhere(name: str) -> bool:
    return name in RESTRUCTURED_ELSEWHERE or any(name.startswith(d) for d in RESTRUCTURED_ELSEWHERE if d.endswith("/"))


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
    assert {"estimators/coba.py", "cli.py", "__init__.py"} <= set(files)
    tree = ast.parse("@decorator\ndef f():\n" + '    """doc"""\n' + "    x = 1\n" * (MAX_LINES - 2))
    assert _long_functions([("x.py", tree)]) == []
    tree = ast.parse("def f():\n" + '    """doc"""\n' + "    x = 1\n" * (MAX_LINES - 1))
    assert _long_functions([("x.py", tree)]) == [f"stiffcli/x.py:1 f ({MAX_LINES + 1} lines)"]


def test_no_function_is_longer_than_60_lines():
    offenders = _long_functions([(n, t) for n, t in _sources() if not _elsewhere(n)])
    assert not offenders, "split these functions by what they do:\n" + "\n".join(offenders)


@pytest.mark.xfail(strict=False, reason="the files being restructured elsewhere still have functions over 60 lines")
def test_no_function_is_longer_than_60_lines_in_the_files_restructured_elsewhere():
    offenders = _long_functions([(n, t) for n, t in _sources() if _elsewhere(n)])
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
