"""Helpers of the robustness tests: the settings profiles, paths, and running the CLI."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
from hypothesis import settings

from stiffcli.estimators.anne import AnneModel, AnneNetwork

ROBUST = settings.get_profile("robustness")
ROBUST_FILES = settings.get_profile("robustness-files")
ROBUST_KNOWN_BUGS = settings.get_profile("robustness-known-bugs")

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / "sample_logs"


def tree_digest(root: Path) -> dict[str, str]:
    """Relative path -> sha256 of every file under ``root``."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def tiny_anne_model(
    seed: int = 0, k_t: tuple[float, ...] = (400.0, 800.0, 1600.0), lags: int = 4, hidden: int = 3, stride: int = 2
) -> AnneModel:
    """A bank of small networks with seeded random weights (the shapes of a trained model)."""
    rng = np.random.default_rng(seed)
    nets = tuple(
        AnneNetwork(
            k_t=k,
            W1=rng.normal(size=(hidden, 2 * lags)),
            b1=rng.normal(size=hidden),
            W2=rng.normal(size=hidden),
            b2=float(rng.normal()),
            x_mean=rng.normal(size=2 * lags),
            x_std=1 + rng.random(2 * lags),
            y_mean=700.0,
            y_std=200.0,
        )
        for k in k_t
    )
    return AnneModel(
        networks=nets, lags_y=lags, lags_u=lags, representation="diff", stride=stride, k_s_range=(100.0, 2000.0)
    )
