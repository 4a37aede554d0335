"""The pictures of ``stiffcli compare``: one per log, force tracking, estimated against true
stiffness and per-episode consistency.

What each picture draws is bounded by its size in pixels, not by the log's samples or episodes:
lines go through their min/max envelope per pixel column (``stiffcli.report.plot.envelope``),
contact episodes are shaded as one collection of spans at least a pixel apart, points closer than
a pixel are drawn once, and the episodes of a log are summarised as one box per estimator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stiffcli.app.compare import Comparison, LogComparison
from stiffcli.report.colours import ESTIMATOR_COLOURS, PNG_METADATA
from stiffcli.report.plot import envelope, merge_spans

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "consistency_figure",
    "log_figure",
    "plot_consistency",
    "plot_log",
    "plot_scatter",
    "plot_tracking",
    "scatter_figure",
    "tracking_figure",
]

_DPI = 110
_LOG_WIDTH_IN = 9.0  # the per-log and the tracking pictures


def _pyplot():  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Figure, path: Path) -> None:
    fig.savefig(path, dpi=_DPI, metadata=PNG_METADATA)
    _pyplot().close(fig)


def _columns(fig: Figure) -> int:
    """The figure's width in pixels: at least one envelope bucket per pixel column of any panel."""
    return math.ceil(fig.get_figwidth() * _DPI)


def _margins(fig: Figure, *, hspace: float) -> None:
    """Fixed margins [in] rather than a layout engine, which would draw the whole figure twice."""
    width, height = fig.get_size_inches()
    fig.subplots_adjust(
        left=0.8 / width, right=1 - 0.15 / width, bottom=0.5 / height, top=1 - 0.3 / height, hspace=hspace
    )


def _line(ax: Axes, t: np.ndarray, y: np.ndarray, columns: int, **style: object) -> None:
    tt, yy = envelope(np.asarray(t, dtype=float), np.asarray(y, dtype=float), columns)
    ax.plot(tt, yy, **style)  # type: ignore[arg-type]


def _shade(axes: Sequence[Axes], episodes: Sequence[tuple[float, float]], t: np.ndarray | None, columns: int) -> None:
    """The contact episodes as one collection per panel, spans closer than a pixel joined."""
    if not episodes:
        return
    duration = float(t[-1] - t[0]) if t is not None and t.shape[0] > 1 else 0.0
    spans = [(a, b - a) for a, b in merge_spans(episodes, duration / columns)]
    for ax in axes:
        ax.broken_barh(spans, (0, 1), transform=ax.get_xaxis_transform(), color="0.93", lw=0, zorder=0)


def plot_log(path: Path, lc: LogComparison) -> None:
    """Write ``log_figure(lc)`` to ``path`` (PNG)."""
    _save(log_figure(lc), path)


def log_figure(lc: LogComparison) -> Figure:
    """One log: force above, the estimates (and the truth) below, their error against the truth."""
    rows = 3 if lc.truth is not None else 2
    fig, axes = _pyplot().subplots(rows, 1, sharex=True, figsize=(_LOG_WIDTH_IN, 2.4 * rows + 0.8))
    _margins(fig, hspace=0.08)
    columns = _columns(fig)
    ax_f, ax_k = axes[0], axes[1]
    _shade(axes, lc.episodes, lc.force_t, columns)
    # "best" weighs every shaded span at every candidate place: with many episodes, pick a corner
    where = "best" if len(lc.episodes) <= 20 else "upper right"
    if lc.force_t is not None and lc.force is not None:
        if lc.reference is not None:
            _line(ax_f, lc.force_t, lc.reference, columns, color="0.45", ls="--", lw=1.1, label="input force $f_k$")
        _line(ax_f, lc.force_t, lc.force, columns, color="#ff7f0e", lw=0.9, label="measured force $y_k$")
    ax_f.set_ylabel("force [N]")
    ax_f.legend(fontsize=8, frameon=False, loc=where)
    ax_f.set_title(f"{lc.label}: estimates", fontsize=10, loc="left")
    shown = []
    for name, k in lc.estimates.items():
        _line(ax_k, lc.t[name], k, columns, lw=1.1, color=ESTIMATOR_COLOURS.get(name), label=name)
        shown.append(k[np.isfinite(k)])
    if lc.truth is not None and lc.force_t is not None:
        _line(ax_k, lc.force_t, lc.truth, columns, color="k", ls="--", lw=1.2, label="true $K_s$")
        shown.append(lc.truth)
    ax_k.set_ylim(*_limits(shown))
    ax_k.set_ylabel("stiffness [N/m]")
    ax_k.legend(fontsize=8, frameon=False, loc=where)
    if rows == 3 and lc.truth is not None and lc.force_t is not None:
        _error_panel(axes[2], lc, lc.force_t, lc.truth, columns)
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    return fig


def _limits(shown: list[np.ndarray]) -> tuple[float, float]:
    values = np.concatenate(shown) if shown else np.array([0.0, 1.0])
    lo, hi = np.percentile(values, [1, 99]) if values.size else (0.0, 1.0)
    span = max(hi - lo, 0.1 * max(abs(hi), 1.0))
    return min(0.0, lo - 0.1 * span), hi + 0.15 * span


def _error_panel(ax_e: Axes, lc: LogComparison, force_t: np.ndarray, truth_t: np.ndarray, columns: int) -> None:
    """Each estimate's error relative to the truth [%], where the truth is positive."""
    for name, k in lc.estimates.items():
        truth = np.interp(lc.t[name], force_t, truth_t)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(truth > 0, 100 * (k - truth) / truth, np.nan)
        _line(ax_e, lc.t[name], rel, columns, lw=1.0, color=ESTIMATOR_COLOURS.get(name), label=name)
    ax_e.axhspan(-5, 5, color="#2ca02c", alpha=0.08, lw=0)
    ax_e.set_ylim(-50, 50)
    ax_e.set_ylabel("error [%]")


def plot_tracking(path: Path, logs: Sequence[LogComparison]) -> None:
    """Write ``tracking_figure(logs)`` to ``path`` (PNG)."""
    _save(tracking_figure(logs), path)


def tracking_figure(logs: Sequence[LogComparison]) -> Figure:
    """One panel per log: input force, designed response and measured force."""
    fig, axes = _pyplot().subplots(
        len(logs),
        1,
        figsize=(_LOG_WIDTH_IN, 2.3 * len(logs) + 0.6),
        squeeze=False,
        sharex=True,
    )
    _margins(fig, hspace=0.3)
    columns = _columns(fig)
    for ax, lc in zip(axes[:, 0], logs, strict=True):
        tr = lc.tracking or {}
        if lc.force_t is not None and lc.reference is not None:
            _line(ax, lc.force_t, lc.reference, columns, color="0.55", ls="--", lw=1.0, label="input force $f_k$")
        if lc.force_t is not None and lc.designed is not None:
            _line(ax, lc.force_t, lc.designed, columns, color="k", lw=1.2, label="designed response")
        if lc.force_t is not None and lc.force is not None:
            _line(ax, lc.force_t, lc.force, columns, color="#ff7f0e", lw=0.8, label="measured force $y_k$")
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
    return fig


def _thin(x: np.ndarray, y: np.ndarray, x_step: float, y_step: float) -> tuple[np.ndarray, np.ndarray]:
    """The points of ``(x, y)`` less one of every two that fall in the same cell of ``x_step`` by
    ``y_step`` (at most a pixel: a marker drawn there again would not change the picture), in
    their order."""
    if x.size == 0 or x_step <= 0 or y_step <= 0:
        return x, y
    cells = np.stack([np.floor(x / x_step), np.floor(y / y_step)], axis=1)
    _, first = np.unique(cells, axis=0, return_index=True)
    keep = np.sort(first)
    return x[keep], y[keep]


def _stretch_points(lc: LogComparison, name: str) -> list[tuple[float, float]]:
    """(truth, median estimate) of each stretch of constant true stiffness of at least 10 samples
    in each contact episode (a heterogeneous object gives several per episode)."""
    if lc.truth is None or lc.force_t is None:
        return []
    t, k = lc.t[name], lc.estimates[name]
    truth_here = np.interp(t, lc.force_t, lc.truth)
    points = []
    for a, b in lc.episodes:  # the stamps are sorted: each episode is one slice of them
        inside = np.arange(np.searchsorted(t, a, "left"), np.searchsorted(t, b, "right"))
        for part in np.split(inside, np.flatnonzero(np.diff(truth_here[inside]) != 0) + 1):
            if part.size >= 10 and truth_here[part[0]] > 0:
                points.append((float(truth_here[part[0]]), float(np.median(k[part]))))
    return points


def _save_if(fig: Figure | None, path: Path) -> bool:
    """Save ``fig`` to ``path`` (PNG) if there is one; whether it was."""
    if fig is None:
        return False
    _save(fig, path)
    return True


def plot_scatter(path: Path, comp: Comparison) -> bool:
    """Write ``scatter_figure(comp)`` to ``path`` (PNG); False (nothing written) if no log has a truth."""
    return _save_if(scatter_figure(comp), path)


def scatter_figure(comp: Comparison) -> Figure | None:
    """Episode medians against the true stiffness (thesis Figs. 7.11/7.15); None if no truth."""
    points: dict[str, list[tuple[float, float]]] = {}
    for lc in comp.logs:
        for name in lc.estimates:
            points.setdefault(name, []).extend(_stretch_points(lc, name))
    points = {name: pts for name, pts in points.items() if pts}
    if not points:
        return None
    fig, ax = _pyplot().subplots(figsize=(5.6, 5), constrained_layout=True)
    top = max(max(max(x, y) for x, y in pts) for pts in points.values())
    ax.plot([0, top * 1.1], [0, top * 1.1], color="0.6", lw=1, ls="--", label="estimate = truth")
    ax.fill_between(
        [0, top * 1.1], [0, top * 1.1 * 0.95], [0, top * 1.1 * 1.05], color="#2ca02c", alpha=0.1, lw=0, label="±5 %"
    )
    markers = "osD^v<>"
    cell = top * 1.1 / max(_columns(fig), math.ceil(fig.get_figheight() * _DPI))
    for i, (name, pts) in enumerate(points.items()):
        xy = np.array(pts)
        x, y = _thin(xy[:, 0], xy[:, 1], cell, cell)
        colour = ESTIMATOR_COLOURS.get(name)
        ax.scatter(x, y, s=28, marker=markers[i % len(markers)], color=colour, label=name, zorder=3)
    ax.set_xlabel("true stiffness [N/m]")
    ax.set_ylabel("estimated stiffness [N/m] (median over the stretch)")
    ax.set_xlim(0, top * 1.1)
    ax.set_ylim(0, top * 1.1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, frameon=False, loc="upper left")
    ax.set_title("estimated against true stiffness", fontsize=10, loc="left")
    return fig


def plot_consistency(path: Path, comp: Comparison) -> bool:
    """Write ``consistency_figure(comp)`` to ``path`` (PNG); False (nothing written) if no log has
    several episodes."""
    return _save_if(consistency_figure(comp), path)


def consistency_figure(comp: Comparison) -> Figure | None:
    """Per-episode medians of every estimator on logs with several episodes, one box each (median,
    quartiles, whiskers to the smallest and largest) with the episodes as points in their order
    across it; None if no log has several episodes."""
    groups = [
        (lc, name, np.array([m for m in lc.metrics[name].get("episode_medians") or [] if m is not None], dtype=float))
        for lc in comp.logs
        for name in comp.estimators
        if name in lc.metrics and len(lc.metrics[name].get("episode_medians") or []) >= 2
    ]
    if not groups:
        return None
    fig, ax = _pyplot().subplots(figsize=(max(6.0, 0.9 * len(groups) + 2), 4), constrained_layout=True)
    values = np.concatenate([m for _, _, m in groups])
    y_step = (float(np.ptp(values)) if values.size else 0.0) / math.ceil(fig.get_figheight() * _DPI)
    x_step = 1.2 * len(groups) / _columns(fig)
    labels = []
    for i, (lc, name, medians) in enumerate(groups):
        x, colour = 1.2 * i, ESTIMATOR_COLOURS.get(name)
        if medians.size:
            ax.boxplot(
                medians,
                positions=[x],
                widths=0.7,
                whis=(0, 100),
                showfliers=False,
                patch_artist=True,
                boxprops={"facecolor": colour, "alpha": 0.35},
                medianprops={"color": "k"},
            )
            across = x - 0.3 + 0.6 * np.arange(medians.size) / max(medians.size - 1, 1)
            ax.scatter(*_thin(across, medians, x_step, y_step or 1.0), s=6, color=colour, zorder=3)
        labels.append(f"{lc.label}\n{name} ({medians.size})")
    ax.set_xticks([1.2 * i for i in range(len(groups))], labels, fontsize=7)
    ax.set_ylabel("episode median estimate [N/m]")
    title = "consistency across contact episodes\nbox: quartiles, whiskers: range; dots: each episode, in order"
    ax.set_title(title, fontsize=9, loc="left")
    ax.grid(alpha=0.3, axis="y")
    return fig
