"""Force-and-position logs of a tool pressing a spring surface, written with numpy: a log that
starts pressed, one that starts in free space, and one with the reaction sign."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["press_log", "press_signals"]


def press_signals(
    *,
    k: float = 500.0,
    sign: float = 1.0,
    start_pressed: bool = True,
    ts: float = 0.0012,
    duration: float = 6.0,
    bias: float = 0.0,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """t [s], force [N] and position [m] of a 0.5 Hz press between 2 mm above the surface (at 0)
    and 8 mm into it, starting at its deepest (``start_pressed``) or its highest point. The force
    is ``sign * k * min(x, 0)`` plus a bias and 0.04 N of seeded noise: sign -1 is the reaction
    on the tool."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, ts)
    phase = np.pi / 2 if start_pressed else -np.pi / 2
    x = -(0.003 + 0.005 * np.sin(2 * np.pi * 0.5 * t + phase))
    force = sign * k * np.minimum(x, 0.0) + bias + rng.normal(0.0, 0.04, t.size)
    return {"t": t, "force": force, "position": x}


def press_log(path: Path, **kwargs: float | bool) -> Path:
    """``press_signals(**kwargs)`` as a CSV log at ``path`` (no sidecar)."""
    s = press_signals(**kwargs)  # type: ignore[arg-type]
    np.savetxt(
        path,
        np.column_stack([s["t"], s["force"], s["position"]]),
        delimiter=",",
        header="t,force,position",
        comments="",
        fmt="%.17g",
    )
    return path
