"""The pictures of ``stiffcli compare``: one per log, force tracking, estimated against true
stiffness and per-episode consistency."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from stiffcli.app.compare import Comparison, LogComparison
from stiffcli.report.colours import ESTIMATOR_COLOURS, PNG_METADATA

__all__ = ["plot_consistency", "plot_log", "plot_scatter", "plot_tracking"]


def plot_log(path: Path, lc: LogComparison) -> None:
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
        ax_k.plot(lc.t[name], k, lw=1.1, color=ESTIMATOR_COLOURS.get(name), label=name)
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
            ax_e.plot(lc.t[name], rel, lw=1.0, color=ESTIMATOR_COLOURS.get(name), label=name)
        ax_e.axhspan(-5, 5, color="#2ca02c", alpha=0.08, lw=0)
        ax_e.set_ylim(-50, 50)
        ax_e.set_ylabel("error [%]")
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.savefig(path, dpi=110, metadata=PNG_METADATA)
    plt.close(fig)


def plot_tracking(path: Path, logs: Sequence[LogComparison]) -> None:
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


def plot_scatter(path: Path, comp: Comparison) -> bool:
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
        colour = ESTIMATOR_COLOURS.get(name)
        ax.scatter(x, y, s=28, marker=markers[i % len(markers)], color=colour, label=name, zorder=3)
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


def plot_consistency(path: Path, comp: Comparison) -> bool:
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
            ax.bar(x + j * width, m, width=width * 0.9, color=ESTIMATOR_COLOURS.get(name), alpha=0.55 + 0.45 * (j % 2))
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
