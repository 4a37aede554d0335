"""Shared set-up of the property-based and fuzz tests.

One hypothesis settings profile, ``robustness``, used by every test here through ``ROBUST``:
derandomized (the same examples on every run of the same tests, so a failure reproduces; but
hypothesis also draws constants from every local module loaded so far, so the examples of a test
can change with the tests run before it: an input found that way is added with ``@example``), a
bounded number of examples per test so the folder runs in CI in bounded time, and no
deadline (the first examples of a test pay for imports and ASBA's curve bank, which says nothing
about the code under test). ``robustness-files`` suppresses ``too_slow`` for strategies that build
whole logs or TOML files, where generating a few kilobytes of data is the point of the test.
The profiles are applied per test (``fuzzkit.ROBUST``), not loaded globally, so the rest of the
suite keeps hypothesis' own defaults.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "robustness",
    derandomize=True,
    max_examples=40,
    deadline=None,
    print_blob=True,
    database=None,  # derandomized: a database would only replay what the seed already gives
)
# strategies that assemble whole files: generating them is slower than hypothesis' default budget
settings.register_profile(
    "robustness-files",
    settings.get_profile("robustness"),
    max_examples=25,
    suppress_health_check=[HealthCheck.too_slow],
)


@pytest.fixture(scope="session")
def anne_model_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("anne") / "tiny.pt"
    from tests.anne_models import tiny_anne_model

    tiny_anne_model().save(path)
    return path
