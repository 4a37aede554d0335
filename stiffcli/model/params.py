"""Parameters of the thesis force-control loop (one task axis)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from stiffcli.errors import ModelError, check_range

__all__ = ["ModelParams", "MAX_STIFFNESS", "MAX_DELAY"]

MAX_STIFFNESS = 1e9  # [N/m]: the stiffest contact any key may name (steel on steel is ~1e8)
MAX_DELAY = 200  # [samples]: the AOB covariance recursion costs O(delay^2) a step until its gains settle
# key -> (low, high, unit, open_low): the physical bounds of [model] (docs/troubleshooting.md)
_BOUNDS = {
    "ts": (1e-6, 10.0, "s", False),  # controllers run at 0.1 Hz to 1 MHz
    "kd": (0.0, 1e4, "1/s", False),
    "tau_f": (0.0, 1e4, "s", True),
    "nominal_stiffness": (0.0, MAX_STIFFNESS, "N/m", True),
    "r_noise": (0.0, 1e12, "N^2", True),
    "delay": (1, MAX_DELAY, "samples", False),
}


def _q_default() -> tuple[float, ...]:
    return (1e-4, 1e-12, 1e-12, 1e-4)


@dataclass(frozen=True)
class ModelParams:
    """Control design and AOB parameters (thesis Table 7.1 defaults).

    Attributes:
        ts: sampling time T_s [s].
        kd: damping loop gain K_D [1/s].
        tau_f: time constant of the critically damped force loop [s].
        nominal_stiffness: K_sn used by the control design [N/m].
        r_noise: AOB measurement noise R_noise [N^2].
        q_noise: diagonal of the AOB system noise Q_noise, one entry per AOB state
            (force, force derivative, delayed inputs, active state): 3 + delay values.
        delay: input delay in samples, T_d = delay * ts.
    """

    ts: float = 0.0012
    kd: float = 10.0
    tau_f: float = 0.045
    nominal_stiffness: float = 800.0
    r_noise: float = 1.0
    q_noise: tuple[float, ...] = field(default_factory=_q_default)
    delay: int = 1

    def __post_init__(self) -> None:
        for name in ("ts", "tau_f", "nominal_stiffness", "r_noise"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ModelError(f"[model] {name} must be a positive number, got {value!r}")
        if not isinstance(self.kd, (int, float)) or not math.isfinite(self.kd) or self.kd < 0:
            raise ModelError(f"[model] kd must be a non-negative number, got {self.kd!r}")
        if self.kd * self.ts > 700.0:  # e^(-K_D T_s) underflows: no discrete plant left to model
            raise ModelError(
                f"[model] kd * ts must be at most 700, got {self.kd!r} 1/s * {self.ts!r} s; "
                "kd is the damping gain K_D in 1/s (the thesis: 10 to 15), ts the sampling time in s"
            )
        if isinstance(self.delay, bool) or not isinstance(self.delay, int) or self.delay < 1:
            raise ModelError(f"[model] delay must be a whole number of samples >= 1, got {self.delay!r}")
        for name, (low, high, unit, open_low) in _BOUNDS.items():
            check_range(f"[model] {name}", getattr(self, name), low, high, unit, error=ModelError, open_low=open_low)
        q = tuple(float(v) for v in self.q_noise)
        if len(q) != 3 + self.delay:
            raise ModelError(
                f"[model] q_noise needs {3 + self.delay} values (force, force derivative, "
                f"{self.delay} delayed input(s), active state), got {len(q)}"
            )
        if any(not math.isfinite(v) or v < 0 for v in q):
            raise ModelError(f"[model] q_noise entries must be non-negative numbers, got {list(q)}")
        for v in q:
            check_range("[model] q_noise entries", v, 0.0, 1e12, error=ModelError)
        object.__setattr__(self, "q_noise", q)
