"""What each command prints on the terminal, from its typed result: lines of text, nothing else."""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from stiffcli.analysis.percent import format_pct
from stiffcli.estimators import registry
from stiffcli.io import sidecar_path

if TYPE_CHECKING:  # the results rendered here; each command imports only its own application module
    from stiffcli.analysis.summary import EstimateSummary
    from stiffcli.anne.train import TrainReport
    from stiffcli.app.compare import Comparison, LogComparison
    from stiffcli.app.estimate import EstimateResult
    from stiffcli.app.inspect import CsvInspection, MessageLogInspection
    from stiffcli.app.simulate import SimulatedPalpation, SimulatedRun
    from stiffcli.estimators.anne import AnneModel
    from stiffcli.io.timebase import StampStats
    from stiffcli.sim import SuiteResult

__all__ = [
    "comparison_end_lines",
    "comparison_lines",
    "estimate_lines",
    "inspect_text",
    "log_comparison_lines",
    "simulated_line",
    "source_lines",
    "suite_line",
    "training_lines",
    "warning_lines",
]


def _nm(value: float | None) -> str:
    return "no estimate" if value is None else f"{value:.1f} N/m"


def _estimator_line(label: str, s: EstimateSummary) -> str:
    flag = ", not converged" if s.convergence is not None and not s.convergence.converged else ""
    parts = [f"final {_nm(s.final)}{flag}", f"median in contact {_nm(s.median_in_contact)}"]
    if s.truth is not None:
        w = s.truth.time_to_band_from_contact_s
        parts.append(
            f"within ±5 % of the truth {w:.4g} s after contact onset"
            if w is not None
            else "never within ±5 % of the truth"
        )
        if s.truth.median_relative_error_in_contact_pct is not None:
            parts.append(f"median error in contact {format_pct(s.truth.median_relative_error_in_contact_pct)}")
    return f"  {label:<5} " + " · ".join(parts)


def estimate_lines(result: EstimateResult, target: Path) -> Iterator[str]:
    """The lines ``estimate`` prints for one log written to ``target`` (``source_lines`` are the
    verbose ones)."""
    first = result.axes[0]
    log, time = first.log, first.time
    if result.several:
        what = f"axes {', '.join(a.axis for a in result.axes)}"
    else:
        what = f"{len(first.episodes)} contact episode(s)"
    yield f"{log.path.name}: {len(log)} samples at {time.rate_hz:.4g} Hz, {float(log.t[-1] - log.t[0]):.3g} s, {what}"
    yield from (f"  note: {note}" for note in log.notes if not note.startswith("model parameters"))
    if time.jittered:
        # on a log's own stamps (only rls and rls-joint ran) the periods are counted against their median
        own = not any(registry.spec(name).uniform_period for name in first.summaries)
        base = "the median period" if own else "the nominal ts"
        yield (
            f"  note: {time.jittered} period(s) off {base} by more than 1 % "
            f"(largest {time.max_jitter:.3g} s off it); tolerated"
        )
    for a in result.axes:
        for name, s in a.summaries.items():
            yield _estimator_line(f"{a.axis} {name}" if result.several else name, s)
    for a in result.axes:
        # the controller's period, or the log's own median period where only rls and rls-joint ran
        own = not any(registry.spec(name).uniform_period for name in a.summaries)
        period = a.time.median_period if own else result.config.model.ts
        for name, rep in a.online.items():
            label = f"{a.axis} {name}" if result.several else name
            same = "equals" if rep.max_difference <= 1e-9 else "DIFFERS from"
            yield (
                f"  {label:<5} online: {rep.seconds_per_sample * 1e6:.3g} µs a sample on average, "
                f"{rep.max_seconds * 1e6:.3g} µs at most (the period is {period * 1e6:.4g} µs); "
                f"{same} the batch path (largest difference {rep.max_difference:.2g} relative)"
            )
    yield f"  wrote {target}/"


def warning_lines(result: EstimateResult) -> Iterator[str]:
    """The warnings of a result, each once (with several axes those of one axis name it), then
    those of ``--online`` timings (on the terminal only: summary.json does not depend on them)."""
    from stiffcli.analysis.trust import online_warning

    lines = [
        f"{a.axis}: {w}" if result.several and f"axis {a.axis}" not in w else w for a in result.axes for w in a.warnings
    ]
    for a in result.axes:
        for name, rep in a.online.items():
            late = online_warning(f"{a.axis} {name}" if result.several else name, rep.max_seconds, a.time.median_period)
            if late:
                lines.append(late)
    yield from (f"{result.path.name}: {w}" for w in dict.fromkeys(lines))


def source_lines(result: EstimateResult) -> Iterator[str]:
    """What ``estimate -v`` adds: where the model came from and where each signal was read from."""
    log = result.axes[0].log
    yield from (f"  note: {note}" for note in log.notes if note.startswith("model parameters"))
    yield from (f"  {name:<17} <- {source}" for name, source in log.sources.items())


def comparison_lines(comp: Comparison, outdir: Path, written: list[str]) -> Iterator[str]:
    """The lines ``compare`` prints: one per log and estimator (its episode median, or a summary of
    its episode medians: each episode's is in metrics.csv), then the files."""
    for lc in comp.logs:
        yield from log_comparison_lines(lc, comp.estimators)
    yield from comparison_end_lines(comp, outdir, written)


def log_comparison_lines(lc: LogComparison, estimators: Sequence[str]) -> Iterator[str]:
    """The lines of one log of ``compare``, one per estimator of ``estimators`` (baseline last),
    printed as soon as that log is done."""
    for name in estimators:
        if name in lc.unavailable:  # its first clause says why (the whole reason is in summary.json)
            yield f"{lc.label}: {name} not run: {lc.unavailable[name].split('; ')[0]}"
            continue
        med = lc.metrics[name].get("episode_medians") or []
        error = lc.metrics[name].get("median_relative_error_pct")
        judged = "" if error is None else f", median error {format_pct(error)}"
        if not med:
            yield f"{lc.label}: {name} no contact"
        elif len(med) == 1:
            yield f"{lc.label}: {name} {'–' if med[0] is None else f'{med[0]:.0f}'} N/m{judged}"
        else:
            yield f"{lc.label}: {name} {_episodes_text(med)} over {len(med)} episodes{judged}"


def comparison_end_lines(comp: Comparison, outdir: Path, written: list[str]) -> Iterator[str]:
    """The last lines of ``compare``: the logs left out, then the files written."""
    for path, why in comp.skipped.items():
        yield f"left out {path}: {why}"
    drawn = (".png", ".pdf", ".svg")
    pictures = len({w.rsplit(".", 1)[0] for w in written if w.endswith(drawn)})  # each picture once, in any formats
    yield f"wrote {outdir}/ ({', '.join(w for w in written if not w.endswith(drawn))} and {pictures} picture(s))"


def _episodes_text(medians: list[float | None]) -> str:
    """``median 480 N/m (IQR 470–490, range 455–502)`` of the episodes with a median."""
    import numpy as np

    values = np.array([m for m in medians if m is not None], dtype=float)
    if values.size == 0:
        return "–"
    q1, q2, q3 = np.percentile(values, [25, 50, 75])
    return f"median {q2:.0f} N/m (IQR {q1:.0f}–{q3:.0f}, range {values.min():.0f}–{values.max():.0f})"


def palpation_line(done: SimulatedPalpation) -> str:
    """The line ``simulate --scenario palpation`` prints."""
    t, config = done.run.t, done.config
    where = "in its metadata" if done.fmt == "mcap" else f"in {sidecar_path(done.out).name}"
    rate = (t.shape[0] - 1) / float(t[-1] - t[0]) if t.shape[0] > 1 else 0.0
    return (
        f"wrote {done.out} ({t.shape[0]} samples at about {rate:.3g} Hz on irregular stamps, {t[-1]:.3g} s, "
        f"K = {config.stiffness:g} N/m, normal {config.tilt_deg:g}° from z"
        f"{', starting in contact' if config.start_in_contact else ''}) and how it was made {where}"
    )


def simulated_line(run: SimulatedRun, adapted_by: str | None) -> str:
    """The line ``simulate`` prints for one run."""
    result = run.result
    where = "in its metadata" if run.fmt == "mcap" else f"in {sidecar_path(run.out).name}"
    ksn = result.signals["nominal_stiffness"]
    adapted = f", adapted by {adapted_by}: K_sn {ksn[0]:g} -> {ksn[-1]:.6g} N/m" if adapted_by else ""
    return (
        f"wrote {run.out} ({result.t.shape[0]} samples, {result.t[-1]:.3g} s, "
        f"K_sn = {run.config.model.nominal_stiffness:g} N/m{adapted}) and its model parameters {where}"
    )


def suite_line(suite: str, result: SuiteResult, out: Path) -> str:
    """The line ``simulate --suite`` prints."""
    return (
        f"wrote {len(result.train)} training and {len(result.test)} test runs of {suite} "
        f"({result.samples_per_run} samples each) into {out}/ (train/, test/, suite.json)"
    )


def training_lines(model: AnneModel, report: TrainReport, out: Path) -> Iterator[str]:
    """The lines ``train-anne`` prints: one per K_T (the mean of its members), the notes, the file."""
    members = f" ({model.members} networks)" if model.members > 1 else ""
    for k in model.k_t.tolist():
        yield (
            f"ANN{k:g}{members}: {report.runs.get(k, 0)} runs, {report.samples.get(k, 0)} samples, "
            f"{report.epochs.get(k, 0)} epochs, RMSE {report.train_rmse.get(k, math.nan):.1f} N/m training, "
            f"{report.val_rmse.get(k, math.nan):.1f} N/m validation"
        )
    yield from (f"note: {note}" for note in report.notes)
    yield f"wrote {out} (K_s seen in training {model.k_s_range[0]:g} to {model.k_s_range[1]:g} N/m)"


def _topics_text(info: MessageLogInspection) -> Iterator[str]:
    yield (
        f"{info.log}: {info.format}, {len(info.topics)} topics, {info.messages} messages, "
        f"{info.duration_s:.4g} s" + (", model parameters in metadata" if info.metadata else "")
    )
    width = max([len(t.topic) for t in info.topics] + [5])
    twidth = max([len(t.type) for t in info.topics] + [4])
    yield f"  {'topic':<{width}}  {'type':<{twidth}}  {'count':>7}  {'rate':>10}  stamps"
    for t in info.topics:
        rate = f"{t.rate_hz:.4g} Hz" if t.rate_hz else "-"
        yield f"  {t.topic:<{width}}  {t.type:<{twidth}}  {t.count:>7}  {rate:>10}  {t.stamps}"
    periodic = [t for t in info.topics if t.periods is not None and t.periods.period_median_s is not None]
    if periodic:
        yield "periods (min / median / max):"
        yield from (f"  {t.topic:<{width}}  {_periods(t.periods)}" for t in periodic if t.periods)
    yield "numeric fields (paste into --signal NAME=PATH or [signals]):"
    for t in info.topics:
        yield from (f"  {f}" for f in t.numeric_fields)
        if t.problem:
            yield f"  {t.topic}: none listed, {t.problem}"


def _periods(p: StampStats) -> str:
    """``14.1 / 17 / 80 ms; 3 gaps over 1.5 x the median, the largest 80 ms``."""
    ms = f"{_ms(p.period_min_s)} / {_ms(p.period_median_s)} / {_ms(p.period_max_s)} ms"
    if not p.gaps:
        return f"{ms}; no gaps"
    return f"{ms}; {p.gaps} gap{'s' if p.gaps > 1 else ''} over 1.5 x the median, the largest {_ms(p.largest_gap_s)} ms"


def _ms(seconds: float | None) -> str:
    return "-" if seconds is None else f"{seconds * 1e3:.3g}"


def _csv_text(info: CsvInspection) -> Iterator[str]:
    rate = f"{info.rate_hz:.4g} Hz" if info.rate_hz else "unknown rate"
    yield f"{info.log}: CSV, {info.samples} samples at {rate}, {info.duration_s:.4g} s"
    yield f"time: {info.time_source}"
    if info.periods is not None and info.periods.period_median_s is not None:
        yield f"periods (min / median / max): {_periods(info.periods)}"
    yield "columns: " + ", ".join(info.columns)
    if info.comment_lines:
        yield f"comments: {info.comment_lines} line(s) before the header, skipped"


def inspect_text(info: CsvInspection | MessageLogInspection) -> str:
    """What ``inspect`` prints without ``--json``."""
    from stiffcli.app.inspect import CsvInspection, MessageLogInspection

    lines = list(_csv_text(info) if isinstance(info, CsvInspection) else _topics_text(info))
    if info.sidecar:
        lines.append(f"model parameters: {info.sidecar}")
    lines.append("signal map stiffcli would use:")
    lines.extend(f"  {name:<17} = {path}" for name, path in info.signal_map.items())
    if isinstance(info, MessageLogInspection) and info.problem:
        lines.append(f"  problem: {info.problem}")
    if isinstance(info, CsvInspection) and info.missing:
        lines.append("  not in the log: " + ", ".join(info.missing))
    if info.signal_map:
        lines.append("as a config:\n  [signals]")
        lines.extend(f'  {k} = "{v}"' for k, v in info.signal_map.items())
    return "\n".join(lines)
