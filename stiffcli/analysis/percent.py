"""The one way a relative error [%] is written for people: on the terminal, in the reports.

Files for programs (metrics.csv, summary.json) keep the full precision; the columns say ``_pct``.
"""

from __future__ import annotations

import math

__all__ = ["PCT_DECIMALS", "format_pct", "pct"]

PCT_DECIMALS = 1


def pct(fraction: float | None) -> float | None:
    """A fraction (0.054) as a percentage (5.4); None, NaN and infinities as None."""
    if fraction is None or not math.isfinite(fraction):
        return None
    return 100.0 * float(fraction)


def format_pct(value_pct: float | None, *, signed: bool = False) -> str:
    """``5.4 %`` from 5.4 [%], one decimal place, a minus sign (U+2212) below zero and, with
    ``signed``, a plus sign above it; "–" for None or a value that is not finite.

    A value that rounds to zero is "0.0 %", never "−0.0 %".
    """
    if value_pct is None or not math.isfinite(value_pct):
        return "–"
    text = f"{abs(value_pct):.{PCT_DECIMALS}f}"
    if float(text) == 0.0:
        return f"{text} %"
    sign = "\u2212" if value_pct < 0 else ("+" if signed else "")
    return f"{sign}{text} %"
