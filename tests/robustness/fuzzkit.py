"""Helpers of the robustness tests: the settings profiles and paths (the command line: tests.cli_helpers)."""

from __future__ import annotations

from pathlib import Path

from hypothesis import settings

ROBUST = settings.get_profile("robustness")
ROBUST_FILES = settings.get_profile("robustness-files")

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / "sample_logs"


def tree_digest(root: Path) -> dict[str, str]:
    """Relative path -> sha256 of every file under ``root`` (of a results-store part, of its rows
    without the run's id and time: ``tests.golden.commands.file_digest``)."""
    from tests.golden.commands import file_digest

    return {str(p.relative_to(root)): file_digest(p) for p in sorted(root.rglob("*")) if p.is_file()}
