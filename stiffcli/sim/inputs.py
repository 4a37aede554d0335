"""Input forces f_k for the simulator: steps, a sinusoid, and teleoperation-like random force."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stiffcli.errors import ConfigError

__all__ = [
    "StepInput",
    "SineInput",
    "TeleopInput",
    "InputForce",
    "bounded",
    "FORCE_LIMIT",
    "POSITION_LIMIT",
    "TIME_LIMIT",
    "STIFFNESS_LIMIT",
    "FREQUENCY_LIMIT",
]

# Physical bounds of the simulator's numbers (docs/troubleshooting.md): beyond them a run is a typo
# (or a unit error), and its log would be full of inf or NaN.
FORCE_LIMIT = 1e6  # |force| [N]: input forces, sensor bias and noise, disturbances
POSITION_LIMIT = 1e3  # |position| [m]
TIME_LIMIT = 1e6  # |time| [s] of an event (a step, a schedule entry, a start)
STIFFNESS_LIMIT = 1e9  # stiffness [N/m]
FREQUENCY_LIMIT = 1e6  # frequency [Hz]


def bounded(what: str, value: float, low: float, high: float, unit: str, *, open_low: bool = False) -> float:
    """``value`` as a float if it is a finite number in [low, high] ((low, high] with ``open_low``),
    else a ConfigError naming ``what``, its unit and the range."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or not (low < value if open_low else low <= value) or value > high:
        bracket = "(" if open_low else "["
        raise ConfigError(f"{what} must be a finite number in {bracket}{low:g}, {high:g}] {unit}, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class StepInput:
    """Piecewise-constant input force: at each time t_i [s] the force becomes f_i [N]."""

    steps: tuple[tuple[float, float], ...] = ((1.0, -5.0),)

    def __post_init__(self) -> None:
        times = [t for t, _ in self.steps]
        if not self.steps or any(not (math.isfinite(t) and math.isfinite(f)) for t, f in self.steps):
            raise ConfigError(f"steps must be finite TIME:FORCE pairs, got {self.steps!r}")
        for t, f in self.steps:
            bounded("a step time", t, -TIME_LIMIT, TIME_LIMIT, "s")
            bounded("a step force", f, -FORCE_LIMIT, FORCE_LIMIT, "N")
        if times != sorted(times):
            raise ConfigError(f"step times must be increasing, got {times}")

    def sample(self, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        f = np.zeros_like(t)
        for t_i, f_i in self.steps:
            f[t >= t_i - 1e-12] = f_i
        return f


@dataclass(frozen=True)
class SineInput:
    """f(t) = offset + amplitude sin(2 pi frequency (t - start)) for t >= start, 0 before [N]."""

    amplitude: float = 2.5
    frequency: float = 0.5
    offset: float = -2.5
    start: float = 0.1

    def __post_init__(self) -> None:
        if not (self.frequency > 0 and math.isfinite(self.frequency)):
            raise ConfigError(f"the sine frequency must be positive, got {self.frequency!r}")
        bounded("the sine frequency", self.frequency, 0.0, FREQUENCY_LIMIT, "Hz", open_low=True)
        bounded("the sine amplitude", self.amplitude, -FORCE_LIMIT, FORCE_LIMIT, "N")
        bounded("the sine offset", self.offset, -FORCE_LIMIT, FORCE_LIMIT, "N")
        bounded("the sine start", self.start, -TIME_LIMIT, TIME_LIMIT, "s")

    def sample(self, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        f = self.offset + self.amplitude * np.sin(2 * math.pi * self.frequency * (t - self.start))
        return np.where(t >= self.start - 1e-12, f, 0.0)


@dataclass(frozen=True)
class TeleopInput:
    """Teleoperation-like input force: band-limited Gaussian noise around a mean [N].

    A human operator moving a haptic device produces forces with little content above a few Hz;
    white noise through a 4th-order Butterworth low-pass at ``bandwidth`` [Hz], centred on ``mean``
    and scaled to ``std`` over the run's samples, ramped in over ``start`` seconds, imitates that.
    """

    mean: float = -4.0
    std: float = 1.5
    bandwidth: float = 2.0
    start: float = 0.2

    def __post_init__(self) -> None:
        if not (self.bandwidth > 0 and math.isfinite(self.bandwidth)):
            raise ConfigError(f"the teleoperation bandwidth must be positive, got {self.bandwidth!r}")
        if not (self.std >= 0 and math.isfinite(self.std)):
            raise ConfigError(f"the teleoperation std must be non-negative, got {self.std!r}")
        bounded("the teleoperation bandwidth", self.bandwidth, 0.0, FREQUENCY_LIMIT, "Hz", open_low=True)
        bounded("the teleoperation mean", self.mean, -FORCE_LIMIT, FORCE_LIMIT, "N")
        bounded("the teleoperation std", self.std, 0.0, FORCE_LIMIT, "N")
        bounded("the teleoperation start", self.start, -TIME_LIMIT, TIME_LIMIT, "s")

    def sample(self, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        n = t.shape[0]
        if n < 2:
            return np.zeros(n)
        ts = float(t[1] - t[0])
        nyquist = 0.5 / ts
        if self.bandwidth >= nyquist:
            raise ConfigError(f"the teleoperation bandwidth must be below {nyquist:g} Hz")
        from scipy.signal import butter, sosfilt  # imported here: scipy.signal takes most of a second

        sos = butter(4, self.bandwidth / nyquist, output="sos")
        warm = int(round(5.0 / self.bandwidth / ts))  # let the filter forget its zero start
        w = sosfilt(sos, rng.standard_normal(n + warm))[warm:]
        # Over a short run the filtered noise drifts far from zero: centre it as well as scaling it,
        # so that the run itself has the asked-for mean and std.
        w = w - np.mean(w)
        spread = np.std(w)
        w = w / spread if spread > 0 else w
        ramp = np.clip(t / self.start, 0.0, 1.0) if self.start > 0 else np.ones(n)
        return ramp * (self.mean + self.std * w)


InputForce = StepInput | SineInput | TeleopInput
