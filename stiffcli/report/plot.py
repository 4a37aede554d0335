"""The stiffness figure: force tracking above, estimates against time below (one column per axis).

A long log has far more samples than the figure has pixel columns. Each line is drawn through the
minimum and the maximum of the samples in every pixel column (a min/max envelope), which looks the
same as drawing every sample — a one-sample spike still shows — at a fraction of the cost. Contact
episodes closer than a pixel are shaded as one span, so the shading too is bounded by the width.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stiffcli.analysis.summary import Episode
from stiffcli.report.colours import ESTIMATOR_COLOURS, PNG_METADATA

__all__ = [
    "AxisPanel",
    "FigureSpec",
    "draw_figure",
    "envelope",
    "merge_spans",
    "panel_pixels",
    "plot_axes",
    "prepare_figure",
]

_COLOURS = ESTIMATOR_COLOURS
_WIDTH_IN, _DPI = 9.0, 130  # one axis; several axes take 5 in each
_LEFT_IN, _RIGHT_IN, _WSPACE = 0.8, 0.15, 0.2  # fixed margins [in], gap between columns (of a panel's width)


def _figure_width(columns: int) -> float:
    return _WIDTH_IN if columns == 1 else 5.0 * columns


def panel_pixels(columns: int) -> int:
    """Width in pixels of one panel of a figure with ``columns`` axis columns: the envelope takes
    one bucket per pixel column, so the decimated line has every pixel's extremes."""
    inches = (_figure_width(columns) - _LEFT_IN - _RIGHT_IN) / (columns + (columns - 1) * _WSPACE)
    return math.ceil(inches * _DPI)


def envelope(t: np.ndarray, y: np.ndarray, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """Decimate ``y(t)`` for drawing: the minimum and the maximum of each of ``columns`` equal
    slices of the samples, in time order (2 points per slice). NaN samples are skipped; a slice of
    NaNs gives NaN (a gap in the line). Short signals are returned as they are."""
    n = y.shape[0]
    if n <= 2 * columns:
        return t, y
    edges = np.linspace(0, n, columns + 1).astype(np.int64)[:-1]
    with np.errstate(invalid="ignore"):
        lo = np.fmin.reduceat(y, edges)
        hi = np.fmax.reduceat(y, edges)
    ends = np.append(edges[1:], n) - 1
    tt = np.repeat(t[edges], 2)
    tt[1::2] = t[ends]
    yy = np.empty(2 * columns)
    yy[0::2], yy[1::2] = lo, hi
    return tt, yy


def merge_spans(spans: Sequence[tuple[float, float]], resolution: float) -> list[tuple[float, float]]:
    """Join time spans (start, end) [s] whose gap is shorter than ``resolution`` [s] (a pixel
    column: the gap would not show), in time order. Every span stays covered; between any two
    spans left there is at least ``resolution``, so a figure never shades more spans than it has
    pixel columns."""
    merged: list[tuple[float, float]] = []
    for a, b in sorted(spans):
        if merged and a - merged[-1][1] < resolution:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    return merged


def _robust_limits(series: list[np.ndarray]) -> tuple[float, float]:
    # limits for display: a regular subsample of a long series has the same percentiles to the eye
    series = [s[:: max(1, s.shape[0] // 200_000)] for s in series]
    values = np.concatenate([s[np.isfinite(s)] for s in series if s.size]) if series else np.array([])
    if values.size == 0:
        return 0.0, 1.0
    lo, hi = np.percentile(values, [1, 99])
    span = max(hi - lo, 0.1 * max(abs(hi), 1.0))
    return min(0.0, lo - 0.1 * span), hi + 0.15 * span


@dataclass(frozen=True)
class AxisPanel:
    """What one axis's column of the figure shows: its signals, estimates and contact episodes."""

    label: str
    signals: Mapping[str, np.ndarray]
    estimates: Mapping[str, np.ndarray]
    episodes: list[Episode] = field(default_factory=list)
    contact_rule: str = ""  # how the episodes were found, for the legend


def plot_axes(path: Path, *, title: str, t: np.ndarray, panels: Sequence[AxisPanel]) -> None:
    """Write the figure to ``path`` (PNG): per axis a column, force above, stiffness below."""
    draw_figure(prepare_figure(title=title, t=t, panels=panels), path)


@dataclass(frozen=True)
class _Line:
    t: np.ndarray
    y: np.ndarray
    style: dict[str, object]


@dataclass(frozen=True)
class _Column:
    """One axis's column: its label, contact spans (start, width) [s], the lines of the force and
    the stiffness panels, and the stiffness panel's limits [N/m]."""

    label: str
    spans: list[tuple[float, float]]
    force: list[_Line]
    stiffness: list[_Line]
    limits: tuple[float, float]
    contact_rule: str = ""


@dataclass(frozen=True)
class FigureSpec:
    """Everything the figure shows, decimated: small enough to hand to another process."""

    title: str
    columns: list[_Column]


def prepare_figure(*, title: str, t: np.ndarray, panels: Sequence[AxisPanel]) -> FigureSpec:
    """The figure's content: each line through its min/max envelope, the contact spans and the
    stiffness axis limits (numpy only; ``draw_figure`` does the drawing)."""
    columns = panel_pixels(max(len(panels), 1))
    out = []
    for panel in panels:
        signals, episodes = panel.signals, panel.episodes

        def line(y: np.ndarray, **style: object) -> _Line:
            tt, yy = envelope(t, y, columns)
            return _Line(np.array(tt), np.array(yy), style)

        force = []
        if "reference" in signals:
            force.append(line(signals["reference"], color="0.45", lw=1.2, ls="--", label="input force $f_k$"))
        force.append(line(signals["force"], color="#ff7f0e", lw=0.9, label="measured force $y_k$"))
        stiffness = [
            line(k, lw=1.2, color=_COLOURS.get(name), label=name.upper() if len(name) <= 4 else name)
            for name, k in panel.estimates.items()
        ]
        shown = list(panel.estimates.values())
        if "stiffness" in signals:
            stiffness.append(line(signals["stiffness"], color="k", lw=1.2, ls="--", label="true $K_s$"))
            shown.append(signals["stiffness"])
        if "nominal_stiffness" in signals:
            stiffness.append(line(signals["nominal_stiffness"], color="0.5", lw=1.0, ls=":", label="nominal $K_{sn}$"))
        pixel = float(t[-1] - t[0]) / columns if t.shape[0] else 0.0
        merged = merge_spans([(float(t[e.start]), float(t[e.stop - 1])) for e in episodes], pixel)
        spans = [(a, b - a) for a, b in merged]
        out.append(_Column(panel.label, spans, force, stiffness, _robust_limits(shown), panel.contact_rule))
    return FigureSpec(title=title, columns=out)


def draw_figure(spec: FigureSpec, path: Path) -> None:
    """Draw ``spec`` (see ``prepare_figure``) and write it to ``path`` as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(spec.columns)
    width = _figure_width(n)
    fig, axes = plt.subplots(2, n, sharex=True, squeeze=False, figsize=(width, 6.2), height_ratios=[1, 1.3])
    # fixed margins rather than a layout engine, which would draw the whole figure twice
    fig.subplots_adjust(
        left=_LEFT_IN / width,
        right=1 - _RIGHT_IN / width,
        bottom=0.085,
        top=0.95 if n == 1 else 0.92,
        hspace=0.06,
        wspace=_WSPACE,
    )
    for j, column in enumerate(spec.columns):
        _draw_axis(axes[0, j], axes[1, j], column)
        label = column.label
        heading = spec.title if n == 1 else (f"{spec.title}\naxis {label}" if j == 0 else f"\naxis {label}")
        axes[0, j].set_title(heading, fontsize=10, loc="left")
    fig.savefig(path, dpi=_DPI, metadata=PNG_METADATA)
    plt.close(fig)


def _draw_axis(ax_f, ax_k, column: _Column) -> None:  # type: ignore[no-untyped-def]
    spans = column.spans
    # "best" weighs every shaded span at every candidate place: with many episodes, pick a corner
    where = "best" if len(spans) <= 20 else "upper right"
    if spans:
        for ax in (ax_f, ax_k):
            ax.broken_barh(spans, (0, 1), transform=ax.get_xaxis_transform(), color="0.93", zorder=0, lw=0)
    for ax, lines in ((ax_f, column.force), (ax_k, column.stiffness)):
        for ln in lines:
            ax.plot(ln.t, ln.y, **ln.style)
    ax_f.set_ylabel("force [N]")
    ax_f.legend(loc=where, fontsize=8, frameon=False)
    ax_f.grid(alpha=0.3)
    lo, hi = column.limits
    ax_k.set_ylim(lo, hi)
    ax_k.set_ylabel("stiffness [N/m]")
    ax_k.set_xlabel("time [s]")
    ax_k.grid(alpha=0.3)
    ax_k.legend(loc=where, fontsize=8, frameon=False)
    if spans:
        ax_k.text(
            0.995,
            0.02,
            f"shaded: contact ({column.contact_rule})" if column.contact_rule else "shaded: contact",
            transform=ax_k.transAxes,
            ha="right",
            va="bottom",
            fontsize=7,
            color="0.4",
        )
