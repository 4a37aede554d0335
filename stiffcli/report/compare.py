"""``stiffcli compare``: every estimator on every log, metrics, pictures and a self-contained report."""

from __future__ import annotations

import base64
import html
import json
import platform
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli import __version__
from stiffcli.config import dump_toml
from stiffcli.errors import ConfigError, StiffcliError, UnavailableSignalError
from stiffcli.io import find_logs
from stiffcli.io.atomic import staged_dir
from stiffcli.report.colours import ESTIMATOR_COLOURS, PNG_METADATA

__all__ = ["LogComparison", "Comparison", "find_logs", "compare_logs", "write_comparison"]

COMPARE_FILES = ("metrics.csv", "tracking.csv", "summary.json", "report.html", "report.md")


@dataclass
class LogComparison:
    """One log: every estimator's trace (or why it could not run) and its metrics."""

    path: Path
    label: str
    t: dict[str, np.ndarray] = field(default_factory=dict)
    estimates: dict[str, np.ndarray] = field(default_factory=dict)
    force: np.ndarray | None = None
    force_t: np.ndarray | None = None
    truth: np.ndarray | None = None
    reference: np.ndarray | None = None
    episodes: list[tuple[float, float]] = field(default_factory=list)
    metrics: dict[str, dict[str, Any]] = field(default_factory=dict)
    unavailable: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    config: dict[str, Any] = field(default_factory=dict)
    designed: np.ndarray | None = None
    tracking: dict[str, Any] | None = None


@dataclass
class Comparison:
    logs: list[LogComparison]
    estimators: list[str]
    baseline: str | None
    skipped: dict[str, str] = field(default_factory=dict)


_RESERVED = {"estimated_vs_true", "consistency", "report", "metrics", "summary", "tracking"}


def _labels(paths: Sequence[Path]) -> list[str]:
    """Short unique names for the logs: the stem; with the format where stems repeat; with the
    folder where that still repeats; never the name of a summary file."""

    def fmt(p: Path) -> str:
        return p.suffix.lstrip(".").lower() if p.suffix else "rosbag2"

    stems = [p.stem if p.suffix else p.name for p in paths]
    labels = [f"{s}-log" if s in _RESERVED else s for s in stems]
    labels = [f"{lab}-{fmt(p)}" if labels.count(lab) > 1 else lab for lab, p in zip(labels, paths, strict=True)]
    labels = [
        f"{p.resolve().parent.name}-{lab}" if labels.count(lab) > 1 else lab
        for lab, p in zip(labels, paths, strict=True)
    ]
    seen: dict[str, int] = {}
    out = []
    for lab in labels:
        seen[lab] = seen.get(lab, 0) + 1
        out.append(lab if labels.count(lab) == 1 else f"{lab}-{seen[lab]}")
    return out


def _compare_one(args: tuple[Path, str, tuple[str, ...], dict[str, Any]]) -> list[LogComparison]:
    """One log's comparison; with several axes (``--axis x,y,z``) one entry per axis, labelled
    ``<log>-<axis>``."""
    from stiffcli.pipeline import estimate_log
    from stiffcli.report.metrics import estimator_metrics

    path, label, names, options = args
    unavailable: dict[str, str] = {}
    try:  # one reading of the log serves every estimator ...
        results = [estimate_log(path, estimators=names, **options)]
    except UnavailableSignalError:  # ... unless one of them lacks a signal: then each on its own
        results = []
        for name in names:
            try:
                results.append(estimate_log(path, estimators=(name,), **options))
            except UnavailableSignalError as err:  # the log is fine, this estimator cannot run on it
                unavailable[name] = str(err)
    if results:
        axes = [r.axis for r in results[0].axes]
    else:
        axes = [a.strip() for a in str(options.get("axis") or "z").split(",")]
    several = len(axes) > 1
    outs = {ax: LogComparison(path=path, label=f"{label}-{ax}" if several else label) for ax in axes}
    for out in outs.values():
        out.unavailable.update(unavailable)
    for result in results:
        for on_axis in result.axes:
            out, log = outs[on_axis.axis], on_axis.log
            truth = log.signals.get("stiffness")
            if truth is not None and not np.isfinite(truth).all():
                truth = None
            if out.force is None:
                out.force_t, out.force = log.t, log.signals["force"]
                out.reference = log.signals.get("reference")
                out.truth = truth
                out.episodes = [(float(log.t[e.start]), float(log.t[e.stop - 1])) for e in on_axis.episodes]
                out.notes = list(log.notes)
                out.config = on_axis.config.tables()
                out.designed, out.tracking = _tracking(log, on_axis.config)
            for trace in on_axis.traces:
                out.t[trace.name] = log.t
                out.estimates[trace.name] = trace.estimate
                out.metrics[trace.name] = estimator_metrics(
                    log.t, trace.estimate, force=log.signals["force"], truth=truth, episodes=on_axis.episodes
                )
    return list(outs.values())


def _tracking(log: Any, config: Any) -> tuple[np.ndarray | None, dict[str, Any] | None]:
    """Force tracking against the designed response, for logs with the input force."""
    from stiffcli.report.tracking import designed_response, tracking_metrics

    if "reference" not in log.signals or not np.isfinite(log.signals["reference"]).all():
        return None, None
    designed = designed_response(log.signals["reference"], config.model)
    metrics = tracking_metrics(log.signals, config.model, designed=designed)
    ksn = log.signals.get("nominal_stiffness")
    adapt = log.meta.get("simulate", {}).get("adapt") if isinstance(log.meta.get("simulate"), dict) else None
    table = {
        "adapted_by": str(adapt) if metrics.adapted and adapt else ("yes" if metrics.adapted else "no"),
        "n_retunes": metrics.n_retunes,
        "K_sn_start": float(ksn[0]) if ksn is not None and ksn.shape[0] else config.model.nominal_stiffness,
        "K_sn_end": float(ksn[-1]) if ksn is not None and ksn.shape[0] else config.model.nominal_stiffness,
        "rms_error_N": metrics.rms_error,
        "max_error_N": metrics.max_error,
    }
    return designed, table


def compare_logs(
    paths: Sequence[Path],
    *,
    estimators: Sequence[str],
    baseline: str | None,
    options: dict[str, Any] | None = None,
    jobs: int = 1,
    skip_bad: bool = False,
    progress: Callable[[str], None] | None = None,
) -> Comparison:
    """Run every estimator (and the baseline) on every log; logs in parallel with ``jobs`` processes.

    An estimator that lacks a signal on a log is reported as unavailable there. A log that cannot be
    read stops the comparison, or with ``skip_bad`` is left out and reported.

    Raises:
        StiffcliError: for a log that cannot be read (without ``skip_bad``), or unknown estimators.
    """
    from stiffcli.pipeline import ESTIMATORS

    names = tuple(dict.fromkeys([*estimators, *([baseline] if baseline else [])]))
    for name in names:
        if name not in ESTIMATORS:
            raise ConfigError(f"unknown estimator {name!r}; available: {', '.join(ESTIMATORS)}")
    if jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {jobs}")
    _check_estimators(names, dict(options or {}))
    logs = find_logs(paths)
    tasks = [(p, label, names, dict(options or {})) for p, label in zip(logs, _labels(logs), strict=True)]
    results: list[LogComparison] = []
    skipped: dict[str, str] = {}

    def take(task: tuple[Path, str, tuple[str, ...], dict[str, Any]], run: Callable[[], list[LogComparison]]) -> None:
        try:
            results.extend(run())
        except StiffcliError as err:
            if not skip_bad:
                raise
            skipped[str(task[0])] = str(err)
        if progress:
            progress(task[1])

    if jobs == 1 or len(tasks) == 1:
        for task in tasks:
            take(task, lambda task=task: _compare_one(task))  # type: ignore[misc]
    else:
        with ProcessPoolExecutor(max_workers=min(jobs, len(tasks))) as pool:
            futures = [pool.submit(_compare_one, task) for task in tasks]
            for task, future in zip(tasks, futures, strict=True):
                take(task, future.result)
    order = {str(t[0]): i for i, t in enumerate(tasks)}
    results.sort(key=lambda r: order[str(r.path)])
    if not results:
        raise StiffcliError("no log could be compared: " + "; ".join(skipped.values()))
    return Comparison(logs=results, estimators=list(names), baseline=baseline, skipped=skipped)


def _check_estimators(names: Sequence[str], options: dict[str, Any]) -> None:
    """Build every estimator once from the config alone, so a bad parameter or a missing ANNE model
    stops the comparison before any log is read (instead of failing on every log)."""
    from dataclasses import replace

    from stiffcli.config import config_from_tables, load_toml
    from stiffcli.pipeline import make_estimator

    path = options.get("config_path")
    config = config_from_tables(load_toml(path) if path else {})
    if options.get("anne_model") is not None:
        config = replace(config, anne=replace(config.anne, model=str(options["anne_model"])))
    for name in names:
        make_estimator(name, config)


def _metric_rows(comp: Comparison) -> list[dict[str, Any]]:
    rows = []
    for lc in comp.logs:
        for name in comp.estimators:
            row: dict[str, Any] = {
                "log": lc.label,
                "path": str(lc.path),
                "estimator": name,
                "role": "baseline" if name == comp.baseline else "estimator",
            }
            if name in lc.unavailable:
                row["available"] = False
                row["reason"] = lc.unavailable[name]
            else:
                row["available"] = True
                row["reason"] = ""
                for key, value in lc.metrics[name].items():
                    row[key] = (
                        ";".join("" if v is None else f"{v:.6g}" for v in value) if isinstance(value, list) else value
                    )
            rows.append(row)
    return rows


def _metrics_csv(rows: list[dict[str, Any]]) -> str:
    import pandas as pd

    return pd.DataFrame(rows).to_csv(index=False, lineterminator="\n")


def _versions() -> dict[str, str]:
    out = {"stiffcli": __version__, "python": platform.python_version()}
    for pkg in ("numpy", "scipy", "pandas", "matplotlib", "mcap", "rosbags"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return out


_COLOURS = ESTIMATOR_COLOURS


def _plot_log(path: Path, lc: LogComparison) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = 3 if lc.truth is not None else 2
    fig, axes = plt.subplots(rows, 1, sharex=True, figsize=(9, 2.4 * rows + 0.8), constrained_layout=True)
    ax_f, ax_k = axes[0], axes[1]
    for a, b in lc.episodes:
        for ax in axes:
            ax.axvspan(a, b, color="0.93", lw=0, zorder=0)
    if lc.force_t is not None and lc.force is not None:
        if lc.reference is not None:
            ax_f.plot(lc.force_t, lc.reference, color="0.45", ls="--", lw=1.1, label="input force $f_k$")
        ax_f.plot(lc.force_t, lc.force, color="#ff7f0e", lw=0.9, label="measured force $y_k$")
    ax_f.set_ylabel("force [N]")
    ax_f.legend(fontsize=8, frameon=False, loc="best")
    ax_f.set_title(f"{lc.label}: estimates", fontsize=10, loc="left")
    shown = []
    for name, k in lc.estimates.items():
        ax_k.plot(lc.t[name], k, lw=1.1, color=_COLOURS.get(name), label=name)
        shown.append(k[np.isfinite(k)])
    if lc.truth is not None and lc.force_t is not None:
        ax_k.plot(lc.force_t, lc.truth, color="k", ls="--", lw=1.2, label="true $K_s$")
        shown.append(lc.truth)
    values = np.concatenate(shown) if shown else np.array([0.0, 1.0])
    lo, hi = np.percentile(values, [1, 99]) if values.size else (0.0, 1.0)
    span = max(hi - lo, 0.1 * max(abs(hi), 1.0))
    ax_k.set_ylim(min(0.0, lo - 0.1 * span), hi + 0.15 * span)
    ax_k.set_ylabel("stiffness [N/m]")
    ax_k.legend(fontsize=8, frameon=False, loc="best")
    if rows == 3 and lc.truth is not None and lc.force_t is not None:
        ax_e = axes[2]
        for name, k in lc.estimates.items():
            truth = np.interp(lc.t[name], lc.force_t, lc.truth)
            with np.errstate(divide="ignore", invalid="ignore"):
                rel = np.where(truth > 0, 100 * (k - truth) / truth, np.nan)
            ax_e.plot(lc.t[name], rel, lw=1.0, color=_COLOURS.get(name), label=name)
        ax_e.axhspan(-5, 5, color="#2ca02c", alpha=0.08, lw=0)
        ax_e.set_ylim(-50, 50)
        ax_e.set_ylabel("error [%]")
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.savefig(path, dpi=110, metadata=PNG_METADATA)
    plt.close(fig)


def _plot_tracking(path: Path, logs: Sequence[LogComparison]) -> None:
    """One panel per log: input force, designed response and measured force."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        len(logs), 1, figsize=(9, 2.3 * len(logs) + 0.6), squeeze=False, constrained_layout=True, sharex=True
    )
    for ax, lc in zip(axes[:, 0], logs, strict=True):
        tr = lc.tracking or {}
        if lc.force_t is not None and lc.reference is not None:
            ax.plot(lc.force_t, lc.reference, color="0.55", ls="--", lw=1.0, label="input force $f_k$")
        if lc.force_t is not None and lc.designed is not None:
            ax.plot(lc.force_t, lc.designed, color="k", lw=1.2, label="designed response")
        if lc.force_t is not None and lc.force is not None:
            ax.plot(lc.force_t, lc.force, color="#ff7f0e", lw=0.8, label="measured force $y_k$")
        adapted = tr.get("adapted_by", "no")
        ax.set_title(
            f"{lc.label}: K_sn {'adapted by ' + adapted if adapted != 'no' else 'fixed'}, "
            f"RMS error {tr.get('rms_error_N', float('nan')):.3g} N, max {tr.get('max_error_N', float('nan')):.3g} N",
            fontsize=9,
            loc="left",
        )
        if lc.designed is not None and lc.designed.size:
            lo, hi = float(np.min(lc.designed)), float(np.max(lc.designed))
            span = max(hi - lo, 1.0)
            ax.set_ylim(lo - 0.6 * span, hi + 0.6 * span)  # a diverging run does not hide the others' scale
        ax.set_ylabel("force [N]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, frameon=False, loc="best")
    axes[-1, 0].set_xlabel("time [s]")
    fig.savefig(path, dpi=110, metadata=PNG_METADATA)
    plt.close(fig)


def _plot_scatter(path: Path, comp: Comparison) -> bool:
    """Episode medians against the true stiffness (thesis Figs. 7.11/7.15); False if no truth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    points: dict[str, list[tuple[float, float]]] = {}
    for lc in comp.logs:
        if lc.truth is None or lc.force_t is None:
            continue
        for name, k in lc.estimates.items():
            truth_here = np.interp(lc.t[name], lc.force_t, lc.truth)
            for a, b in lc.episodes:
                inside = np.flatnonzero((lc.t[name] >= a) & (lc.t[name] <= b))
                # one point per stretch of constant true stiffness (a heterogeneous object gives several)
                for part in np.split(inside, np.flatnonzero(np.diff(truth_here[inside]) != 0) + 1):
                    if part.size >= 10 and truth_here[part[0]] > 0:
                        points.setdefault(name, []).append((float(truth_here[part[0]]), float(np.median(k[part]))))
    if not points:
        return False
    fig, ax = plt.subplots(figsize=(5.6, 5), constrained_layout=True)
    top = max(max(max(x, y) for x, y in pts) for pts in points.values())
    ax.plot([0, top * 1.1], [0, top * 1.1], color="0.6", lw=1, ls="--", label="estimate = truth")
    ax.fill_between(
        [0, top * 1.1], [0, top * 1.1 * 0.95], [0, top * 1.1 * 1.05], color="#2ca02c", alpha=0.1, lw=0, label="±5 %"
    )
    markers = "osD^v<>"
    for i, (name, pts) in enumerate(points.items()):
        x, y = zip(*pts, strict=True)
        ax.scatter(x, y, s=28, marker=markers[i % len(markers)], color=_COLOURS.get(name), label=name, zorder=3)
    ax.set_xlabel("true stiffness [N/m]")
    ax.set_ylabel("estimated stiffness [N/m] (median over the stretch)")
    ax.set_xlim(0, top * 1.1)
    ax.set_ylim(0, top * 1.1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, frameon=False, loc="upper left")
    ax.set_title("estimated against true stiffness", fontsize=10, loc="left")
    fig.savefig(path, dpi=110, metadata=PNG_METADATA)
    plt.close(fig)
    return True


def _plot_consistency(path: Path, comp: Comparison) -> bool:
    """Per-episode medians of every estimator on logs with several episodes; False if none."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = [
        (lc, name)
        for lc in comp.logs
        for name in comp.estimators
        if name in lc.metrics and len(lc.metrics[name].get("episode_medians") or []) >= 2
    ]
    if not groups:
        return False
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(groups) + 2), 4), constrained_layout=True)
    x = 0.0
    ticks, labels = [], []
    for lc, name in groups:
        medians = lc.metrics[name]["episode_medians"]
        width = 0.8 / len(medians)
        for j, m in enumerate(medians):
            if m is None:
                continue
            ax.bar(x + j * width, m, width=width * 0.9, color=_COLOURS.get(name), alpha=0.55 + 0.45 * (j % 2))
        ticks.append(x + 0.4 - width / 2)
        labels.append(f"{lc.label}\n{name}")
        x += 1.2
    ax.set_xticks(ticks, labels, fontsize=7)
    ax.set_ylabel("episode median estimate [N/m]")
    ax.set_title("consistency across contact episodes (one bar per episode)", fontsize=10, loc="left")
    ax.grid(alpha=0.3, axis="y")
    fig.savefig(path, dpi=110, metadata=PNG_METADATA)
    plt.close(fig)
    return True


def _fmt(value: Any) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return ", ".join("–" if v is None else f"{v:.4g}" for v in value)
    return str(value)


_TABLE_KEYS = (
    "time_to_band_s",
    "steady_state_error",
    "rmse",
    "median_relative_error",
    "episodes",
    "consistency_ratio",
    "spurious_free_space",
    "episode_medians",
)
_HEADERS = {
    "time_to_band_s": "time to ±5 % [s]",
    "steady_state_error": "steady-state error",
    "rmse": "RMSE [N/m]",
    "median_relative_error": "median rel. error",
    "episodes": "contact episodes",
    "consistency_ratio": "consistency (max/min)",
    "spurious_free_space": "free space > 50 N/m",
    "episode_medians": "episode medians [N/m]",
}
_DEFINITIONS = (
    ("time to ±5 %", "from the start of the first contact until the estimate enters ±5 % of the truth and stays"),
    ("steady-state error", "|median estimate − truth| / truth over the last 20 % of each contact, averaged"),
    ("RMSE, median rel. error", "over contact samples where the truth is known"),
    ("consistency (max/min)", "largest over smallest episode median: 1 means every contact with the object agrees"),
    (
        "free space > 50 N/m",
        "share of samples outside contact whose estimate exceeds 50 N/m in magnitude (a held value counts)",
    ),
    ("episode medians", "median estimate in each contact episode (contact: |force| above 0.5 N, with hysteresis)"),
)


_TRACKING_NOTE = (
    "RMS and largest difference between the measured force and the designed critically damped response "
    "to the input force (the force a matched K_sn would give); tracking.csv has the numbers."
)


def _tracking_table(comp: Comparison) -> tuple[list[str], list[list[str]]] | None:
    rows = [(lc.label, lc.tracking) for lc in comp.logs if lc.tracking is not None]
    if not rows:
        return None
    head = ["log", "K_sn adapted by", "retunes", "K_sn start → end [N/m]", "RMS error [N]", "max error [N]"]
    body = [
        [
            label,
            str(t["adapted_by"]),
            str(t["n_retunes"]),
            f"{t['K_sn_start']:.4g} → {t['K_sn_end']:.4g}",
            _fmt(t["rms_error_N"]),
            _fmt(t["max_error_N"]),
        ]
        for label, t in rows
    ]
    return head, body


def _intro(comp: Comparison) -> str:
    compared = [e for e in comp.estimators if e != comp.baseline]
    text = f"{len(comp.logs)} log(s); estimators: {', '.join(compared)}"
    return text + (f"; position-based baseline: {comp.baseline}." if comp.baseline else ".")


def _table(rows: list[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    head = ["log", "estimator", *(_HEADERS[k] for k in _TABLE_KEYS)]
    body = []
    for r in rows:
        if not r["available"]:
            body.append([r["log"], r["estimator"], f"not run: {r['reason']}", *[""] * (len(_TABLE_KEYS) - 1)])
        else:
            body.append(
                [
                    r["log"],
                    r["estimator"] + (" (baseline)" if r["role"] == "baseline" else ""),
                    *[_fmt(r.get(k)) if not isinstance(r.get(k), str) else r.get(k, "") for k in _TABLE_KEYS],
                ]
            )
    return head, body


def write_comparison(comp: Comparison, outdir: Path, *, force: bool = False, plots: bool = True) -> list[str]:
    """Write metrics.csv, summary.json, report.html (images embedded) and report.md with its images.

    Returns the names of the files written. Raises OutputError as ``staged_dir`` does.
    """
    rows = _metric_rows(comp)
    versions = _versions()
    summary = {
        "stiffcli_version": __version__,
        "versions": versions,
        "estimators": comp.estimators,
        "baseline": comp.baseline,
        "logs": [
            {
                "log": lc.label,
                "path": str(lc.path),
                "metrics": lc.metrics,
                "unavailable": lc.unavailable,
                "notes": lc.notes,
                "config": lc.config,
                "tracking": lc.tracking,
            }
            for lc in comp.logs
        ],
        "skipped": comp.skipped,
    }
    written: list[str] = []
    pictures = tuple(f"{lc.label}.png" for lc in comp.logs)
    owned = (
        COMPARE_FILES
        + ("estimated_vs_true.png", "consistency.png", "tracking.png")
        + pictures
        + _previous_pictures(outdir)
    )
    tracked = [lc for lc in comp.logs if lc.tracking is not None]
    with staged_dir(outdir, force=force, owned=owned) as tmp:
        (tmp / "metrics.csv").write_text(_metrics_csv(rows))
        if tracked:
            (tmp / "tracking.csv").write_text(
                _metrics_csv([{"log": lc.label, **(lc.tracking or {})} for lc in tracked])
            )
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False, default=_json) + "\n")
        images: list[tuple[str, str]] = []
        if plots:
            if _plot_scatter(tmp / "estimated_vs_true.png", comp):
                images.append(("estimated_vs_true.png", "Estimated against true stiffness"))
            if _plot_consistency(tmp / "consistency.png", comp):
                images.append(("consistency.png", "Consistency across contact episodes"))
            if tracked:
                _plot_tracking(tmp / "tracking.png", tracked)
                images.append(("tracking.png", "Force tracking against the designed response"))
            for lc in comp.logs:
                _plot_log(tmp / f"{lc.label}.png", lc)
                images.append((f"{lc.label}.png", f"{lc.label}"))
        (tmp / "report.md").write_text(_markdown(comp, rows, images, versions))
        (tmp / "report.html").write_text(_html(comp, rows, images, versions, tmp))
        written = sorted(p.name for p in tmp.iterdir())
    return written


def _previous_pictures(outdir: Path) -> tuple[str, ...]:
    """Per-log pictures of an earlier comparison in ``outdir`` (from its summary.json), so that a
    forced rerun does not leave them beside the new ones."""
    try:
        old = json.loads((outdir / "summary.json").read_text())
        return tuple(f"{entry['log']}.png" for entry in old.get("logs", []))
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return ()


def _json(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _config_text(comp: Comparison) -> str:
    first = comp.logs[0].config if comp.logs else {}
    return dump_toml(first) if first else ""


def _markdown(
    comp: Comparison, rows: list[dict[str, Any]], images: list[tuple[str, str]], versions: dict[str, str]
) -> str:
    head, body = _table(rows)
    lines = [
        "# stiffcli comparison",
        "",
        _intro(comp),
        "",
        "## Metrics",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
        *("| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in body),
        "",
        *(f"- **{name}**: {text}" for name, text in _DEFINITIONS),
        "",
        "The numbers behind every picture are in metrics.csv (definitions: docs/baselines.md).",
        "",
    ]
    tracking = _tracking_table(comp)
    if tracking:
        head_t, body_t = tracking
        lines += [
            "## Force tracking against the designed response",
            "",
            "| " + " | ".join(head_t) + " |",
            "|" + "---|" * len(head_t),
            *("| " + " | ".join(row) + " |" for row in body_t),
            "",
            _TRACKING_NOTE,
            "",
        ]
    if comp.skipped:
        lines += ["## Logs left out", "", *(f"- {p}: {why}" for p, why in comp.skipped.items()), ""]
    for name, title in images:
        lines += [f"## {title}", "", f"![{title}]({name})", ""]
    lines += [
        "## Configuration (first log)",
        "",
        "```toml",
        _config_text(comp).rstrip(),
        "```",
        "",
        "## Versions",
        "",
        *(f"- {k} {v}" for k, v in versions.items()),
        "",
    ]
    return "\n".join(lines)


def _html(
    comp: Comparison, rows: list[dict[str, Any]], images: list[tuple[str, str]], versions: dict[str, str], folder: Path
) -> str:
    head, body = _table(rows)
    esc = html.escape
    table = "<table><thead><tr>" + "".join(f"<th>{esc(h)}</th>" for h in head) + "</tr></thead><tbody>"
    for row in body:
        table += "<tr>" + "".join(f"<td>{esc(c)}</td>" for c in row) + "</tr>"
    table += "</tbody></table>"
    figures = ""
    for name, title in images:
        data = base64.b64encode((folder / name).read_bytes()).decode()
        figures += (
            f'<figure><img alt="{esc(title)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{esc(title)}</figcaption></figure>\n"
        )
    skipped = ""
    if comp.skipped:
        skipped = (
            "<h2>Logs left out</h2><ul>"
            + "".join(f"<li>{esc(p)}: {esc(why)}</li>" for p, why in comp.skipped.items())
            + "</ul>"
        )
    notes = "".join(f"<li><b>{esc(lc.label)}</b>: {esc('; '.join(lc.notes))}</li>" for lc in comp.logs if lc.notes)
    tracking_html = ""
    tracking = _tracking_table(comp)
    if tracking:
        head_t, body_t = tracking
        tracking_html = (
            "<h2>Force tracking against the designed response</h2><table><thead><tr>"
            + "".join(f"<th>{esc(h)}</th>" for h in head_t)
            + "</tr></thead><tbody>"
            + "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in row) + "</tr>" for row in body_t)
            + f"</tbody></table><p>{esc(_TRACKING_NOTE)}</p>"
        )
    vers = ", ".join(f"{esc(k)} {esc(v)}" for k, v in versions.items())
    definitions = "".join(f"<li><b>{esc(name)}</b>: {esc(text)}</li>" for name, text in _DEFINITIONS)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>stiffcli comparison</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }}
table {{ border-collapse: collapse; font-size: 13px; }} th, td {{ border: 1px solid #ccc; padding: 3px 6px; }}
th {{ background: #f3f3f3; }} td {{ text-align: right; }} td:first-child, td:nth-child(2) {{ text-align: left; }}
figure {{ margin: 1.5em 0; }} img {{ max-width: 100%; }} pre {{ background: #f7f7f7; padding: 1em; }}
</style></head><body>
<h1>stiffcli comparison</h1>
<p>{esc(_intro(comp))}</p>
<h2>Metrics</h2>
{table}
<ul>{definitions}</ul>
<p>The numbers behind every picture are in metrics.csv (definitions: docs/baselines.md).</p>
{tracking_html}
{skipped}
<h2>Pictures</h2>
{figures}
<h2>Notes</h2><ul>{notes or "<li>none</li>"}</ul>
<h2>Configuration (first log)</h2><pre>{esc(_config_text(comp))}</pre>
<h2>Versions</h2><p>{vers}</p>
</body></html>
"""
