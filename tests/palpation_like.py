"""Logs with the traits of a real palpation recording, made with numpy (seeded): a tool pressing a
soft phantom in a sinusoid while it slides over it, recorded at about 66 Hz on irregular stamps.

Traits (docs/logs.md, "Bringing your own recording"): periods of 14-20 ms and gaps up to 80 ms; the
surface X_0 drifting under the tool as it slides; force F = K (X - X_0) + noise in contact, noise
alone off it; optionally starting pressed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PalpationLog", "irregular_stamps", "least_squares_slope", "palpation_log"]


@dataclass(frozen=True)
class PalpationLog:
    """t [s], force F [N], position X [m] along the contact normal, and the true stiffness K [N/m]."""

    t: np.ndarray
    force: np.ndarray
    position: np.ndarray
    stiffness: float

    def signals(self) -> dict[str, np.ndarray]:
        return {"force": self.force, "position": self.position, "t": self.t}


def irregular_stamps(rng: np.random.Generator, duration: float, *, period: float = 0.015) -> np.ndarray:
    """Stamps of a ~66 Hz recorder: most periods 14-16 ms, some 17-20 ms, 2 % gaps of 30-80 ms
    (``period`` scales them all, for the same log at another rate)."""
    n = int(duration / (period * 14 / 15)) + 2
    dt = rng.uniform(14.0, 16.0, n)
    slow = rng.random(n) < 0.08
    dt[slow] = rng.uniform(17.0, 20.0, int(slow.sum()))
    gaps = rng.random(n) < 0.02
    dt[gaps] = rng.uniform(30.0, 80.0, int(gaps.sum()))
    t = np.concatenate([[0.0], np.cumsum(dt * period / 15.0)])
    return t[t <= duration]


def palpation_log(
    seed: int,
    *,
    duration: float = 60.0,
    stiffness: float = 480.0,
    mean_depth: float = 2.5e-3,
    amplitude: float = 2.0e-3,
    press_hz: float = 0.8,
    drift: float = 3e-3,
    drift_hz: float = 0.05,
    force_noise: float = 0.05,
    position_noise: float = 1e-5,
    period: float = 0.015,
) -> PalpationLog:
    """A pressing depth ``mean_depth + amplitude sin(2 pi press_hz t)`` [m] below a surface that
    drifts by ``drift`` [m] at ``drift_hz`` as the tool slides; force F = K (X - X_0) in contact
    (negative: pressing towards -X), zero off it, plus noise. Starts pressed when the depth at
    t = 0 is positive."""
    rng = np.random.default_rng(seed)
    t = irregular_stamps(rng, duration, period=period)
    surface = drift * np.sin(2 * np.pi * drift_hz * t + rng.uniform(0, 2 * np.pi))
    depth = mean_depth + amplitude * np.sin(2 * np.pi * press_hz * t + rng.uniform(0, 2 * np.pi))
    X = surface - depth + rng.standard_normal(t.size) * position_noise
    F = stiffness * np.minimum(X - surface, 0.0) + rng.standard_normal(t.size) * force_noise
    return PalpationLog(t, F, X, stiffness)


def least_squares_slope(
    log: PalpationLog, *, threshold: float = 0.5, stretch: float = 2.0, min_samples: int = 10
) -> float:
    """What a user measures by hand [N/m]: the median, over the stretches with |F| > ``threshold``
    (cut into pieces of at most ``stretch`` [s], over which the surface hardly moves) of at least
    ``min_samples``, of the least-squares line F = a X + b fitted to each."""
    contact = np.abs(log.force) > threshold
    edges = np.flatnonzero(np.diff(np.concatenate([[0], contact.astype(int), [0]])))
    slopes = []
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        piece = (log.t[a:b] - log.t[a]) // stretch
        for k in np.unique(piece):
            rows = np.flatnonzero(piece == k) + a
            if rows.size >= min_samples:
                slopes.append(np.polyfit(log.position[rows], log.force[rows], 1)[0])
    return float(np.median(slopes))
