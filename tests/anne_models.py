"""ANNE network banks with seeded random weights, for tests that need a model but not a trained one."""

from __future__ import annotations

import numpy as np

from stiffcli.estimators.anne import AnneModel, AnneNetwork


def tiny_anne_model(
    seed: int = 0,
    k_t: tuple[float, ...] = (400.0, 800.0, 1600.0),
    lags: int = 4,
    hidden: int = 3,
    stride: int = 2,
    k_s_range: tuple[float, float] = (100.0, 2000.0),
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
    return AnneModel(networks=nets, lags_y=lags, lags_u=lags, representation="diff", stride=stride, k_s_range=k_s_range)
