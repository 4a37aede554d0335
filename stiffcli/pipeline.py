"""The library behind the commands: estimate over logs, write outputs, simulate to a file."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli import __version__
from stiffcli.config import Config, config_from_tables, dump_toml, load_toml, merge_tables
from stiffcli.errors import BadSamplesError, ConfigError
from stiffcli.estimators import Coba, Estimator, EstimatorTrace
from stiffcli.estimators.base import require_signals
from stiffcli.io import Log, TimeInfo, check_timebase, csv_text, read_log, sidecar_path
from stiffcli.io.atomic import staged_dir, write_files_atomically
from stiffcli.report.summary import Episode, contact_episodes, summarize_estimate
from stiffcli.sim import SimConfig, SimResult, simulate

__all__ = [
    "ESTIMATORS",
    "EstimateResult",
    "estimate_log",
    "make_estimator",
    "write_estimate_outputs",
    "simulate_to_file",
]


def _coba(config: Config) -> Estimator:
    return Coba(config.coba, config.model)


ESTIMATORS: dict[str, Callable[[Config], Estimator]] = {"coba": _coba}


def make_estimator(name: str, config: Config) -> Estimator:
    """Build estimator ``name`` from the config.

    Raises:
        ConfigError: for an unknown estimator name.
    """
    try:
        factory = ESTIMATORS[name]
    except KeyError:
        raise ConfigError(f"unknown estimator {name!r}; available: {', '.join(ESTIMATORS)}") from None
    return factory(config)


@dataclass(frozen=True)
class EstimateResult:
    """Everything ``stiffcli estimate`` learns about one log."""

    log: Log
    config: Config
    time: TimeInfo
    traces: list[EstimatorTrace]
    episodes: list[Episode]
    summary: dict[str, Any]


def _check_finite(log: Log, names: Sequence[str]) -> None:
    for name in names:
        values = log.signals[name]
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.argmax(bad))
            column = log.sources.get(name, name)
            raise BadSamplesError(
                f"{log.path}: signal {name!r} (column {column!r}) has {int(bad.sum())} NaN or infinite "
                f"sample(s), the first at row {i + 2} (t = {log.t[i]:.6g} s); clean or cut the log there"
            )


def resolve_config(log_meta: Mapping[str, Mapping[str, Any]], user: Mapping[str, Mapping[str, Any]],
                   signal_overrides: Mapping[str, str], sources: tuple[str, ...]) -> Config:
    """Defaults, then the log's sidecar ([model], [coba]), then the user's config, then --signal."""
    side = {k: v for k, v in log_meta.items() if k in ("model", "coba")}
    tables = merge_tables(side, user, {"signals": dict(signal_overrides)})
    return config_from_tables(tables, sources)


def estimate_log(path: Path, *, estimators: Sequence[str] = ("coba",), config_path: Path | None = None,
                 signal_overrides: Mapping[str, str] | None = None) -> EstimateResult:
    """Read one log, check it, and run every estimator over it.

    Raises:
        StiffcliError: (subclasses) for every problem with the log, the config or the signals.
    """
    overrides = dict(signal_overrides or {})
    user = load_toml(config_path) if config_path is not None else {}
    signal_map = {**user.get("signals", {}), **overrides}
    config_from_tables({"signals": signal_map})  # validate names before touching the log
    log = read_log(path, signal_map)
    sources = tuple(
        s for s in (str(sidecar_path(path)) if log.meta else "", str(config_path) if config_path else "") if s
    )
    config = resolve_config(log.meta, user, overrides, sources)
    if config.coba.initial_estimate is None and "nominal_stiffness" in log.signals:
        k0 = float(log.signals["nominal_stiffness"][0])
        if math.isfinite(k0) and k0 > 0:
            config = replace(config, coba=replace(config.coba, initial_estimate=k0))
    time = check_timebase(log.t, config.model.ts)
    built = [make_estimator(name, config) for name in dict.fromkeys(estimators)]
    for est in built:
        require_signals(log.signals, est.required_signals, est.name)
    needed = sorted({name for est in built for name in est.required_signals})
    _check_finite(log, needed)
    traces = [est.run(log.signals) for est in built]
    force = log.signals.get("force")
    episodes = contact_episodes(log.t, force) if force is not None and np.isfinite(force).all() else []
    summary = _summary(log, config, time, traces, episodes)
    return EstimateResult(log=log, config=config, time=time, traces=traces, episodes=episodes, summary=summary)


def _summary(log: Log, config: Config, time: TimeInfo, traces: list[EstimatorTrace],
             episodes: list[Episode]) -> dict[str, Any]:
    truth = log.signals.get("stiffness")
    if truth is not None and not np.isfinite(truth).all():
        truth = None
    return {
        "stiffcli_version": __version__,
        "log": str(log.path),
        "samples": len(log),
        "duration_s": float(log.t[-1] - log.t[0]),
        "time": {
            "rate_hz": time.rate_hz,
            "median_period_s": time.median_period,
            "max_jitter_s": time.max_jitter,
            "jittered_periods": time.jittered,
        },
        "signals": dict(log.sources),
        "notes": list(log.notes),
        "config_sources": list(config.sources),
        "config": config.tables(),
        "truth_known": truth is not None,
        "contact_episodes": [{"start_s": float(log.t[e.start]), "end_s": float(log.t[e.stop - 1])} for e in episodes],
        "estimators": {tr.name: summarize_estimate(log.t, tr.estimate, episodes, truth) for tr in traces},
    }


def estimates_table(result: EstimateResult) -> str:
    """estimates.csv: ``t``, one column per estimator, then ``<estimator>.<quality>`` columns."""
    columns: dict[str, np.ndarray] = {}
    for tr in result.traces:
        columns[tr.name] = tr.estimate
    for tr in result.traces:
        for key, values in tr.extra.items():
            columns[f"{tr.name}.{key}"] = values
    return csv_text(result.log.t, columns)


OUTPUT_FILES = ("estimates.csv", "summary.json", "stiffness.png")


def write_estimate_outputs(result: EstimateResult, outdir: Path, *, plots: bool = True, force: bool = False) -> None:
    """Write estimates.csv, summary.json and (with ``plots``) stiffness.png into ``outdir``, whole
    or not at all.

    Raises:
        OutputError: if ``outdir`` is not empty and ``force`` is False, or cannot be written.
    """
    with staged_dir(outdir, force=force, owned=OUTPUT_FILES) as tmp:
        (tmp / "estimates.csv").write_text(estimates_table(result))
        (tmp / "summary.json").write_text(json.dumps(result.summary, indent=2, allow_nan=False) + "\n")
        if plots:
            from stiffcli.report.plot import plot_stiffness

            plot_stiffness(
                tmp / "stiffness.png",
                title=f"{result.log.path.name} — stiffness estimate",
                t=result.log.t,
                signals=result.log.signals,
                estimates={tr.name: tr.estimate for tr in result.traces},
                episodes=result.episodes,
            )


def _sim_tables(config: SimConfig, scenario: str) -> dict[str, dict[str, Any]]:
    m = config.model
    model = {f.name: getattr(m, f.name) for f in fields(m)}
    model["q_noise"] = list(m.q_noise)
    inp = config.input_force
    simulate_table: dict[str, Any] = {
        "scenario": scenario,
        "seed": config.seed,
        "duration": config.duration,
        "environment": config.environment,
        "stiffness_schedule": [list(p) for p in config.stiffness],
        "input": type(inp).__name__.removesuffix("Input").lower(),
        **{f"input_{f.name}": _plain(getattr(inp, f.name)) for f in fields(inp)},
        "noise_std": config.noise_std,
        "bias": config.bias,
        "disturbance": config.disturbance.kind,
        "disturbance_level": config.disturbance.level,
        "stiffcli_version": __version__,
    }
    if config.environment == "surface":
        simulate_table["surface_position"] = config.surface_position
        simulate_table["start_position"] = config.start_position
    if config.bias_after_contact is not None:
        simulate_table["bias_after_contact"] = config.bias_after_contact
    return {"model": model, "simulate": simulate_table}


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def simulate_to_file(config: SimConfig, out: Path, *, scenario: str, force: bool = False) -> SimResult:
    """Simulate and write the CSV log with its sidecar ``<stem>.toml``.

    Raises:
        OutputError: if a file exists and ``force`` is False.
    """
    if out.suffix.lower() != ".csv":
        raise ConfigError(f"{out}: simulate writes CSV logs; name the output *.csv")
    result = simulate(config)
    header = "Written by stiffcli simulate: the model parameters of this log (read by stiffcli estimate)."
    write_files_atomically(
        {
            out: csv_text(result.t, result.signals),
            sidecar_path(out): dump_toml(_sim_tables(config, scenario), header=header),
        },
        force=force,
    )
    return result
