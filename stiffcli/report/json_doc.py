"""The one JSON document ``estimate --json`` and ``compare --json`` print on standard output for
scripts (schema in docs/cli.md): ``{"version": 1, "command": ..., "logs": [...], "warnings": [...]}``.

Each log's entry is made as soon as that log is done, so a command keeps only these small tables,
not the logs' traces."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stiffcli.report.estimate_files import summary_json

if TYPE_CHECKING:
    from stiffcli.app.compare import Comparison, LogComparison
    from stiffcli.app.estimate import EstimateResult

__all__ = ["SCHEMA_VERSION", "comparison_document", "comparison_entry", "dumps", "estimate_document", "estimate_entry"]

SCHEMA_VERSION = 1


def estimate_entry(result: EstimateResult, output: Path, files: list[str], warnings: list[str]) -> dict[str, Any]:
    """One log of ``estimate``: the log, its output folder and the files in it, its summary.json
    and the warnings the command said of it."""
    return {
        "log": str(result.path),
        "output": str(output),
        "files": files,
        "summary": summary_json(result),
        "warnings": warnings,
    }


def estimate_document(entries: list[dict[str, Any]]) -> dict[str, Any]:
    """``estimate --json``: every log's entry, in the order given, and all their warnings."""
    warnings = [w for entry in entries for w in entry["warnings"]]
    return {"version": SCHEMA_VERSION, "command": "estimate", "logs": entries, "warnings": warnings}


def comparison_entry(lc: LogComparison) -> dict[str, Any]:
    """One log (one axis of it) of ``compare``, as in its summary.json."""
    return {
        "log": lc.label,
        "path": str(lc.path),
        "metrics": lc.metrics,
        "unavailable": lc.unavailable,
        "notes": lc.notes,
        "tracking": lc.tracking,
    }


def comparison_document(
    comp: Comparison, entries: list[dict[str, Any]], output: Path, files: list[str]
) -> dict[str, Any]:
    """``compare --json``: the estimators, every log's entry, the logs left out (also as warnings),
    and the output folder with the files written into it."""
    return {
        "version": SCHEMA_VERSION,
        "command": "compare",
        "estimators": list(comp.estimators),
        "baseline": comp.baseline,
        "output": str(output),
        "files": files,
        "logs": entries,
        "skipped": dict(comp.skipped),
        "warnings": [f"left out {path}: {why}" for path, why in comp.skipped.items()],
    }


def dumps(document: dict[str, Any]) -> str:
    """The document as strict JSON (no NaN: missing values are null), indented for people too."""
    return json.dumps(document, indent=2, allow_nan=False, default=_plain)


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")
