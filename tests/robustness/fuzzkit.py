"""Helpers of the robustness tests: the settings profiles and paths (the command line: tests.cli_helpers)."""

from __future__ import annotations

import hashlib
from pathlib import Path

from hypothesis import settings

ROBUST = settings.get_profile("robustness")
ROBUST_FILES = settings.get_profile("robustness-files")

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / "sample_logs"


def tree_digest(root: Path) -> dict[str, str]:
    """Relative path -> sha256 of every file under ``root``."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }
