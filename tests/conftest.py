"""Keep the tests' caches out of the user's home.

tests/ is a package: pytest imports each test module by its package path from the repository root
(``tests.io.test_csv``), so the package and the shared helpers (``from tests.cli_helpers import
invoke``) import without installing anything."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(autouse=True, scope="session")
def _private_cache(tmp_path_factory):
    """ASBA caches its curve bank under $XDG_CACHE_HOME: keep the tests' copies out of the user's home."""
    old = os.environ.get("XDG_CACHE_HOME")
    os.environ["XDG_CACHE_HOME"] = str(tmp_path_factory.mktemp("cache"))
    yield
    if old is None:
        os.environ.pop("XDG_CACHE_HOME", None)
    else:
        os.environ["XDG_CACHE_HOME"] = old
