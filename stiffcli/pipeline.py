"""The library behind the commands: estimate over logs, write outputs, simulate to a file."""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli import __version__
from stiffcli.config import CANONICAL_SIGNALS, Config, config_from_tables, dump_toml, load_toml, merge_tables
from stiffcli.errors import (
    BadSamplesError,
    ConfigError,
    MissingSignalError,
    OutputError,
    StiffcliError,
    TimeStampError,
    UnavailableSignalError,
)
from stiffcli.estimators import Coba, Estimator, EstimatorTrace
from stiffcli.estimators.base import replay, require_signals
from stiffcli.io import Log, TimeInfo, check_timebase, csv_text, read_log, read_log_axes, sidecar_path
from stiffcli.io.atomic import staged_dir, write_files_atomically
from stiffcli.io.csv import write_csv_columns
from stiffcli.io.timebase import resample_uniform
from stiffcli.report.summary import Episode, contact_episodes, summarize_estimate
from stiffcli.sim import SimConfig, SimResult, simulate
from stiffcli.sim.adapt import AdaptRule

__all__ = [
    "ESTIMATORS",
    "AxisEstimate",
    "adapting_estimator",
    "EstimateResult",
    "estimate_log",
    "inspect_log",
    "make_estimator",
    "write_estimate_outputs",
    "simulate_to_file",
]


def _coba(config: Config) -> Estimator:
    return Coba(config.coba, config.model)


def _coba_window(config: Config) -> Estimator:
    from stiffcli.estimators.coba_window import CobaWindow

    return CobaWindow(config.coba_window, config.model)


def _asba(config: Config) -> Estimator:
    from stiffcli.estimators.asba import Asba

    return Asba(config.asba, config.model)


def _rls(config: Config) -> Estimator:
    from stiffcli.estimators.rls import Rls

    return Rls(config.rls)


def _rls_joint(config: Config) -> Estimator:
    from stiffcli.estimators.rls import RlsJoint

    return RlsJoint(config.rls)


def _anne(config: Config) -> Estimator:
    from stiffcli.estimators.anne import Anne, AnneModel

    if not config.anne.model:
        raise ConfigError("anne needs a trained model: give --model FILE (stiffcli train-anne makes one)")
    return Anne(config.anne, AnneModel.load(Path(config.anne.model)), config.model.nominal_stiffness)


ESTIMATORS: dict[str, Callable[[Config], Estimator]] = {
    "coba": _coba,
    "coba-window": _coba_window,
    "asba": _asba,
    "rls": _rls,
    "rls-joint": _rls_joint,
    "anne": _anne,
}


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
class AxisEstimate:
    """What ``stiffcli estimate`` learns about one task axis of a log."""

    axis: str
    log: Log
    config: Config
    time: TimeInfo
    traces: list[EstimatorTrace]
    episodes: list[Episode]
    online: dict[str, OnlineReplay] = field(default_factory=dict)


@dataclass(frozen=True)
class OnlineReplay:
    """An estimator replayed sample by sample (``estimate --online``), against its batch path.

    Attributes:
        seconds_per_sample: mean wall time of one ``step()`` [s], building the sample included.
        max_seconds: the slowest sample [s].
        max_difference: largest |replay - run()| over the log, relative to max(|run()|, 1 N/m).
    """

    seconds_per_sample: float
    max_seconds: float
    max_difference: float


@dataclass(frozen=True)
class EstimateResult:
    """Everything ``stiffcli estimate`` learns about one log.

    ``log``, ``time``, ``traces`` and ``episodes`` are those of the first axis (the only one,
    usually); ``axes`` holds every axis estimated, in the order asked.
    """

    log: Log
    config: Config
    time: TimeInfo
    traces: list[EstimatorTrace]
    episodes: list[Episode]
    summary: dict[str, Any]
    axes: tuple[AxisEstimate, ...] = ()


def _check_finite(log: Log, names: Sequence[str]) -> None:
    for name in names:
        values = log.signals[name]
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.argmax(bad))
            where = f"row {i + log.first_row}" if log.kind == "csv" else f"force sample {i}"
            source = log.sources.get(name, name)
            raise BadSamplesError(
                f"{log.path}: signal {name!r} ({'column' if log.kind == 'csv' else 'from'} {source!r}) has "
                f"{int(bad.sum())} NaN or infinite sample(s), the first at {where} (t = {log.t[i]:.6g} s); "
                "clean or cut the log there"
            )


def resolve_config(
    log_meta: Mapping[str, Mapping[str, Any]],
    user: Mapping[str, Mapping[str, Any]],
    signal_overrides: Mapping[str, str],
    sources: tuple[str, ...],
) -> Config:
    """Defaults, then the log's sidecar ([model], [coba]), then the user's config, then --signal."""
    side = {k: v for k, v in log_meta.items() if k in ("model", "coba", "asba", "rls")}
    tables = merge_tables(side, user, {"signals": dict(signal_overrides)})
    return config_from_tables(tables, sources)


def _with_active_state(log: Log, config: Config) -> Log:
    """Recompute a missing active state by replaying the AOB from force and command, and say so."""
    if "active_state" in log.signals or not {"force", "command"} <= set(log.signals):
        return log
    from stiffcli.model.aob import replay_active_state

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


def reading_config(
    path: Path, user: Mapping[str, Mapping[str, Any]], signal_overrides: Mapping[str, str], log_cli: Mapping[str, Any]
) -> Config:
    """The [signals] and [log] a log is read with: its sidecar's, then the user's config, then the
    command line (the model comes later, once the log's own metadata is known)."""
    side = sidecar_path(path) if path.exists() else None
    side_tables = load_toml(side) if side is not None and side.is_file() and side != path else {}
    return config_from_tables(
        merge_tables(
            {k: v for k, v in side_tables.items() if k in ("signals", "log")},
            {k: v for k, v in user.items() if k in ("signals", "log")},
            {"signals": dict(signal_overrides), "log": dict(log_cli)},
        )
    )


def _with_sidecar(path: Path, logs: dict[str, Log]) -> dict[str, Log]:
    """Each Log with the log's sidecar config (if any) merged over its own metadata, and a note
    naming where the model parameters came from."""
    first = next(iter(logs.values()))
    meta, meta_sources = first.meta, first.meta_sources
    side = sidecar_path(path)
    if side.is_file() and side != path:
        meta = merge_tables(meta, load_toml(side))
        meta_sources += (str(side),)
    if not meta_sources:
        return logs
    note = "model parameters from " + " and ".join(Path(s).name for s in meta_sources)
    return {a: replace(log, meta=meta, meta_sources=meta_sources, notes=log.notes + (note,)) for a, log in logs.items()}


def _trim_leading(log: Log, names: Sequence[str], start: int | None = None) -> Log:
    """Drop the samples before every signal in ``names`` has had its first message (or before
    ``start``, if given: a later start shared by several axes)."""
    if start is None:
        start = max((log.first_valid.get(n, 0) for n in names), default=0)
    if start <= 0:
        return log
    if start >= len(log):
        late = max(names, key=lambda n: log.first_valid.get(n, 0))
        raise BadSamplesError(f"{log.path}: the signal {late!r} has no message while force is sampled")
    late = max(names, key=lambda n: log.first_valid.get(n, 0))
    return replace(
        log,
        t=log.t[start:],
        signals={k: v[start:] for k, v in log.signals.items()},
        first_valid={k: max(0, v - start) for k, v in log.first_valid.items()},
        notes=log.notes + (f"skipped the first {start} sample(s), before the first {late!r} message",),
    )


def estimate_log(
    path: Path,
    *,
    estimators: Sequence[str] = ("coba",),
    config_path: Path | None = None,
    signal_overrides: Mapping[str, str] | None = None,
    axis: str | None = None,
    time_source: str | None = None,
    resample: bool | None = None,
    anne_model: Path | None = None,
    online: bool = False,
) -> EstimateResult:
    """Read one log (CSV, MCAP, ROS 1 or ROS 2 bag), check it, and run every estimator over it.

    With ``online``, every estimator is also replayed sample by sample through ``step()``, as a
    controller would run it, and timed (``AxisEstimate.online``).

    ``anne_model`` overrides [anne] model. ``axis``, ``time_source`` and ``resample`` override the
    config's [log] table (resampling puts
    a log with gaps or irregular, repeated or out-of-order stamps on a uniform grid at the model's ts).

    Raises:
        StiffcliError: (subclasses) for every problem with the log, the config or the signals.
    """
    overrides = dict(signal_overrides or {})
    user = load_toml(config_path) if config_path is not None else {}
    log_cli = {k: v for k, v in (("axis", axis), ("time", time_source), ("resample", resample)) if v is not None}
    reading = reading_config(path, user, overrides, log_cli)
    logs = _with_sidecar(path, read_log_axes(path, reading.signals, reading.log))
    first = next(iter(logs.values()))
    sources = first.meta_sources + ((str(config_path),) if config_path else ())
    base = resolve_config(first.meta, user, overrides, sources)
    base = replace(base, signals=reading.signals, log=reading.log)
    if anne_model is not None:
        base = replace(base, anne=replace(base.anne, model=str(anne_model)))
    several = len(logs) > 1
    prepared: dict[str, tuple[Log, Config, list[Estimator]]] = {}
    for ax, log in logs.items():
        with _on_axis(ax, several):
            config = _with_initial_estimates(base, log)
            built = [make_estimator(name, config) for name in dict.fromkeys(estimators)]
            if any("active_state" in est.required_signals for est in built):
                log = _with_active_state(log, config)
            for est in built:
                for name in est.required_signals:
                    if name not in log.signals and name in log.unresolved:
                        raise UnavailableSignalError(f"{est.name} needs {name!r}: {log.unresolved[name]}")
                require_signals(log.signals, est.required_signals, est.name)
            prepared[ax] = (log, config, built)
    # every axis starts where the last of them has all its signals, so that they share one time base
    needed = {ax: sorted({n for est in built for n in est.required_signals}) for ax, (_, _, built) in prepared.items()}
    start = max(max((log.first_valid.get(n, 0) for n in needed[ax]), default=0) for ax, (log, _, _) in prepared.items())
    results: list[AxisEstimate] = []
    for ax, (log, config, built) in prepared.items():
        with _on_axis(ax, several):
            results.append(
                _estimate_axis(
                    path, ax, _trim_leading(log, needed[ax], start), config, built, needed[ax], online=online
                )
            )
    if several and not all(np.array_equal(r.log.t, results[0].log.t) for r in results[1:]):
        raise TimeStampError(f"{path}: the axes have different force clocks; estimate them one at a time")
    one = results[0]
    if several:
        summary = _axes_summary(results)
        config = replace(base, log=reading.log)
    else:
        summary = _summary(one.log, one.config, one.time, one.traces, one.episodes)
        config = one.config
    return EstimateResult(
        log=one.log,
        config=config,
        time=one.time,
        traces=one.traces,
        episodes=one.episodes,
        summary=summary,
        axes=tuple(results),
    )


@contextlib.contextmanager
def _on_axis(axis: str, several: bool) -> Iterator[None]:
    """With several axes, say which one a problem is on."""
    try:
        yield
    except StiffcliError as err:
        if not several or str(err).startswith(f"axis {axis}"):
            raise
        raise type(err)(f"axis {axis}: {err}") from None


def _with_initial_estimates(config: Config, log: Log) -> Config:
    """The controller's own K_sn (the log's first nominal stiffness) is what an estimate starts from."""
    if "nominal_stiffness" not in log.signals:
        return config
    k0 = float(log.signals["nominal_stiffness"][log.first_valid.get("nominal_stiffness", 0)])
    if math.isfinite(k0) and k0 > 0:
        if config.coba.initial_estimate is None:
            config = replace(config, coba=replace(config.coba, initial_estimate=k0))
        if config.asba.initial_estimate is None:
            config = replace(config, asba=replace(config.asba, initial_estimate=k0))
        if config.anne.initial_estimate is None:
            config = replace(config, anne=replace(config.anne, initial_estimate=k0))
        if config.coba_window.initial_estimate is None:
            config = replace(config, coba_window=replace(config.coba_window, initial_estimate=k0))
    return config


def _estimate_axis(
    path: Path, axis: str, log: Log, config: Config, built: list[Estimator], needed: list[str], *, online: bool = False
) -> AxisEstimate:
    if config.log.resample:
        t, signals, note = resample_uniform(log.t, log.signals, config.model.ts)
        log = replace(log, t=t, signals=signals, notes=log.notes + (note,))
    try:
        time = check_timebase(log.t, config.model.ts, rows=log.kind == "csv", first_row=log.first_row)
    except TimeStampError as err:
        raise TimeStampError(f"{path}: {err}") from None
    _check_finite(log, needed)
    traces = [est.run(log.signals) for est in built]
    for tr in traces:
        if "extrapolated" in tr.extra and tr.extra["extrapolated"].any():
            log = replace(
                log,
                notes=log.notes
                + (
                    f"{tr.name}: the nominal stiffness lies outside the trained K_T range on "
                    f"{int(tr.extra['extrapolated'].sum())} sample(s); "
                    "the fusion extrapolates from the nearest networks",
                ),
            )
    force = log.signals.get("force")
    episodes = contact_episodes(log.t, force) if force is not None and np.isfinite(force).all() else []
    replays = (
        {est.name: _replay_online(est, log.signals, tr.estimate) for est, tr in zip(built, traces, strict=True)}
        if online
        else {}
    )
    return AxisEstimate(axis=axis, log=log, config=config, time=time, traces=traces, episodes=episodes, online=replays)


def _replay_online(est: Estimator, signals: Mapping[str, np.ndarray], batch: np.ndarray) -> OnlineReplay:
    """Feed the log through ``est.step`` one sample at a time, timing every call."""
    N = batch.shape[0]
    took = np.empty(N)
    out = replay(est, signals, timings=took)
    scale = np.maximum(np.abs(batch), 1.0)
    with np.errstate(invalid="ignore"):
        diff = np.abs(out - batch) / scale
    both_nan = np.isnan(out) & np.isnan(batch)
    worst = float(np.max(np.where(both_nan, 0.0, diff), initial=0.0))
    return OnlineReplay(
        seconds_per_sample=float(took.mean()) if N else 0.0,
        max_seconds=float(took.max(initial=0.0)),
        max_difference=worst if np.isfinite(worst) else math.inf,
    )


_COMMON = ("stiffcli_version", "log", "samples", "duration_s", "time", "config_sources")


def _axes_summary(results: Sequence[AxisEstimate]) -> dict[str, Any]:
    """summary.json of several axes: what the axes share at the top, the rest per axis."""
    per_axis = {r.axis: _summary(r.log, r.config, r.time, r.traces, r.episodes) for r in results}
    first = per_axis[results[0].axis]
    out = {key: first[key] for key in _COMMON}
    out["axes"] = {ax: {k: v for k, v in entry.items() if k not in _COMMON} for ax, entry in per_axis.items()}
    return out


def _summary(
    log: Log, config: Config, time: TimeInfo, traces: list[EstimatorTrace], episodes: list[Episode]
) -> dict[str, Any]:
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
        "topics": dict(log.timing),
        "notes": list(log.notes),
        "config_sources": list(config.sources),
        "config": config.tables(),
        "truth_known": truth is not None,
        "contact_episodes": [{"start_s": float(log.t[e.start]), "end_s": float(log.t[e.stop - 1])} for e in episodes],
        "estimators": {tr.name: summarize_estimate(log.t, tr.estimate, episodes, truth) for tr in traces},
    }


def estimate_columns(result: EstimateResult) -> dict[str, np.ndarray]:
    """The columns of estimates.csv after ``t``: one per estimator, then ``<estimator>.<quality>``."""
    if len(result.axes) > 1:  # coba_x, coba_y, ..., then coba_x.quality, ...
        names = [tr.name for tr in result.axes[0].traces]
        columns = {f"{n}_{r.axis}": r.traces[i].estimate for i, n in enumerate(names) for r in result.axes}
        for i, n in enumerate(names):
            for r in result.axes:
                columns.update({f"{n}_{r.axis}.{key}": v for key, v in r.traces[i].extra.items()})
        return columns
    columns = {}
    for tr in result.traces:
        columns[tr.name] = tr.estimate
    for tr in result.traces:
        for key, values in tr.extra.items():
            columns[f"{tr.name}.{key}"] = values
    return columns


def estimates_table(result: EstimateResult) -> str:
    """estimates.csv as text: ``t``, one column per estimator, then ``<estimator>.<quality>`` columns."""
    return csv_text(result.log.t, estimate_columns(result))


OUTPUT_FILES = ("estimates.csv", "summary.json", "stiffness.png")


def write_estimate_outputs(result: EstimateResult, outdir: Path, *, plots: bool = True, force: bool = False) -> None:
    """Write estimates.csv, summary.json and (with ``plots``) stiffness.png into ``outdir``, whole
    or not at all.

    Raises:
        OutputError: if ``outdir`` is not empty and ``force`` is False, or cannot be written.
    """
    from concurrent.futures import ThreadPoolExecutor

    with staged_dir(outdir, force=force, owned=OUTPUT_FILES) as tmp, ThreadPoolExecutor(1) as pool:
        # the CSV writer releases the GIL: format the table while the figure is drawn
        table = pool.submit(write_csv_columns, tmp / "estimates.csv", result.log.t, estimate_columns(result))
        (tmp / "summary.json").write_text(json.dumps(result.summary, indent=2, allow_nan=False) + "\n")
        if plots:
            from stiffcli.report.plot import AxisPanel, draw_figure, prepare_figure

            axes = result.axes or (
                AxisEstimate("z", result.log, result.config, result.time, result.traces, result.episodes),
            )
            spec = prepare_figure(
                title=f"{result.log.path.name} — stiffness estimate",
                t=result.log.t,
                panels=[
                    AxisPanel(r.axis, r.log.signals, {tr.name: tr.estimate for tr in r.traces}, r.episodes)
                    for r in axes
                ],
            )
            draw_figure(spec, tmp / "stiffness.png")
        table.result()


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
    if config.adapt is not None:
        rule = config.adapt
        simulate_table.update(
            adapt=rule.estimator,
            adapt_period=rule.period,
            adapt_gain=rule.gain,
            adapt_deadband=rule.deadband,
            adapt_bounds=[rule.low, rule.high],
        )
    return {"model": model, "simulate": simulate_table}


def adapting_estimator(
    name: str, config: Config, *, period: float = 0.012, gain: float = 1.0, deadband: float = 0.02
) -> tuple[AdaptRule, Estimator]:
    """The rule and the estimator for ``simulate --adapt NAME``; ``config.model`` is the
    controller's initial design. ASBA's K_sn is kept on its candidate grid (it has curves only
    for those nominal stiffnesses).

    Raises:
        ConfigError: for an unknown estimator, one that cannot run online (the position-based
            baselines), or a bad rule parameter.
    """
    if name in ("rls", "rls-joint"):
        raise ConfigError(
            f"{name} needs the object position, which the controller does not have; adapt with coba, "
            "coba-window, asba or anne"
        )
    grid = tuple(config.asba.candidates) if name == "asba" else ()
    rule = AdaptRule(estimator=name, period=period, gain=gain, deadband=deadband, grid=grid)
    return rule, make_estimator(name, config)


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def simulate_to_file(
    config: SimConfig,
    out: Path,
    *,
    scenario: str,
    force: bool = False,
    fmt: str = "csv",
    storage: str = "sqlite3",
    axis: str = "z",
    estimator: Estimator | None = None,
) -> SimResult:
    """Simulate and write the log: CSV with a sidecar ``<stem>.toml``, MCAP with the model in a
    metadata record, or a ROS 1 / ROS 2 bag with a sidecar. ``estimator`` drives
    ``config.adapt`` (see ``adapting_estimator``).

    Raises:
        OutputError: if a file exists and ``force`` is False.
        ConfigError: for a CSV output not named *.csv, or an unknown format.
    """
    from stiffcli.io.writers import EPOCH_NS, FORMATS, write_message_log

    if fmt not in FORMATS:
        raise ConfigError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    if fmt == "csv" and out.suffix.lower() != ".csv":
        raise ConfigError(f"{out}: a CSV log is named *.csv (or choose --format mcap, bag or rosbag2)")
    if fmt == "bag" and out.suffix != ".bag":
        raise ConfigError(f"{out}: a ROS 1 bag is named *.bag")
    if fmt == "mcap" and out.suffix.lower() != ".mcap":
        raise ConfigError(f"{out}: an MCAP file is named *.mcap")
    if fmt == "rosbag2" and out.suffix.lower() in (".csv", ".mcap", ".bag", ".db3", ".toml"):
        raise ConfigError(f"{out}: a ROS 2 bag is a folder; give it a name without {out.suffix}")
    result = simulate(config, estimator=estimator)
    header = "Written by stiffcli simulate: the model parameters of this log (read by stiffcli estimate)."
    toml_text = dump_toml(_sim_tables(config, scenario), header=header)
    side = sidecar_path(out)
    if fmt == "csv":
        write_files_atomically({out: csv_text(result.t, result.signals), side: toml_text}, force=force)
        return result
    if fmt != "mcap" and side.exists() and not force:
        raise OutputError(f"{side} exists; pass --force to overwrite it")
    ts_ns = round(config.model.ts * 1e9)
    t_ns = EPOCH_NS + np.arange(result.t.shape[0], dtype=np.int64) * ts_ns
    write_message_log(
        out,
        fmt,
        t_ns,
        result.signals,
        axis=axis,
        metadata_toml=toml_text if fmt == "mcap" else "",
        storage=storage,
        force=force,
    )
    if fmt != "mcap":
        write_files_atomically({side: toml_text}, force=True)
    return result


def inspect_log(
    path: Path,
    *,
    signal_overrides: Mapping[str, str] | None = None,
    config_path: Path | None = None,
    axis: str | None = None,
) -> dict[str, Any]:
    """What a log holds and the signal map stiffcli would use, as plain data.

    Raises:
        StiffcliError: for unreadable logs; an ambiguous or missing mapping is reported, not raised.
    """
    from stiffcli.io import open_message_log, sniff
    from stiffcli.io.messages import numeric_fields, resolve_signal_map

    user = load_toml(config_path) if config_path is not None else {}
    reading = reading_config(path, user, signal_overrides or {}, {"axis": axis} if axis else {})
    kind = sniff(path)
    side = sidecar_path(path)
    info: dict[str, Any] = {"log": str(path), "format": kind, "sidecar": str(side) if side.is_file() else None}
    if kind == "csv":
        log = read_log(path, reading.signals)
        from stiffcli.io.csv import csv_columns

        columns = csv_columns(path)
        dt = np.diff(log.t)
        info.update(
            {
                "samples": len(log),
                "duration_s": float(log.t[-1] - log.t[0]) if len(log) else 0.0,
                "rate_hz": float(1 / np.median(dt)) if dt.size and np.median(dt) > 0 else None,
                "time_source": f"column {log.sources['t']!r}",
                "columns": columns,
                "comment_lines": log.first_row - 2,
                "signal_map": dict(log.sources),
                "missing": [s for s in CANONICAL_SIGNALS[1:] if s not in log.signals],
            }
        )
        return info
    mlog = open_message_log(path, kind)
    data = mlog.load(set(mlog.topics))
    topics: list[dict[str, Any]] = []
    for name in sorted(data):
        topic = data[name]
        stamps = topic.log_ns
        header = None
        try:
            header = topic.header_ns()
        except StiffcliError:
            pass
        src = stamps if header is None or not (header > 0).all() else header
        dt = np.diff(src) / 1e9
        try:
            fields = [f"{name}.{f}" for f in numeric_fields(topic.messages()[0])] if topic.payloads else []
        except StiffcliError:
            fields = []
        topics.append(
            {
                "topic": name,
                "type": topic.info.msgtype,
                "encoding": topic.info.encoding,
                "count": len(topic.payloads),
                "rate_hz": float(1 / np.median(dt)) if dt.size and np.median(dt) > 0 else None,
                "stamps": "header" if src is header else "log",
                "fast_decoding": topic.fixed is not None,
                "numeric_fields": fields,
            }
        )
    all_ns = [data[n].log_ns for n in data if data[n].log_ns.size]
    start = min(int(a[0]) for a in all_ns) if all_ns else 0
    end = max(int(a[-1]) for a in all_ns) if all_ns else 0
    info.update(
        {
            "topics": topics,
            "messages": sum(int(t["count"]) for t in topics),
            "duration_s": (end - start) / 1e9,
            "start_ns": start,
            "metadata": bool(mlog.meta),
        }
    )
    try:
        mapping = resolve_signal_map(mlog, reading.signals, reading.log.axes[0])
        info["signal_map"] = {k: str(v) for k, v in mapping.paths.items()}
        ambiguous = [why for why in mapping.unresolved.values() if why.startswith("several topics")]
        info["problem"] = "; ".join(ambiguous) or None
    except MissingSignalError as err:
        info["signal_map"] = {}
        info["problem"] = str(err)
    return info
