"""The estimator protocol: ``reset()``, ``step(sample)`` and a vectorised ``run(signals)``; and
``replay``, the step-by-step path over a whole log."""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from stiffcli.errors import BadSamplesError, UnavailableSignalError

__all__ = [
    "MAX_MAGNITUDE",
    "OPTIONAL_SIGNALS",
    "Estimator",
    "EstimatorTrace",
    "check_magnitudes",
    "replay",
    "require_signals",
]


@dataclass(frozen=True)
class EstimatorTrace:
    """What an estimator produces over a log.

    Attributes:
        name: estimator name, used as the column name in estimates.csv.
        estimate: stiffness estimate per sample [N/m], shape (N,).
        extra: further per-sample columns, written as ``<name>.<key>`` (e.g. ``coba.quality``).
            The key ``quality`` is the estimator's confidence in each estimate, with the meaning
            and unit its module documents (docs/csv-format.md lists them); an estimator without
            it has no quality column.
        quality_unit: the unit of ``extra["quality"]``; "N/m" means a standard error of the
            estimate, which the convergence rule judges (``stiffcli.analysis.convergence``).
    """

    name: str
    estimate: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    quality_unit: str = ""

    @property
    def quality(self) -> np.ndarray | None:
        """The per-sample quality (``extra["quality"]``, shape (N,)), None where the estimator has none."""
        return self.extra.get("quality")


class Estimator(Protocol):
    """An online stiffness estimator.

    ``run(signals)`` must equal ``[step(sample_k) for k]`` after ``reset()``: a test checks it.
    """

    name: str
    required_signals: tuple[str, ...]

    def reset(self) -> None: ...

    def step(self, sample: Mapping[str, float]) -> float: ...

    def run(self, signals: Mapping[str, np.ndarray]) -> EstimatorTrace: ...


def require_signals(signals: Mapping[str, np.ndarray], names: tuple[str, ...], who: str, *, instead: str = "") -> None:
    """Raise UnavailableSignalError (a MissingSignalError) naming every signal of ``names`` that
    ``signals`` lacks, at once; ``instead`` ends the message (what can run instead)."""
    missing = [name for name in names if name not in signals]
    if not missing:
        return
    have = ", ".join(sorted(set(signals) - {"t"})) or "none"
    if len(missing) == 1:
        (name,) = missing
        raise UnavailableSignalError(
            f"{who} needs the signal {name!r}, which the log does not have (it has: {have}); "
            f'map it with [signals] {name} = "COLUMN" in the config or --signal {name}=COLUMN{instead}'
        )
    listed = ", ".join(repr(n) for n in missing[:-1]) + f" and {missing[-1]!r}"
    raise UnavailableSignalError(
        f"{who} needs the signals {listed}, which the log does not have (it has: {have}); "
        f'map each with [signals] NAME = "COLUMN" in the config or --signal NAME=COLUMN{instead}'
    )


# Signals an estimator reads from a sample when they are there (the controller's K_sn).
OPTIONAL_SIGNALS = ("nominal_stiffness",)


def replay(estimator: Estimator, signals: Mapping[str, np.ndarray], *, timings: np.ndarray | None = None) -> np.ndarray:
    """The estimates of feeding ``signals`` (arrays of shape (N,)) sample by sample through
    ``estimator.step`` after ``reset()``, as a controller would online; shape (N,).

    Equals ``estimator.run(signals).estimate`` (each estimator's tests check it). Each sample is
    a mapping of the estimator's required signals, and of ``nominal_stiffness`` when the log has it.
    With ``timings`` (shape (N,)), the wall time of each ``step`` call [s] is written into it.

    Raises:
        UnavailableSignalError: if a required signal is missing.
    """
    require_signals(signals, estimator.required_signals, estimator.name)
    names = estimator.required_signals + tuple(
        n for n in OPTIONAL_SIGNALS if n in signals and n not in estimator.required_signals
    )
    columns = [np.asarray(signals[n], dtype=float).tolist() for n in names]
    out = np.empty(len(columns[0]) if columns else 0)
    estimator.reset()
    step = estimator.step
    if timings is None:
        for k, values in enumerate(zip(*columns, strict=True)):
            out[k] = step(dict(zip(names, values, strict=True)))
        return out
    clock = time.perf_counter
    for k, values in enumerate(zip(*columns, strict=True)):
        t0 = clock()
        out[k] = step(dict(zip(names, values, strict=True)))
        timings[k] = clock() - t0
    return out


# Larger than any force [N], command or position [m] a log can hold in SI units, and far enough from
# the float limit (1.8e308) that squares and sums of such values do not overflow.
MAX_MAGNITUDE = 1e100


def check_magnitudes(signals: Mapping[str, object], names: tuple[str, ...], who: str) -> None:
    """Raise BadSamplesError naming the first signal of ``names`` with a sample beyond
    ``MAX_MAGNITUDE`` in magnitude (NaN is not checked here). ``signals`` may hold arrays or floats."""
    for name in names:
        values = np.asarray(signals[name], dtype=float)
        big = np.abs(values) > MAX_MAGNITUDE
        if big.any():
            i = int(np.argmax(big.ravel()))
            where = f" at sample {i}" if values.ndim else ""
            raise BadSamplesError(
                f"{who}: signal {name!r} has a sample of magnitude {abs(float(values.ravel()[i])):.3g}{where}; "
                f"no force, command or position is beyond {MAX_MAGNITUDE:.0e} in SI units: check the log's units "
                "and the signal map"
            )
