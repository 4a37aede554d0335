"""stiffcli.io is the bottom layer: it imports only stiffcli.errors, stiffcli (its version) and itself."""

from __future__ import annotations

import ast
from pathlib import Path

import stiffcli.io

ALLOWED = ("stiffcli.io", "stiffcli.errors")


def _stiffcli_imports(path: Path) -> list[str]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names if a.name.split(".")[0] == "stiffcli"]
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "stiffcli":
            out += [node.module] if node.module != "stiffcli" else [f"stiffcli.{a.name}" for a in node.names]
    return out


def test_io_imports_nothing_above_it():
    root = Path(stiffcli.io.__file__).parent
    bad = {
        str(p.relative_to(root)): name
        for p in sorted(root.rglob("*.py"))
        for name in _stiffcli_imports(p)
        if name != "stiffcli.__version__" and not any(name == a or name.startswith(a + ".") for a in ALLOWED)
    }
    assert bad == {}


def test_io_has_no_function_longer_than_60_lines():
    root = Path(stiffcli.io.__file__).parent
    long = {
        f"{p.relative_to(root)}:{node.name}": node.end_lineno - node.lineno + 1
        for p in sorted(root.rglob("*.py"))
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8")))
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and node.end_lineno - node.lineno + 1 > 60
    }
    assert long == {}


def test_the_facade_names_what_it_exports():
    for name in stiffcli.io.__all__:
        assert hasattr(stiffcli.io, name), name
    assert {"read_log", "read_log_axes", "open_message_log", "find_logs", "LogOptions", "MessageLog"} <= set(
        stiffcli.io.__all__
    )


def test_config_keeps_the_moved_names():
    import stiffcli.config as config

    assert config.LogOptions is stiffcli.io.LogOptions
    assert config.CANONICAL_SIGNALS is stiffcli.io.CANONICAL_SIGNALS
    assert config.AXES is stiffcli.io.AXES
