"""Shared set-up of the property-based and fuzz tests.

One hypothesis settings profile, ``robustness``, used by every test here through ``ROBUST``:
derandomized (the same examples on every run, so a failure reproduces and a strict xfail stays
stable), a bounded number of examples per test so the folder runs in CI in bounded time, and no
deadline (the first examples of a test pay for imports and ASBA's curve bank, which says nothing
about the code under test). ``robustness-files`` suppresses ``too_slow`` for strategies that build
whole logs or TOML files, where generating a few kilobytes of data is the point of the test.
The profiles are applied per test (``fuzzkit.ROBUST``), not loaded globally, so the rest of the
suite keeps hypothesis' own defaults.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, settings

from stiffcli.estimators.anne import AnneModel, AnneNetwork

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
# tests that document known bugs with a strict xfail: no shrinking (it would spend the time budget
# minimising a failure that is expected); drop this profile to get a minimal example when fixing
settings.register_profile(
    "robustness-known-bugs",
    settings.get_profile("robustness"),
    phases=(Phase.explicit, Phase.reuse, Phase.generate),
)


def tiny_anne_model(seed: int = 0, k_t: tuple[float, ...] = (400.0, 800.0, 1600.0), lags: int = 4) -> AnneModel:
    """A bank of three small networks with seeded random weights (the shapes of a trained model)."""
    rng = np.random.default_rng(seed)
    nets = tuple(
        AnneNetwork(
            k_t=k,
            W1=rng.normal(size=(3, 2 * lags)),
            b1=rng.normal(size=3),
            W2=rng.normal(size=3),
            b2=float(rng.normal()),
            x_mean=rng.normal(size=2 * lags),
            x_std=1 + rng.random(2 * lags),
            y_mean=700.0,
            y_std=200.0,
        )
        for k in k_t
    )
    return AnneModel(
        networks=nets, lags_y=lags, lags_u=lags, representation="diff", stride=2, k_s_range=(100.0, 2000.0)
    )


@pytest.fixture(scope="session")
def anne_model_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("anne") / "tiny.pt"
    tiny_anne_model().save(path)
    return path
