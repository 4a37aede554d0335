"""The stiffness figure: force tracking above, estimates against time below."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from stiffcli.report.summary import Episode

__all__ = ["plot_stiffness"]

_COLOURS = {"coba": "#1f77b4", "asba": "#d62728", "anne": "#2ca02c", "rls": "#9467bd"}


def _robust_limits(series: list[np.ndarray]) -> tuple[float, float]:
    values = np.concatenate([s[np.isfinite(s)] for s in series if s.size]) if series else np.array([])
    if values.size == 0:
        return 0.0, 1.0
    lo, hi = np.percentile(values, [1, 99])
    span = max(hi - lo, 0.1 * max(abs(hi), 1.0))
    return min(0.0, lo - 0.1 * span), hi + 0.15 * span


def plot_stiffness(
    path: Path,
    *,
    title: str,
    t: np.ndarray,
    signals: Mapping[str, np.ndarray],
    estimates: Mapping[str, np.ndarray],
    episodes: list[Episode],
) -> None:
    """Write the two-panel figure to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_f, ax_k) = plt.subplots(
        2, 1, sharex=True, figsize=(9, 6.2), height_ratios=[1, 1.3], constrained_layout=True
    )
    for e in episodes:
        for ax in (ax_f, ax_k):
            ax.axvspan(t[e.start], t[e.stop - 1], color="0.93", zorder=0, lw=0)
    if "reference" in signals:
        ax_f.plot(t, signals["reference"], color="0.45", lw=1.2, ls="--", label="input force $f_k$")
    ax_f.plot(t, signals["force"], color="#ff7f0e", lw=0.9, label="measured force $y_k$")
    ax_f.set_ylabel("force [N]")
    ax_f.legend(loc="best", fontsize=8, frameon=False)
    ax_f.grid(alpha=0.3)
    ax_f.set_title(title, fontsize=10, loc="left")

    shown = list(estimates.values())
    for name, k in estimates.items():
        ax_k.plot(t, k, lw=1.2, color=_COLOURS.get(name), label=name.upper() if len(name) <= 4 else name)
    if "stiffness" in signals:
        ax_k.plot(t, signals["stiffness"], color="k", lw=1.2, ls="--", label="true $K_s$")
        shown.append(signals["stiffness"])
    if "nominal_stiffness" in signals:
        ax_k.plot(t, signals["nominal_stiffness"], color="0.5", lw=1.0, ls=":", label="nominal $K_{sn}$")
    lo, hi = _robust_limits(shown)
    ax_k.set_ylim(lo, hi)
    ax_k.set_ylabel("stiffness [N/m]")
    ax_k.set_xlabel("time [s]")
    ax_k.grid(alpha=0.3)
    ax_k.legend(loc="best", fontsize=8, frameon=False)
    if episodes:
        ax_k.text(
            0.995,
            0.02,
            "shaded: contact (|force| above 0.5 N)",
            transform=ax_k.transAxes,
            ha="right",
            va="bottom",
            fontsize=7,
            color="0.4",
        )
    fig.savefig(path, dpi=130)
    plt.close(fig)
