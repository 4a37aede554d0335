"""Getting a read log ready for the estimators: what is repaired and what is refused, each said in
the log's notes or in the error."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli.config import Config, Resolver
from stiffcli.errors import BadSamplesError, TimeStampError, UnavailableSignalError
from stiffcli.estimators import registry
from stiffcli.estimators.base import Estimator, require_signals
from stiffcli.io import Log, TimeInfo, check_timebase
from stiffcli.io.medians import median as median_of
from stiffcli.io.timebase import Periods, periods_of, resample_uniform, stamp_statistics
from stiffcli.model.aob import replay_active_state
from stiffcli.model.params import MAX_STIFFNESS

__all__ = [
    "check_finite",
    "check_nominal_stiffness",
    "check_signals",
    "estimator_signals",
    "STAMPS",
    "finite_truth",
    "on_time_base",
    "own_stamps",
    "trim_leading",
    "with_active_state",
    "with_extrapolation_notes",
    "with_meta",
]


def with_meta(logs: Mapping[str, Log], resolver: Resolver) -> dict[str, Log]:
    """Each axis's log with the tables that came with it (its metadata record, then its sidecar)
    and a note naming where the model parameters came from."""
    first = next(iter(logs.values()))
    meta_sources = first.meta_sources + ((str(resolver.sidecar),) if resolver.sidecar is not None else ())
    notes: tuple[str, ...] = ()
    if meta_sources:
        notes = (f"model parameters from {' and '.join(Path(s).name for s in meta_sources)}",)
    meta = resolver.meta(first.meta)
    return {a: replace(log, meta=meta, meta_sources=meta_sources, notes=log.notes + notes) for a, log in logs.items()}


STAMPS = "t"  # what the estimators that read the log's own time stamps call them


def estimator_signals(log: Log) -> dict[str, np.ndarray]:
    """What the estimators read: the log's signals and its stamps ``t`` [s]."""
    return {**log.signals, STAMPS: log.t}


def check_signals(log: Log, estimators: Sequence[Estimator], config: Config) -> None:
    """Raise UnavailableSignalError for the first estimator that needs signals the log lacks,
    naming every one of them at once (with the reason a message log could not map one) and the
    estimators that can run on the signals the log has."""
    signals = estimator_signals(log)
    have = set(signals)
    if {"force", "command"} <= have:
        have.add("active_state")  # what with_active_state recomputes for the estimators that need it
    for est in estimators:
        missing = [n for n in est.required_signals if n not in signals]
        if not missing:
            continue
        others = [n for n in registry.runnable(have, config.estimator) if n != est.name]
        instead = f"; {', '.join(others)} can run on this log" if others else ""
        if "active_state" in missing:
            instead = "; 'active_state' is recomputed from force and command when the log has both" + instead
        if any(n in log.unresolved for n in missing):
            reasons = "; ".join(
                f"{n!r}: {log.unresolved[n]}" if n in log.unresolved else f"{n!r}, which the log does not have"
                for n in missing
            )
            raise UnavailableSignalError(f"{est.name} needs {reasons}{instead}")
        require_signals(signals, tuple(missing), est.name, instead=instead)


def finite_truth(log: Log) -> np.ndarray | None:
    """The log's true stiffness per sample where it has one for every sample, else None."""
    truth = log.signals.get("stiffness")
    return truth if truth is not None and np.isfinite(truth).all() else None


def check_finite(log: Log, names: Sequence[str]) -> None:
    """Raise BadSamplesError naming the first NaN or infinite sample of the signals ``names``."""
    for name in names:
        values = log.signals[name]
        finite = np.isfinite(values)
        if not finite.all():
            bad = ~finite
            i = int(np.argmax(bad))
            where = f"row {i + log.first_row}" if log.kind == "csv" else f"force sample {i}"
            source = log.sources.get(name, name)
            raise BadSamplesError(
                f"{log.path}: signal {name!r} ({'column' if log.kind == 'csv' else 'from'} {source!r}) has "
                f"{int(bad.sum())} NaN or infinite sample(s), the first at {where} (t = {log.t[i]:.6g} s); "
                "clean or cut the log there"
            )


def check_nominal_stiffness(log: Log) -> None:
    """Raise BadSamplesError naming the first sample of the log's ``nominal_stiffness`` signal that
    is not a stiffness in (0, MAX_STIFFNESS] N/m, the bound of ``[model] nominal_stiffness`` (NaN
    is left to the finiteness check of the estimators that need the signal)."""
    values = log.signals.get("nominal_stiffness")
    if values is None:
        return
    start = log.first_valid.get("nominal_stiffness", 0)
    with np.errstate(invalid="ignore"):
        bad = ~np.isnan(values[start:]) & ~((values[start:] > 0) & (values[start:] <= MAX_STIFFNESS))
    if bad.any():
        i = start + int(np.argmax(bad))
        where = f"row {i + log.first_row}" if log.kind == "csv" else f"force sample {i}"
        source = log.sources.get("nominal_stiffness", "nominal_stiffness")
        raise BadSamplesError(
            f"{log.path}: signal 'nominal_stiffness' ({'column' if log.kind == 'csv' else 'from'} {source!r}) has "
            f"a sample of {values[i]:g} N/m at {where} (t = {log.t[i]:.6g} s); the controller's nominal stiffness "
            f"is within (0, {MAX_STIFFNESS:g}] N/m: check the signal map and the unit"
        )


def with_active_state(log: Log, config: Config) -> Log:
    """Recompute a missing active state by replaying the AOB from force and command, and say so."""
    if "active_state" in log.signals or not {"force", "command"} <= set(log.signals):
        return log
    start = max(log.first_valid.get("force", 0), log.first_valid.get("command", 0))
    force, command = log.signals["force"][start:], log.signals["command"][start:]
    if not (np.isfinite(force).all() and np.isfinite(command).all()):
        return log  # the finiteness check names the bad samples
    nominal = log.signals.get("nominal_stiffness")
    p_hat = np.full(len(log), np.nan)
    p_hat[start:] = replay_active_state(
        config.model,
        force,
        command,
        None if nominal is None or not np.isfinite(nominal[start:]).all() else nominal[start:],
    )
    return replace(
        log,
        signals={**log.signals, "active_state": p_hat},
        first_valid={**log.first_valid, "active_state": start},
        sources={**log.sources, "active_state": "recomputed: the AOB replayed from force and command"},
        notes=log.notes + ("the log has no active state: recomputed by replaying the AOB from force and command",),
    )


def trim_leading(log: Log, names: Sequence[str], start: int | None = None) -> Log:
    """Drop the samples before every signal in ``names`` has had its first message (or before
    ``start``, if given: a later start shared by several axes)."""
    if start is None:
        start = max((log.first_valid.get(n, 0) for n in names), default=0)
    if start <= 0:
        return log
    late = max(names, key=lambda n: log.first_valid.get(n, 0))
    if start >= len(log):
        raise BadSamplesError(f"{log.path}: the signal {late!r} has no message while force is sampled")
    return replace(
        log,
        t=log.t[start:],
        signals={k: v[start:] for k, v in log.signals.items()},
        first_valid={k: max(0, v - start) for k, v in log.first_valid.items()},
        notes=log.notes + (f"skipped the first {start} sample(s), before the first {late!r} message",),
    )


def on_time_base(path: Path, log: Log, config: Config, estimators: Sequence[Estimator]) -> tuple[Log, TimeInfo]:
    """The log on its time base: resampled onto a uniform grid at ``[model] ts`` with [log]
    resample; else checked to be uniform at ``[model] ts``; else, when every estimator runs on the
    log's own stamps (rls, rls-joint), those stamps as they are, with a note.

    Raises:
        TimeStampError: stamps that are not uniform at ``config.model.ts`` where a model-based
            estimator needs them (naming the estimators that can run on them), or, on the log's
            own stamps, stamps that are not finite or go backwards.
    """
    periods = periods_of(log.t)  # one difference of the stamps for every look at them
    stamps = stamp_statistics(log.t, periods=periods)  # summary.json keeps the recorded stamps' irregularity
    rows = log.kind == "csv"
    if config.log.resample:
        t, signals, note = resample_uniform(log.t, log.signals, config.model.ts)
        log = replace(log, t=t, signals=signals, notes=log.notes + (note,))
        periods = None  # of the stamps before resampling
    elif all(not registry.spec(est.name).uniform_period for est in estimators):
        with contextlib.suppress(TimeStampError):  # uniform at ts: described as for every estimator
            return log, replace(
                check_timebase(log.t, config.model.ts, rows=rows, first_row=log.first_row, periods=periods),
                stamps=stamps,
            )
        time = own_stamps(path, log.t, rows=rows, first_row=log.first_row, periods=periods)
        low, high = (periods.min, periods.max) if periods is not None else (math.nan, math.nan)
        note = (
            f"{', '.join(est.name for est in estimators)} ran on the log's own time stamps (periods "
            f"{low:.3g} to {high:.3g} s, median {time.median_period:.3g} s)"
        )
        return replace(log, notes=log.notes + (note,)), replace(time, stamps=stamps)
    try:
        time = check_timebase(log.t, config.model.ts, rows=rows, first_row=log.first_row, periods=periods)
    except TimeStampError as err:
        model_based = [est.name for est in estimators if registry.spec(est.name).uniform_period]
        raise TimeStampError(
            f"{path}: {err}; {', '.join(model_based)} {'runs' if len(model_based) == 1 else 'run'} the controller's "
            f"model and {'needs' if len(model_based) == 1 else 'need'} a sample every [model] ts; "
            f"{', '.join(registry.own_stamps_names())} run on the log's own stamps"
        ) from None
    return log, replace(time, stamps=stamps)


def own_stamps(path: Path, t: np.ndarray, *, rows: bool, first_row: int, periods: Periods | None = None) -> TimeInfo:
    """The log's own stamps described (rate and spread against their median period), for
    estimators that run on them as they are; ``periods``: ``periods_of(t)`` where the caller has it.

    Raises:
        TimeStampError: fewer than two samples, a stamp that is not finite or goes backwards, or
            a median period of 0 (most stamps repeat).
    """
    if t.shape[0] < 2:
        raise TimeStampError(f"{path}: the log has {t.shape[0]} sample(s); at least 2 are needed")
    dt = periods.dt if periods is not None else np.diff(t)
    bad = ~np.isfinite(t)
    bad[1:] |= ~(dt >= 0)
    if bad.any():
        i = int(np.argmax(bad))
        where = f"row {i + first_row}" if rows else f"force sample {i}"
        what = "is not finite" if not np.isfinite(t[i]) else f"goes backwards ({t[i - 1]:.6g} s before it)"
        raise TimeStampError(
            f"{path}: the time stamp at {where} ({t[i]:.6g} s) {what}; sort the log by time, or pass --resample"
        )
    median = periods.median if periods is not None else median_of(dt, vectorised=True)
    if not median > 0:
        raise TimeStampError(
            f"{path}: most time stamps repeat (median period 0 s); check the time column, or pass --resample"
        )
    spread = np.abs(dt - median)
    return TimeInfo(
        rate_hz=1.0 / median,
        median_period=median,
        max_jitter=float(spread.max()),
        jittered=int(np.count_nonzero(spread > 0.01 * median)),
    )


def with_extrapolation_notes(log: Log, extras: Mapping[str, Mapping[str, Any]]) -> Log:
    """A note for each estimator (name -> its extra columns) whose fusion extrapolated outside its
    trained K_T range (ANNE's ``extrapolated`` column)."""
    notes = tuple(
        f"{name}: the nominal stiffness lies outside the trained K_T range on "
        f"{int(extra['extrapolated'].sum())} sample(s); the fusion extrapolates from the nearest networks"
        for name, extra in extras.items()
        if "extrapolated" in extra and extra["extrapolated"].any()
    )
    return replace(log, notes=log.notes + notes) if notes else log
