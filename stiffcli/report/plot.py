"""The stiffness figure: force tracking above, estimates against time below (one column per axis).

A long log has far more samples than the figure has pixel columns. Each line is drawn through the
minimum and the maximum of the samples in every pixel column (a min/max envelope), which looks the
same as drawing every sample — a one-sample spike still shows — at a fraction of the cost. Contact
episodes closer than a pixel are shaded as one span, so the shading too is bounded by the width.

The stiffness panel shows the ±5 % band around the truth (where the log has one), a dotted line
where each estimate enters it for good, K_sn, and a triangle at the panel's edge wherever an
estimate goes beyond the panel (▲ above, ▼ below), so that a spike is marked, not cut. The pieces
that draw these (``draw_band``, ``draw_off_panel``, ``draw_settled``, ``save_figure``) serve the
pictures of ``compare`` too. Artists carry ids (``gid``: ``band-5pct``, ``line-<estimator>``,
``clipped-<estimator>-above``/``-below``, ``time-to-band-<estimator>``), which an SVG keeps.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stiffcli.analysis.summary import Episode
from stiffcli.report.colours import BAND_COLOUR, ESTIMATOR_COLOURS, FORCE_COLOUR, METADATA, NOMINAL_STYLE, TRUTH_STYLE

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "AxisPanel",
    "FigureSpec",
    "band_of",
    "draw_band",
    "draw_figure",
    "draw_off_panel",
    "draw_settled",
    "envelope",
    "legend",
    "merge_spans",
    "off_panel",
    "panel_pixels",
    "plot_axes",
    "prepare_figure",
    "render_figure",
    "save_figure",
]

_COLOURS = ESTIMATOR_COLOURS
_WIDTH_IN, _DPI = 9.0, 130  # one axis; several axes take 5 in each
_LEFT_IN, _RIGHT_IN, _WSPACE = 0.8, 0.15, 0.2  # fixed margins [in], gap between columns (of a panel's width)
BAND = 0.05  # the half-width of the band around the truth: ±5 %
MARK_PIXELS = 6  # pixel columns between two marks of values beyond a panel


def _figure_width(columns: int) -> float:
    return _WIDTH_IN if columns == 1 else 5.0 * columns


def panel_pixels(columns: int, dpi: int | None = None) -> int:
    """Width in pixels of one panel of a figure with ``columns`` axis columns at ``dpi`` (the
    figure's own by default): the envelope takes one bucket per pixel column, so the decimated
    line has every pixel's extremes."""
    inches = (_figure_width(columns) - _LEFT_IN - _RIGHT_IN) / (columns + (columns - 1) * _WSPACE)
    return math.ceil(inches * (dpi or _DPI))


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


def off_panel(t: np.ndarray, y: np.ndarray, lo: float, hi: float, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """The times [s] where ``y(t)`` is above ``hi`` and where it is below ``lo`` (a panel's
    limits), at most one every ``MARK_PIXELS`` times ``resolution`` [s] (a pixel column): a mark's
    width, so marks side by side do not blur into a bar."""
    resolution *= MARK_PIXELS

    def once_a_pixel(mask: np.ndarray) -> np.ndarray:
        times = t[mask]
        if resolution > 0 and times.size:
            _, first = np.unique(np.floor((times - t[0]) / resolution), return_index=True)
            times = times[np.sort(first)]
        return np.array(times, dtype=float)

    with np.errstate(invalid="ignore"):
        return once_a_pixel(y > hi), once_a_pixel(y < lo)


def band_of(t: np.ndarray, truth: np.ndarray, columns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(time, lower, upper) of the ±5 % band around ``truth``, through its envelope of
    ``columns`` buckets, NaN (no band) where the truth is not positive; None if it never is."""
    tt, kk = envelope(np.asarray(t, dtype=float), np.asarray(truth, dtype=float), columns)
    with np.errstate(invalid="ignore"):
        positive = kk > 0
    if not positive.any():
        return None
    k = np.where(positive, kk, np.nan)
    return np.array(tt), (1 - BAND) * k, (1 + BAND) * k


def draw_band(ax: Axes, band: tuple[np.ndarray, np.ndarray, np.ndarray], label: str = "±5 % of the truth") -> None:
    """The band as one filled collection under the lines (gid ``band-5pct``)."""
    t, lower, upper = band
    ax.fill_between(t, lower, upper, color=BAND_COLOUR, lw=0, zorder=0.5, label=label, gid="band-5pct")


def draw_off_panel(ax: Axes, name: str, colour: str | None, above: np.ndarray, below: np.ndarray) -> bool:
    """A triangle at the top edge of ``ax`` at each time in ``above``, at the bottom edge at each
    in ``below``, in the estimator's colour (gids ``clipped-<name>-above``/``-below``); whether
    there was any."""
    for times, marker, height, where in ((above, "^", 0.975, "above"), (below, "v", 0.025, "below")):
        if times.size:
            ax.scatter(
                times,
                np.full(times.size, height),
                transform=ax.get_xaxis_transform(),
                marker=marker,
                s=28,
                color=colour,
                edgecolors="k",
                linewidths=0.4,
                zorder=4,
                clip_on=False,
                gid=f"clipped-{name}-{where}",
            )
    return bool(above.size or below.size)


def draw_settled(ax: Axes, name: str, colour: str | None, at: float) -> None:
    """A dotted vertical line at ``at`` [s], where estimator ``name`` enters the ±5 % band for good
    (gid ``time-to-band-<name>``)."""
    ax.axvline(at, color=colour, lw=1.0, ls=(0, (1, 1.5)), zorder=1.8, gid=f"time-to-band-{name}")


def legend(ax: Axes, *, loc: Any, off: bool, fontsize: float = 8) -> None:
    """The panel's legend, with the meaning of the triangles when ``off`` (some were drawn)."""
    handles, labels = ax.get_legend_handles_labels()
    if off:
        from matplotlib.lines import Line2D

        handles.append(
            Line2D([], [], ls="none", marker="^", color="0.5", markeredgecolor="k", markeredgewidth=0.4, markersize=5)
        )
        labels.append("beyond the panel (▲ above, ▼ below)")
    ax.legend(handles, labels, loc=loc, fontsize=fontsize, frameon=False, ncol=2 if len(handles) > 5 else 1)


def save_figure(fig: Figure, path: Path, *, formats: Sequence[str] = ("png",), dpi: int | None = None) -> list[Path]:
    """Write ``fig`` as ``path`` with each of ``formats``' suffixes (``x.png``, ``x.pdf``, ...),
    raster ones at ``dpi`` (the figure's own by default), then close it; the paths written."""
    import matplotlib
    import matplotlib.pyplot as plt

    written = []
    try:
        with matplotlib.rc_context({"svg.hashsalt": "stiffcli", "svg.fonttype": "path"}):
            for fmt in formats:
                target = path.with_suffix(f".{fmt}")
                fig.savefig(target, format=fmt, dpi=dpi or fig.dpi, metadata=METADATA.get(fmt))
                written.append(target)
    finally:
        plt.close(fig)
    return written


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
    """What one axis's column of the figure shows: its signals, estimates and contact episodes,
    and the log time [s] from which each estimate stays within ±5 % of the truth (``settled``)."""

    label: str
    signals: Mapping[str, np.ndarray]
    estimates: Mapping[str, np.ndarray]
    episodes: list[Episode] = field(default_factory=list)
    contact_rule: str = ""  # how the episodes were found, for the legend
    settled: Mapping[str, float] = field(default_factory=dict)


def plot_axes(path: Path, *, title: str, t: np.ndarray, panels: Sequence[AxisPanel]) -> None:
    """Write the figure to ``path`` (PNG): per axis a column, force above, stiffness below."""
    draw_figure(prepare_figure(title=title, t=t, panels=panels), path)


@dataclass(frozen=True)
class _Line:
    t: np.ndarray
    y: np.ndarray
    style: dict[str, object]
    name: str = ""  # the estimator's, for the marks beyond the panel
    above: np.ndarray = field(default_factory=lambda: np.empty(0))  # times [s] beyond the top, one a pixel at most
    below: np.ndarray = field(default_factory=lambda: np.empty(0))


@dataclass(frozen=True)
class _Column:
    """One axis's column: its label, contact spans (start, width) [s], the lines of the force and
    the stiffness panels, the stiffness panel's limits [N/m], the ±5 % band and the time each
    estimate enters it for good."""

    label: str
    spans: list[tuple[float, float]]
    force: list[_Line]
    stiffness: list[_Line]
    limits: tuple[float, float]
    contact_rule: str = ""
    band: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    settled: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class FigureSpec:
    """Everything the figure shows, decimated: small enough to hand to another process."""

    title: str
    columns: list[_Column]
    dpi: int = _DPI


def prepare_figure(*, title: str, t: np.ndarray, panels: Sequence[AxisPanel], dpi: int | None = None) -> FigureSpec:
    """The figure's content at ``dpi`` (its own by default): each line through its min/max
    envelope, the contact spans, the stiffness axis limits and what goes beyond them (numpy only;
    ``draw_figure`` does the drawing)."""
    dpi = dpi or _DPI
    columns = panel_pixels(max(len(panels), 1), dpi)
    return FigureSpec(title=title, columns=[_prepare_column(panel, t, columns) for panel in panels], dpi=dpi)


def _prepare_column(panel: AxisPanel, t: np.ndarray, columns: int) -> _Column:
    signals = panel.signals

    def line(y: np.ndarray, **style: object) -> _Line:
        tt, yy = envelope(t, y, columns)
        return _Line(np.array(tt), np.array(yy), style)

    force = []
    if "reference" in signals:
        force.append(line(signals["reference"], color="0.55", lw=1.2, ls="--", label="input force $f_k$"))
    force.append(line(signals["force"], color=FORCE_COLOUR, lw=0.9, label="measured force $y_k$"))
    estimates = {
        name: line(k, lw=1.2, color=_COLOURS.get(name), gid=f"line-{name}") for name, k in panel.estimates.items()
    }
    shown = list(panel.estimates.values())
    others = []
    if "stiffness" in signals:
        others.append(line(signals["stiffness"], **TRUTH_STYLE, label="true $K_s$"))
        shown.append(signals["stiffness"])
    if "nominal_stiffness" in signals:
        others.append(line(signals["nominal_stiffness"], **NOMINAL_STYLE, label="nominal $K_{sn}$"))
        shown.append(signals["nominal_stiffness"])
    lo, hi = _robust_limits(shown)
    pixel = float(t[-1] - t[0]) / columns if t.shape[0] else 0.0
    stiffness = []
    for name, ln in estimates.items():
        above, below = off_panel(ln.t, ln.y, lo, hi, pixel)
        at = panel.settled.get(name)
        label = name if at is None else f"{name} (±5 % from {at:.3g} s)"
        stiffness.append(_Line(ln.t, ln.y, {**ln.style, "label": label}, name, above, below))
    merged = merge_spans([(float(t[e.start]), float(t[e.stop - 1])) for e in panel.episodes], pixel)
    return _Column(
        panel.label,
        [(a, b - a) for a, b in merged],
        force,
        stiffness + others,
        (lo, hi),
        panel.contact_rule,
        band_of(t, signals["stiffness"], columns) if "stiffness" in signals else None,
        dict(panel.settled),
    )


def draw_figure(spec: FigureSpec, path: Path, *, formats: Sequence[str] | None = None) -> list[Path]:
    """Draw ``spec`` (see ``prepare_figure``) and write it to ``path``, in ``formats`` (by default
    the format of ``path``'s suffix); the paths written."""
    return save_figure(render_figure(spec), path, formats=formats or (path.suffix.lstrip(".") or "png",), dpi=spec.dpi)


def render_figure(spec: FigureSpec) -> Figure:
    """The figure of ``spec``, drawn on the Agg backend and not saved (the caller closes it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(spec.columns)
    width = _figure_width(n)
    fig, axes = plt.subplots(
        2, n, sharex=True, squeeze=False, figsize=(width, 6.2), height_ratios=[1, 1.3], dpi=spec.dpi
    )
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
    return fig


def _draw_axis(ax_f: Axes, ax_k: Axes, column: _Column) -> None:
    spans = column.spans
    # "best" weighs every shaded span at every candidate place: with many episodes, pick a corner
    where: Any = "best" if len(spans) <= 20 else "upper right"
    if spans:
        for ax in (ax_f, ax_k):
            ax.broken_barh(spans, (0, 1), transform=ax.get_xaxis_transform(), color="0.93", zorder=0, lw=0)
    if column.band is not None:
        draw_band(ax_k, column.band)
    for ax, lines in ((ax_f, column.force), (ax_k, column.stiffness)):
        for ln in lines:
            ax.plot(ln.t, ln.y, **ln.style)  # type: ignore[arg-type]
    off = False
    for ln in column.stiffness:
        if ln.name:
            colour = str(ln.style.get("color")) if ln.style.get("color") else None
            off = draw_off_panel(ax_k, ln.name, colour, ln.above, ln.below) or off
            if ln.name in column.settled:
                draw_settled(ax_k, ln.name, colour, column.settled[ln.name])
    ax_f.set_ylabel("force [N]")
    ax_f.legend(loc=where, fontsize=8, frameon=False)
    ax_f.grid(alpha=0.3)
    lo, hi = column.limits
    ax_k.set_ylim(lo, hi)
    ax_k.set_ylabel("stiffness [N/m]")
    ax_k.set_xlabel("time [s]")
    ax_k.grid(alpha=0.3)
    legend(ax_k, loc=where, off=off)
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
