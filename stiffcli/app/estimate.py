"""``stiffcli estimate``: read one log, check it, run every estimator asked for over each task axis.

The way of one log: the resolver gives the reading options (sidecar, ``-c``, command line), the
log is read once for every axis, its own tables decide the model, each axis gets its estimators,
a shared start and time base, and every trace is summarised. Nothing is written here:
``stiffcli.report.estimate_files`` writes the result.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stiffcli.analysis.contact import Contact, detect_contact
from stiffcli.analysis.convergence import Convergence, judge_convergence, model_displacement
from stiffcli.analysis.summary import Episode, EstimateSummary, summarize_estimate
from stiffcli.analysis.trust import estimate_warnings, force_position_sign, no_contact_warning, not_converged_warning
from stiffcli.app.prepare import (
    STAMPS,
    check_finite,
    check_nominal_stiffness,
    check_signals,
    estimator_signals,
    finite_truth,
    on_time_base,
    trim_leading,
    with_active_state,
    with_extrapolation_notes,
    with_meta,
)
from stiffcli.app.truth import with_recorded_truth
from stiffcli.config import CommandLine, Config, Resolver, UserConfig
from stiffcli.errors import StiffcliError, TimeStampError
from stiffcli.estimators import registry
from stiffcli.estimators.base import Estimator, EstimatorTrace, replay
from stiffcli.io import Log, TimeInfo, on_local_copy, read_log_axes

if TYPE_CHECKING:
    from stiffcli.analysis.normal import ContactNormal

__all__ = ["AxisEstimate", "EstimateResult", "OnlineReplay", "estimate_log", "estimator_names"]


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
class AxisEstimate:
    """What ``stiffcli estimate`` learns about one task axis of a log.

    Attributes:
        axis: "x", "y", "z" or "normal".
        log: the log of this axis as the estimators saw it (trimmed, resampled, repaired).
        config: its resolved configuration (initial estimates from the log's K_sn).
        time: its time base.
        traces: one per estimator, in the order asked.
        episodes: contact episodes (from the force).
        summaries: per estimator name, what it gave.
        online: per estimator name, its sample-by-sample replay (``--online`` only).
        contact: the rule that found the episodes (None without a finite force).
        warnings: what makes a number of this axis untrustworthy, one sentence each (summary.json's).
        normal: the contact normal the signals were projected onto (axis "normal" only).
    """

    axis: str
    log: Log
    config: Config
    time: TimeInfo
    traces: list[EstimatorTrace]
    episodes: list[Episode]
    summaries: dict[str, EstimateSummary]
    online: dict[str, OnlineReplay] = field(default_factory=dict)
    contact: Contact | None = None
    warnings: tuple[str, ...] = ()
    normal: ContactNormal | None = None

    @property
    def truth(self) -> np.ndarray | None:
        """The true stiffness per sample, where the log has it everywhere (finite)."""
        return finite_truth(self.log)


@dataclass(frozen=True)
class EstimateResult:
    """Everything ``stiffcli estimate`` learns about one log: one entry per task axis, in the order
    asked (usually one)."""

    path: Path
    config: Config
    axes: tuple[AxisEstimate, ...]

    @property
    def several(self) -> bool:
        return len(self.axes) > 1

    @property
    def t(self) -> np.ndarray:
        """The time stamps every axis shares [s]."""
        return self.axes[0].log.t


def estimator_names(names: Sequence[str]) -> tuple[str, ...]:
    """``names`` without repeats, each checked against the registry.

    Raises:
        ConfigError: for an unknown name (with the closest known one).
    """
    for name in names:
        registry.spec(name)
    return tuple(dict.fromkeys(names))


@on_local_copy  # a log at a URL: read from its local copy
def estimate_log(
    path: Path,
    *,
    estimators: Sequence[str] | None = None,
    user: UserConfig | None = None,
    cli: CommandLine | None = None,
    online: bool = False,
    on_estimates: Callable[[EstimateResult], object] | None = None,
) -> EstimateResult:
    """Read one log (CSV, MCAP, ROS 1 or ROS 2 bag), check it, and run every estimator over it.

    ``estimators`` None runs the default: ``registry.DEFAULT_ESTIMATOR``, or on a log without what
    it needs (the position) ``registry.DEFAULT_WITHOUT_POSITION``, with a note saying so.
    ``user`` is the ``-c`` file, ``cli`` the command line's options (see ``stiffcli.config``).
    With ``online``, every estimator is also replayed sample by sample through ``step()``, as a
    controller would run it, and timed (``AxisEstimate.online``). ``on_estimates``, where given,
    is called with the result once every estimator has run and before the estimates are judged
    (no summaries, replays or warnings yet), so that estimates.csv can be written meanwhile.

    Raises:
        StiffcliError: (subclasses) for every problem with the log, the config or the signals.
    """
    names = estimator_names(estimators) if estimators is not None else None
    resolver = Resolver(path, user or UserConfig(), cli or CommandLine())
    normal = None
    if resolver.reading.log.normal:
        from stiffcli.app.normal import read_along_normal  # for --axis normal only

        along, normal = read_along_normal(path, resolver.reading.signals, resolver.reading.log)
        logs = with_meta({"normal": along}, resolver)
    else:
        logs = with_meta(read_log_axes(path, resolver.reading.signals, resolver.reading.log), resolver)
    logs = {ax: with_recorded_truth(log) for ax, log in logs.items()}
    first = next(iter(logs.values()))
    base = resolver.config(first.meta, first.meta_sources)
    if names is None:
        names, logs = _default_estimator(logs, base)
    several = len(logs) > 1
    prepared: dict[str, tuple[Log, Config, list[Estimator]]] = {}
    for ax, log in logs.items():
        with _on_axis(ax, several):
            prepared[ax] = _prepare_axis(log, base, names)
    estimated = _estimate_axes(path, prepared, normal)
    axes = [a for a, _, _ in estimated]
    if several and not all(np.array_equal(a.log.t, axes[0].log.t) for a in axes[1:]):
        raise TimeStampError(f"{path}: the axes have different force clocks; estimate them one at a time")
    config = base if several else axes[0].config
    if on_estimates is not None:
        on_estimates(EstimateResult(path=path, config=config, axes=tuple(axes)))
    judged = []
    for on_axis, built, signals in estimated:
        with _on_axis(on_axis.axis, several):
            judged.append(_judge_axis(on_axis, built, signals, online=online))
    return EstimateResult(path=path, config=config, axes=tuple(judged))


def _estimate_axes(
    path: Path, prepared: dict[str, tuple[Log, Config, list[Estimator]]], normal: ContactNormal | None
) -> list[tuple[AxisEstimate, list[Estimator], Mapping[str, np.ndarray]]]:
    """Every prepared axis estimated (``_estimate_axis``), with its estimators and the signals they
    saw. Every axis starts where the last of them has all its signals, so that they share one time
    base (the stamps are checked with the time base)."""
    several = len(prepared) > 1
    needed = {ax: sorted({n for e in b for n in e.required_signals} - {STAMPS}) for ax, (_, _, b) in prepared.items()}
    start = max(max((log.first_valid.get(n, 0) for n in needed[ax]), default=0) for ax, (log, _, _) in prepared.items())
    estimated = []
    for ax, (log, config, built) in prepared.items():
        with _on_axis(ax, several):
            trimmed = trim_leading(log, needed[ax], start)
            on_axis, signals = _estimate_axis(path, ax, trimmed, config, built, needed[ax])
            estimated.append((replace(on_axis, normal=normal), built, signals))
    return estimated


def _default_estimator(logs: dict[str, Log], config: Config) -> tuple[tuple[str, ...], dict[str, Log]]:
    """The estimator run without -e on these logs, and the logs with a note where it is not the
    first choice."""
    have = set(estimator_signals(next(iter(logs.values()))))
    if {"force", "command"} <= have:
        have.add("active_state")  # recomputed for the estimators that need it
    name = registry.default_estimator(have, config.estimator)
    if name == registry.DEFAULT_ESTIMATOR:
        return (name,), logs
    note = (
        f"no -e given and the log has no position, which {registry.DEFAULT_ESTIMATOR} (the default) needs: "
        f"ran {name}, the most accurate estimator on force and command alone"
    )
    return (name,), {ax: replace(log, notes=log.notes + (note,)) for ax, log in logs.items()}


@contextlib.contextmanager
def _on_axis(axis: str, several: bool) -> Iterator[None]:
    """With several axes, say which one a problem is on."""
    try:
        yield
    except StiffcliError as err:
        if not several or str(err).startswith(f"axis {axis}"):
            raise
        raise type(err)(f"axis {axis}: {err}") from None


def _prepare_axis(log: Log, base: Config, names: Sequence[str]) -> tuple[Log, Config, list[Estimator]]:
    """The axis's config (estimates start from the log's own K_sn), its estimators, and the log
    with what they need (a replayed active state)."""
    config = base
    check_nominal_stiffness(log)
    if "nominal_stiffness" in log.signals:
        k0 = float(log.signals["nominal_stiffness"][log.first_valid.get("nominal_stiffness", 0)])
        if math.isfinite(k0) and k0 > 0:
            config = base.starting_from(k0)
    built = [config.estimator(name) for name in names]
    if any("active_state" in est.required_signals for est in built):
        log = with_active_state(log, config)
    check_signals(log, built, config)
    return log, config, built


def _estimate_axis(
    path: Path, axis: str, log: Log, config: Config, built: list[Estimator], needed: list[str]
) -> tuple[AxisEstimate, Mapping[str, np.ndarray]]:
    """One axis on its time base, its contact episodes and every estimator's trace (not judged
    yet: no summaries), and the signals the estimators saw."""
    log, time = on_time_base(path, log, config, built)
    check_finite(log, needed)
    force = log.signals.get("force")
    contact = None
    if force is not None and np.isfinite(force).all():
        c = config.contact
        contact = detect_contact(
            log.t, force, enter=c.enter, exit=c.exit, min_duration=c.min_duration, period=time.median_period
        )
    episodes = contact.episodes if contact is not None else []
    log, signals = _with_force_sign(log, built, contact, config.contact.force_sign)
    traces = [est.run(signals) for est in built]
    log = with_extrapolation_notes(log, {tr.name: tr.extra for tr in traces})
    return AxisEstimate(axis, log, config, time, traces, episodes, {}, contact=contact), signals


def _judge_axis(
    a: AxisEstimate, built: list[Estimator], signals: Mapping[str, np.ndarray], *, online: bool
) -> AxisEstimate:
    """The axis with its estimates summarised (against the truth where the log has it), judged for
    convergence and trust, and with ``online`` replayed sample by sample."""
    truth = finite_truth(a.log)
    summaries = {tr.name: summarize_estimate(a.log.t, tr.estimate, a.episodes, truth) for tr in a.traces}
    judged = _convergence(a.log.t, signals, a.config, built, a.traces, a.episodes)
    summaries = {name: replace(s, convergence=judged[name]) for name, s in summaries.items()}
    replays = (
        {est.name: _replay_online(est, signals, tr.estimate) for est, tr in zip(built, a.traces, strict=True)}
        if online
        else {}
    )
    warnings = _warnings(a.axis, a.log, a.config, built, a.contact, summaries)
    return replace(a, summaries=summaries, online=replays, warnings=warnings)


def _convergence(
    t: np.ndarray,
    signals: Mapping[str, np.ndarray],
    config: Config,
    built: list[Estimator],
    traces: list[EstimatorTrace],
    episodes: list[Episode],
) -> dict[str, Convergence]:
    """Per estimator, whether its estimate converged (``stiffcli.analysis.convergence``): against
    the last contact's own fit on the motion it sees (the position it is given, or the model
    plant's displacement under the command), and its quality where that is a standard error."""
    force = signals.get("force")
    displacement = None
    out = {}
    for est, tr in zip(built, traces, strict=True):
        if "position" in est.required_signals:
            regressor = signals.get("position")
        else:
            if displacement is None and "command" in signals:
                displacement = model_displacement(signals["command"], config.model)
            regressor = displacement
        se = tr.quality if tr.quality_unit == "N/m" else None
        out[tr.name] = judge_convergence(t, tr.estimate, episodes, force=force, regressor=regressor, standard_error=se)
    return out


def _with_force_sign(
    log: Log, built: list[Estimator], contact: Contact | None, force_sign: int
) -> tuple[Log, Mapping[str, np.ndarray]]:
    """The signals the estimators see: with the reaction sign (``[contact] force_sign = -1``, or
    found from the log with 0), the position-based ones get the position mirrored, so that they fit
    F = K (X' - X0') with a positive K; the log gets a note saying so."""
    users = [est.name for est in built if "position" in est.required_signals]
    position, force = log.signals.get("position"), log.signals.get("force")
    if not users or position is None or force is None or contact is None:
        return log, estimator_signals(log)
    found = force_position_sign(force, position, contact)
    if (force_sign or found) != -1:
        return log, estimator_signals(log)
    why = "[contact] force_sign = -1" if force_sign else "the force falls as the position rises in contact"
    note = (
        f"{why} (the reaction on the tool, F = -K (X - X0)): {' and '.join(users)} fitted the force against "
        "the mirrored position" + ("" if force_sign else "; set [contact] force_sign = 1 to keep the log's sign")
    )
    return replace(log, notes=log.notes + (note,)), {**estimator_signals(log), "position": -position}


def _warnings(
    axis: str,
    log: Log,
    config: Config,
    built: list[Estimator],
    contact: Contact | None,
    summaries: Mapping[str, EstimateSummary],
) -> tuple[str, ...]:
    """Every warning of one axis (``stiffcli.analysis.trust``), in a fixed order; not the timing of
    ``--online``, which would make summary.json differ from run to run (``report.text`` says it)."""
    out: list[str] = []
    model_based = [est.name for est in built if "position" not in est.required_signals]
    if model_based and not config.model_given:
        out.append(
            "model parameters are all built-in defaults (no sidecar, metadata record or [model] in -c), the "
            f"thesis's controller, which {' and '.join(model_based)} rely on: give your controller's [model] with -c"
        )
    missing = no_contact_warning(axis, log.signals.get("force"), contact)
    if missing:
        out.append(missing)
    fit_sign = "; the force and position have opposite sign conventions? see [contact] force_sign"
    for est in built:
        params = config.of(registry.spec(est.name).table)
        candidates = getattr(params, "candidates", None)
        hint = fit_sign if "position" in est.required_signals else "; check the signs of force and command"
        out.extend(estimate_warnings(est.name, summaries[est.name], candidates=candidates, fit_sign=hint))
    if not missing:  # without contact, that warning says it for every estimator
        out.extend(w for est in built if (w := not_converged_warning(est.name, summaries[est.name])))
    return tuple(out)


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
