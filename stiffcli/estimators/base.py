"""The estimator protocol: ``reset()``, ``step(sample)`` and a vectorised ``run(signals)``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from stiffcli.errors import UnavailableSignalError

__all__ = ["Estimator", "EstimatorTrace", "require_signals"]


@dataclass(frozen=True)
class EstimatorTrace:
    """What an estimator produces over a log.

    Attributes:
        name: estimator name, used as the column name in estimates.csv.
        estimate: stiffness estimate per sample [N/m], shape (N,).
        extra: further per-sample columns, written as ``<name>.<key>`` (e.g. ``coba.quality``).
    """

    name: str
    estimate: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)


class Estimator(Protocol):
    """An online stiffness estimator.

    ``run(signals)`` must equal ``[step(sample_k) for k]`` after ``reset()``: a test checks it.
    """

    name: str
    required_signals: tuple[str, ...]

    def reset(self) -> None: ...

    def step(self, sample: Mapping[str, float]) -> float: ...

    def run(self, signals: Mapping[str, np.ndarray]) -> EstimatorTrace: ...


def require_signals(signals: Mapping[str, np.ndarray], names: tuple[str, ...], who: str) -> None:
    """Raise UnavailableSignalError (a MissingSignalError) naming the first signal of ``names`` that
    ``signals`` lacks."""
    for name in names:
        if name not in signals:
            have = ", ".join(sorted(signals)) or "none"
            raise UnavailableSignalError(
                f"{who} needs the signal {name!r}, which the log does not have (it has: {have}); "
                f'map it with [signals] {name} = "COLUMN" in the config or --signal {name}=COLUMN'
            )
