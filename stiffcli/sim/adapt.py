"""Online adaptation of the nominal stiffness K_sn from an estimator (thesis sec. 3.2.3, Fig. 6.11).

The estimator runs inside the loop on what the controller sees at each sample k: the measured
force y_k, the command u_k, the input force f_k, the active state p_hat_k and the K_sn in use.
Every ``period`` seconds the controller is retuned to

    K_new = clip(K_sn + gain (K_hat_k - K_sn), low, high)

(a first-order filter of the estimate, sampled every period; gain 1 takes the estimate as it is),
snapped to ``grid`` when one is given, and only when |K_new - K_sn| > deadband K_sn. Retuning
recomputes L_r, L_1, Phi_sn, Phi_n and so the Kalman gains; the AOB keeps its state and covariance
(``ForceController.retune``), and the new design acts from sample k + 1.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from stiffcli.errors import ConfigError
from stiffcli.estimators.coba import Coba
from stiffcli.sim.inputs import STIFFNESS_LIMIT, TIME_LIMIT, bounded

__all__ = ["AdaptRule", "Adapter", "OnlineEstimator"]


class OnlineEstimator(Protocol):
    name: str

    def reset(self) -> None: ...

    def step(self, sample: Mapping[str, float]) -> float: ...


@dataclass(frozen=True)
class AdaptRule:
    """How K_sn follows the estimate.

    Attributes:
        estimator: name of the estimator that drives the adaptation (coba, coba-window, asba, anne).
        period: time between updates [s].
        gain: fraction of the step towards the estimate taken at each update, in (0, 1].
        deadband: relative change of K_sn below which the controller is not retuned.
        low, high: bounds of K_sn [N/m].
        start: no update before this time [s].
        grid: stiffnesses K_sn may take (the nearest is used); empty for any value.
    """

    estimator: str = Coba.name
    period: float = 0.012
    gain: float = 1.0
    deadband: float = 0.02
    low: float = 50.0
    high: float = 20000.0
    start: float = 0.0
    grid: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period) and self.period > 0):
            raise ConfigError(f"adapt period must be a positive duration [s], got {self.period!r}")
        if not (math.isfinite(self.gain) and 0 < self.gain <= 1):
            raise ConfigError(f"adapt gain must be in (0, 1], got {self.gain!r}")
        if not (math.isfinite(self.deadband) and self.deadband >= 0):
            raise ConfigError(f"adapt deadband must be a non-negative fraction, got {self.deadband!r}")
        if not (math.isfinite(self.low) and math.isfinite(self.high) and 0 < self.low < self.high):
            raise ConfigError(f"adapt bounds must satisfy 0 < low < high, got {self.low!r}, {self.high!r}")
        if not math.isfinite(self.start):
            raise ConfigError(f"adapt start must be a time [s], got {self.start!r}")
        grid = tuple(float(v) for v in self.grid)
        if not all(math.isfinite(v) and v > 0 for v in grid):
            raise ConfigError("adapt grid values must be positive stiffnesses")
        bounded("adapt period", self.period, 0.0, TIME_LIMIT, "s", open_low=True)
        bounded("adapt start", self.start, -TIME_LIMIT, TIME_LIMIT, "s")
        bounded("adapt high", self.high, 0.0, STIFFNESS_LIMIT, "N/m", open_low=True)
        for value in grid:
            bounded("an adapt grid value", value, 0.0, STIFFNESS_LIMIT, "N/m", open_low=True)
        object.__setattr__(self, "grid", tuple(sorted(grid)))


class Adapter:
    """Applies an AdaptRule: ``update(k, t_k, K_hat, K_sn)`` returns the K_sn to use from k + 1."""

    def __init__(self, rule: AdaptRule, ts: float) -> None:
        self.rule = rule
        self.every = max(1, int(round(rule.period / ts)))
        self._grid = np.asarray(rule.grid)

    def update(self, k: int, t_k: float, K_hat: float, K_sn: float) -> float:
        rule = self.rule
        if k == 0 or k % self.every or t_k < rule.start - 1e-12 or not math.isfinite(K_hat):
            return K_sn
        K_new = min(max(K_sn + rule.gain * (K_hat - K_sn), rule.low), rule.high)
        if self._grid.size:
            K_new = float(self._grid[int(np.argmin(np.abs(self._grid - K_new)))])
        if abs(K_new - K_sn) <= rule.deadband * K_sn:
            return K_sn
        return K_new
