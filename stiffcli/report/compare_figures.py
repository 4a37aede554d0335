"""The pictures of ``stiffcli compare``: one per log, force tracking, estimated against true
stiffness and per-episode consistency.

What each picture draws is bounded by its size in pixels, not by the log's samples or episodes:
lines go through their min/max envelope per pixel column (``stiffcli.report.plot.envelope``),
contact episodes are shaded as one collection of spans at least a pixel apart, points closer than
a pixel are drawn once, and the episodes of a log are summarised as one box per estimator.

Every estimator has its registry name and colour in every picture; a value beyond a panel is
marked with a triangle at its edge (``stiffcli.report.plot.draw_off_panel``), never just cut.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stiffcli.app.compare import Comparison, LogComparison
from stiffcli.report.colours import BAND_COLOUR, ESTIMATOR_COLOURS, FORCE_COLOUR, NOMINAL_STYLE, TRUTH_STYLE
from stiffcli.report.plot import (
    band_of,
    draw_band,
    draw_off_panel,
    draw_settled,
    envelope,
    legend,
    merge_spans,
    off_panel,
    save_figure,
)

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
_MARKERS = "osD^vP*X<>"  # one per log in the estimated-against-true picture


def _pyplot():  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _figure(*args: Any, dpi: int | None = None, **kwargs: Any) -> tuple[Figure, Any]:
    return _pyplot().subplots(*args, dpi=dpi or _DPI, **kwargs)  # type: ignore[no-any-return]


def _save(fig: Figure, path: Path, formats: Sequence[str] = ("png",)) -> None:
    save_figure(fig, path, formats=formats, dpi=int(fig.dpi))


def _columns(fig: Figure) -> int:
    """The figure's width in pixels: at least one envelope bucket per pixel column of any panel."""
    return math.ceil(fig.get_figwidth() * fig.dpi)


def _margins(fig: Figure, *, hspace: float, top_in: float = 0.3) -> None:
    """Fixed margins [in] rather than a layout engine, which would draw the whole figure twice."""
    width, height = fig.get_size_inches()
    fig.subplots_adjust(
        left=0.8 / width, right=1 - 0.15 / width, bottom=0.5 / height, top=1 - top_in / height, hspace=hspace
    )


def _line(ax: Axes, t: np.ndarray, y: np.ndarray, columns: int, **style: object) -> tuple[np.ndarray, np.ndarray]:
    tt, yy = envelope(np.asarray(t, dtype=float), np.asarray(y, dtype=float), columns)
    ax.plot(tt, yy, **style)  # type: ignore[arg-type]
    return tt, yy


def _shade(axes: Sequence[Axes], episodes: Sequence[tuple[float, float]], t: np.ndarray | None, columns: int) -> None:
    """The contact episodes as one collection per panel, spans closer than a pixel joined."""
    if not episodes:
        return
    duration = float(t[-1] - t[0]) if t is not None and t.shape[0] > 1 else 0.0
    spans = [(a, b - a) for a, b in merge_spans(episodes, duration / columns)]
    for ax in axes:
        ax.broken_barh(spans, (0, 1), transform=ax.get_xaxis_transform(), color="0.93", lw=0, zorder=0)


def plot_log(path: Path, lc: LogComparison, *, formats: Sequence[str] = ("png",), dpi: int | None = None) -> None:
    """Write ``log_figure(lc)`` to ``path`` (in each of ``formats``: ``path`` with their suffixes)."""
    _save(log_figure(lc, dpi=dpi), path, formats)


def log_figure(lc: LogComparison, *, dpi: int | None = None) -> Figure:
    """One log: force above, the estimates (with the truth, its ±5 % band, K_sn and where each
    estimate enters the band for good) below, their error against the truth."""
    rows = 3 if lc.truth is not None else 2
    fig, axes = _figure(rows, 1, sharex=True, figsize=(_LOG_WIDTH_IN, 2.4 * rows + 0.8), dpi=dpi)
    _margins(fig, hspace=0.08)
    columns = _columns(fig)
    ax_f, ax_k = axes[0], axes[1]
    _shade(axes, lc.episodes, lc.force_t, columns)
    # "best" weighs every shaded span at every candidate place: with many episodes, pick a corner
    where = "best" if len(lc.episodes) <= 20 else "upper right"
    if lc.force_t is not None and lc.force is not None:
        if lc.reference is not None:
            _line(ax_f, lc.force_t, lc.reference, columns, color="0.55", ls="--", lw=1.1, label="input force $f_k$")
        _line(ax_f, lc.force_t, lc.force, columns, color=FORCE_COLOUR, lw=0.9, label="measured force $y_k$")
    ax_f.set_ylabel("force [N]")
    ax_f.legend(fontsize=8, frameon=False, loc=where)
    ax_f.set_title(f"{lc.label}: estimates", fontsize=10, loc="left")
    _stiffness_panel(ax_k, lc, columns, where)
    if rows == 3 and lc.truth is not None and lc.force_t is not None:
        _error_panel(axes[2], lc, lc.force_t, lc.truth, columns)
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    return fig


def _nominal(lc: LogComparison) -> np.ndarray | None:
    """K_sn per sample on force_t: the log's own, else the [model] one of a force-controlled log
    (one with an input force); None for a log without a controller."""
    if lc.force_t is None:
        return None
    if lc.nominal is not None:
        return lc.nominal
    value = (lc.config.get("model") or {}).get("nominal_stiffness")
    if lc.reference is None or value is None:
        return None
    return np.full(lc.force_t.shape, float(value))


def _settled_at(lc: LogComparison, name: str) -> float | None:
    """The log time [s] from which ``name`` stays within ±5 % of the truth (metrics'
    time_to_band_from_contact_s counts from the first contact's onset)."""
    after = lc.metrics.get(name, {}).get("time_to_band_from_contact_s")
    return None if after is None or not lc.episodes else lc.episodes[0][0] + float(after)


def _stiffness_panel(ax: Axes, lc: LogComparison, columns: int, where: str) -> None:
    """The estimates over the ±5 % band, under the truth and K_sn (drawn last, so that they show)."""
    t, truth, nominal = lc.force_t, lc.truth, _nominal(lc)
    if t is None:
        truth = nominal = None
    shown = [k[np.isfinite(k)] for k in lc.estimates.values()]
    shown += [s for s in (truth, nominal) if s is not None]
    lo, hi = _limits(shown)
    band = band_of(t, truth, columns) if t is not None and truth is not None else None
    if band is not None:
        draw_band(ax, band)
    off = False
    for name, k in lc.estimates.items():
        colour, at = ESTIMATOR_COLOURS.get(name), _settled_at(lc, name)
        label = name if at is None else f"{name} (±5 % from {at:.3g} s)"
        tt, yy = _line(ax, lc.t[name], k, columns, lw=1.1, color=colour, label=label, gid=f"line-{name}")
        off = draw_off_panel(ax, name, colour, *off_panel(tt, yy, lo, hi, _pixel(tt, columns))) or off
        if at is not None:
            draw_settled(ax, name, colour, at)
    if t is not None and truth is not None:
        _line(ax, t, truth, columns, **TRUTH_STYLE, label="true $K_s$")
    if t is not None and nominal is not None:
        _line(ax, t, nominal, columns, **NOMINAL_STYLE, label="nominal $K_{sn}$")
    ax.set_ylim(lo, hi)
    ax.set_ylabel("stiffness [N/m]")
    legend(ax, loc=where, off=off)


def _pixel(t: np.ndarray, columns: int) -> float:
    return float(t[-1] - t[0]) / columns if t.shape[0] > 1 else 0.0


def _limits(shown: list[np.ndarray]) -> tuple[float, float]:
    values = np.concatenate(shown) if shown else np.array([0.0, 1.0])
    lo, hi = np.percentile(values, [1, 99]) if values.size else (0.0, 1.0)
    span = max(hi - lo, 0.1 * max(abs(hi), 1.0))
    return min(0.0, lo - 0.1 * span), hi + 0.15 * span


_ERROR_LIMIT = 50.0  # [%], the error panel's range either way


def _error_panel(ax_e: Axes, lc: LogComparison, force_t: np.ndarray, truth_t: np.ndarray, columns: int) -> None:
    """Each estimate's error relative to the truth [%], where the truth is positive; beyond ±50 %
    marked at the edges."""
    off = False
    for name, k in lc.estimates.items():
        truth = np.interp(lc.t[name], force_t, truth_t)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(truth > 0, 100 * (k - truth) / truth, np.nan)
        colour = ESTIMATOR_COLOURS.get(name)
        tt, yy = _line(ax_e, lc.t[name], rel, columns, lw=1.0, color=colour, label=name)
        above, below = off_panel(tt, yy, -_ERROR_LIMIT, _ERROR_LIMIT, _pixel(tt, columns))
        off = draw_off_panel(ax_e, f"error-{name}", colour, above, below) or off
    ax_e.axhspan(-5, 5, color=BAND_COLOUR, lw=0, zorder=0.5, label="±5 %", gid="band-5pct-error")
    ax_e.set_ylim(-_ERROR_LIMIT, _ERROR_LIMIT)
    ax_e.set_ylabel("error [%]")
    if off:
        legend(ax_e, loc="lower right", off=True, fontsize=7)


def plot_tracking(
    path: Path, logs: Sequence[LogComparison], *, formats: Sequence[str] = ("png",), dpi: int | None = None
) -> None:
    """Write ``tracking_figure(logs)`` to ``path`` (in each of ``formats``)."""
    _save(tracking_figure(logs, dpi=dpi), path, formats)


def tracking_figure(logs: Sequence[LogComparison], *, dpi: int | None = None) -> Figure:
    """One panel per log, each over its own time range: input force, designed response and
    measured force (beyond the panel marked), with one legend for all."""
    fig, axes = _figure(len(logs), 1, figsize=(_LOG_WIDTH_IN, 2.3 * len(logs) + 0.9), squeeze=False, dpi=dpi)
    _margins(fig, hspace=0.45, top_in=0.6)
    columns = _columns(fig)
    off = False
    for ax, lc in zip(axes[:, 0], logs, strict=True):
        off = _tracking_panel(ax, lc, columns) or off
    axes[-1, 0].set_xlabel("time [s]")
    handles, labels = max((ax.get_legend_handles_labels() for ax in axes[:, 0]), key=lambda hl: len(hl[0]))
    if off:
        from matplotlib.lines import Line2D

        handles = [*handles, Line2D([], [], ls="none", marker="^", color=FORCE_COLOUR, markersize=5)]
        labels = [*labels, "beyond the panel (▲ above, ▼ below)"]
    width = fig.get_figwidth()
    fig.legend(
        handles, labels, loc="upper right", bbox_to_anchor=(1 - 0.15 / width, 1), ncol=4, fontsize=8, frameon=False
    )
    return fig


def _tracking_panel(ax: Axes, lc: LogComparison, columns: int) -> bool:
    """One log's tracking panel; whether the measured force goes beyond it."""
    tr = lc.tracking or {}
    t = lc.force_t
    if t is not None and lc.reference is not None:
        _line(ax, t, lc.reference, columns, color="0.55", ls="--", lw=1.0, label="input force $f_k$")
    if t is not None and lc.designed is not None:
        _line(ax, t, lc.designed, columns, color="0.7", lw=2.6, label="designed response")
    measured = None
    if t is not None and lc.force is not None:
        measured = _line(ax, t, lc.force, columns, color=FORCE_COLOUR, lw=0.8, label="measured force $y_k$")
    adapted = tr.get("adapted_by", "no")
    ax.set_title(
        f"{lc.label}: K_sn {'adapted by ' + adapted if adapted != 'no' else 'fixed'}, "
        f"RMS error {tr.get('rms_error_N', float('nan')):.3g} N, max {tr.get('max_error_N', float('nan')):.3g} N",
        fontsize=9,
        loc="left",
    )
    if t is not None and t.shape[0] > 1:
        ax.set_xlim(float(t[0]), float(t[-1]))
    off = False
    if lc.designed is not None and lc.designed.size:
        lo, hi = float(np.min(lc.designed)), float(np.max(lc.designed))
        span = max(hi - lo, 1.0)
        lo, hi = lo - 0.6 * span, hi + 0.6 * span
        ax.set_ylim(lo, hi)  # a diverging run does not hide the others' scale: marked at the edges instead
        if measured is not None:
            off = draw_off_panel(ax, "force", FORCE_COLOUR, *off_panel(*measured, lo, hi, _pixel(measured[0], columns)))
    ax.set_ylabel("force [N]")
    ax.grid(alpha=0.3)
    return off


def _keep(x: np.ndarray, y: np.ndarray, x_step: float, y_step: float) -> np.ndarray:
    """The indices of the points of ``(x, y)`` less one of every two that fall in the same cell of
    ``x_step`` by ``y_step`` (at most a pixel: a marker drawn there again would not change the
    picture), in their order."""
    if x.size == 0 or x_step <= 0 or y_step <= 0:
        return np.arange(x.size)
    cells = np.stack([np.floor(x / x_step), np.floor(y / y_step)], axis=1)
    _, first = np.unique(cells, axis=0, return_index=True)
    return np.sort(first)


def stretch_points(lc: LogComparison, name: str) -> np.ndarray:
    """(truth, median, 25th and 75th percentile of the estimate) of each stretch of constant true
    stiffness of at least 10 samples in each contact episode (a heterogeneous object gives several
    per episode), shape (n, 4); for an episode of one truth, its median and interquartile range are
    the metrics' ``episode_medians`` and ``episode_spread``."""
    if lc.truth is None or lc.force_t is None:
        return np.empty((0, 4))
    t, k = lc.t[name], lc.estimates[name]
    truth_here = np.interp(t, lc.force_t, lc.truth)
    points = []
    for a, b in lc.episodes:  # the stamps are sorted: each episode is one slice of them
        inside = np.arange(np.searchsorted(t, a, "left"), np.searchsorted(t, b, "right"))
        for part in np.split(inside, np.flatnonzero(np.diff(truth_here[inside]) != 0) + 1):
            finite = k[part][np.isfinite(k[part])]
            if part.size >= 10 and truth_here[part[0]] > 0 and finite.size:
                q1, q2, q3 = np.percentile(finite, [25.0, 50.0, 75.0])
                points.append((float(truth_here[part[0]]), float(q2), float(q1), float(q3)))
    return np.array(points, dtype=float).reshape(-1, 4)


def _save_if(fig: Figure | None, path: Path, formats: Sequence[str]) -> bool:
    """Save ``fig`` to ``path`` (in each of ``formats``) if there is one; whether it was."""
    if fig is None:
        return False
    _save(fig, path, formats)
    return True


def plot_scatter(path: Path, comp: Comparison, *, formats: Sequence[str] = ("png",), dpi: int | None = None) -> bool:
    """Write ``scatter_figure(comp)`` to ``path`` (in each of ``formats``); False (nothing
    written) if no log has a truth."""
    return _save_if(scatter_figure(comp, dpi=dpi), path, formats)


def _scatter_scale(points: dict[str, dict[str, np.ndarray]]) -> tuple[bool, float, float]:
    """(log axes, low, high) of the estimated-against-true picture: logarithmic where the truths
    span a factor of 10 or more; up to twice the largest truth (an estimate beyond is marked)."""
    xy = np.concatenate([p for by_log in points.values() for p in by_log.values()])
    truths, medians = xy[:, 0], xy[:, 1]
    wide = float(truths.max() / truths.min()) >= 10.0
    top = max(float(truths.max()), min(float(np.nanmax(xy[:, 1:])), 2 * float(truths.max())))
    if not wide:
        return False, 0.0, 1.1 * top
    low = min(float(truths.min()), float(np.min(medians[medians > 0], initial=truths.min())))
    return True, max(low / 1.5, float(truths.min()) / 3), 1.5 * top


def scatter_figure(comp: Comparison, *, dpi: int | None = None) -> Figure | None:
    """Stretch medians against the true stiffness (thesis Figs. 7.11/7.15), a marker per log and a
    colour per estimator, bars over the interquartile range; None if no truth."""
    points: dict[str, dict[str, np.ndarray]] = {}
    for lc in comp.logs:
        for name in lc.estimates:
            pts = stretch_points(lc, name)
            if pts.size:
                points.setdefault(name, {})[lc.label] = pts
    if not points:
        return None
    fig, ax = _figure(figsize=(7.8, 5), constrained_layout=True, dpi=dpi)
    wide, lo, hi = _scatter_scale(points)
    if wide:
        ax.set_xscale("log")
        ax.set_yscale("log")
    diagonal = np.geomspace(lo, hi, 50) if wide else np.array([lo, hi])
    ax.plot(diagonal, diagonal, color="0.6", lw=1, ls="--", label="estimate = truth")
    draw_band(ax, (diagonal, 0.95 * diagonal, 1.05 * diagonal), label="±5 %")
    pixels = max(_columns(fig), math.ceil(fig.get_figheight() * fig.dpi))
    scale = (lambda v: np.log10(np.clip(v, lo, None))) if wide else (lambda v: v)
    cell = float(scale(np.array(hi)) - scale(np.array(lo))) / pixels
    logs = list(dict.fromkeys(label for by_log in points.values() for label in by_log))
    for i, (name, by_log) in enumerate(points.items()):
        colour = ESTIMATOR_COLOURS.get(name)
        size = max(64.0 - 14.0 * i, 16.0)  # rings of decreasing size: estimators on one point all show
        drawn = []
        for label, pts in by_log.items():
            keep = _keep(scale(pts[:, 0]), scale(pts[:, 1]), cell, cell)
            pts = pts[keep]
            drawn.append(pts)
            marker = _MARKERS[logs.index(label) % len(_MARKERS)]
            ax.scatter(
                pts[:, 0], pts[:, 1], s=size, marker=marker, facecolors="none", edgecolors=colour, lw=1.2, zorder=3
            )
        every = np.concatenate(drawn)
        ax.vlines(every[:, 0], every[:, 2], every[:, 3], color=colour, lw=1.0, zorder=2.5, gid=f"spread-{name}")
        beyond = every[:, 1] > hi, every[:, 1] < lo
        draw_off_panel(ax, name, colour, every[beyond[0], 0], every[beyond[1], 0])
    _scatter_legend(ax, points, logs)
    ax.set_xlabel("true stiffness [N/m]")
    ax.set_ylabel("estimated stiffness [N/m]\n(median over the stretch, bar: interquartile range)")
    ax.set_xlim(lo, hi)
    ax.set_ylim(lo, hi)
    ax.grid(alpha=0.3, which="both" if wide else "major")
    ax.set_title("estimated against true stiffness", fontsize=10, loc="left")
    return fig


def _scatter_legend(ax: Axes, points: dict[str, dict[str, np.ndarray]], logs: list[str]) -> None:
    """One legend beside the panel: the lines, a colour per estimator, a marker per log."""
    from matplotlib.lines import Line2D

    handles, labels = ax.get_legend_handles_labels()
    for name in points:
        handles.append(Line2D([], [], color=ESTIMATOR_COLOURS.get(name), marker="o", mfc="none", lw=1.0))
        labels.append(name)
    for i, label in enumerate(logs):
        handles.append(Line2D([], [], ls="none", marker=_MARKERS[i % len(_MARKERS)], mfc="none", color="0.2"))
        labels.append(label)
    ax.legend(handles, labels, fontsize=7, frameon=False, loc="upper left", bbox_to_anchor=(1.02, 1.0))


def plot_consistency(
    path: Path, comp: Comparison, *, formats: Sequence[str] = ("png",), dpi: int | None = None
) -> bool:
    """Write ``consistency_figure(comp)`` to ``path`` (in each of ``formats``); False (nothing
    written) if no log has several episodes."""
    return _save_if(consistency_figure(comp, dpi=dpi), path, formats)


def _episode_truths(lc: LogComparison) -> np.ndarray:
    """The median true stiffness [N/m] in each contact episode (NaN where unknown or not positive)."""
    out = np.full(len(lc.episodes), np.nan)
    if lc.truth is None or lc.force_t is None:
        return out
    for i, (a, b) in enumerate(lc.episodes):
        inside = lc.truth[np.searchsorted(lc.force_t, a, "left") : np.searchsorted(lc.force_t, b, "right")]
        if inside.size and np.median(inside) > 0:
            out[i] = float(np.median(inside))
    return out


def consistency_figure(comp: Comparison, *, dpi: int | None = None) -> Figure | None:
    """Per-episode medians of every estimator on logs with several episodes, one box each (median,
    quartiles, whiskers to the smallest and largest) with the episodes as points in their order
    across it and the truth of each episode as a black dash; None if no log has several episodes."""
    groups = [
        (lc, name, np.array([np.nan if m is None else m for m in lc.metrics[name]["episode_medians"]], dtype=float))
        for lc in comp.logs
        for name in comp.estimators
        if name in lc.metrics and len(lc.metrics[name].get("episode_medians") or []) >= 2
    ]
    if not groups:
        return None
    fig, ax = _figure(figsize=(max(6.0, 0.9 * len(groups) + 2) + 1.8, 4), constrained_layout=True, dpi=dpi)
    values = np.concatenate([m[np.isfinite(m)] for _, _, m in groups])
    y_step = (float(np.ptp(values)) if values.size else 0.0) / math.ceil(fig.get_figheight() * fig.dpi)
    x_step = 1.2 * len(groups) / _columns(fig)
    labels, truth_shown = [], False
    for i, (lc, name, medians) in enumerate(groups):
        x, colour = 1.2 * i, ESTIMATOR_COLOURS.get(name)
        across = x - 0.3 + 0.6 * np.arange(medians.size) / max(medians.size - 1, 1)
        finite = np.isfinite(medians)
        if finite.any():
            ax.boxplot(
                medians[finite],
                positions=[x],
                widths=0.7,
                whis=(0, 100),
                showfliers=False,
                patch_artist=True,
                boxprops={"facecolor": colour, "alpha": 0.35},
                medianprops={"color": "k"},
            )
            keep = _keep(across[finite], medians[finite], x_step, y_step or 1.0)
            ax.scatter(across[finite][keep], medians[finite][keep], s=6, color=colour, zorder=3)
        truths = _episode_truths(lc)
        known = np.isfinite(truths)
        if known.any():
            keep = _keep(across[known], truths[known], x_step, y_step or 1.0)
            ax.scatter(
                across[known][keep],
                truths[known][keep],
                marker="_",
                s=40,
                lw=1.4,
                color="k",
                zorder=4,
                gid="truth-episodes",
            )
            truth_shown = True
        labels.append(f"{lc.label}\n{name} ({int(finite.sum())})")
    ax.set_xticks([1.2 * i for i in range(len(groups))], labels, fontsize=7)
    ax.set_ylabel("episode median estimate [N/m]")
    title = "consistency across contact episodes\nbox: quartiles, whiskers: range; dots: each episode, in order"
    ax.set_title(title, fontsize=9, loc="left")
    ax.grid(alpha=0.3, axis="y")
    _consistency_legend(ax, [name for _, name, _ in groups], truth_shown)
    return fig


def _consistency_legend(ax: Axes, names: list[str], truth_shown: bool) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles: list[Any] = [
        Patch(facecolor=ESTIMATOR_COLOURS.get(n), alpha=0.35, edgecolor="k", lw=0.5) for n in dict.fromkeys(names)
    ]
    labels = list(dict.fromkeys(names))
    handles.append(Line2D([], [], ls="none", marker="o", markersize=3, color="0.3"))
    labels.append("an episode's median estimate")
    if truth_shown:
        handles.append(Line2D([], [], ls="none", marker="_", markersize=8, mew=1.4, color="k"))
        labels.append("the episode's true stiffness")
    ax.legend(handles, labels, fontsize=7, frameon=False, loc="upper left", bbox_to_anchor=(1.01, 1.0))
