"""One colour per estimator, the same in every picture stiffcli draws, and the PNG metadata."""

from __future__ import annotations

__all__ = ["ESTIMATOR_COLOURS", "PNG_METADATA"]

ESTIMATOR_COLOURS = {
    "coba": "#1f77b4",
    "coba-window": "#17becf",
    "asba": "#d62728",
    "anne": "#2ca02c",
    "rls": "#9467bd",
    "rls-joint": "#8c564b",
}

# No "Software" (matplotlib's version) in the PNGs: the same input gives the same bytes, whatever
# matplotlib is installed. (matplotlib writes no date into a PNG.)
PNG_METADATA: dict[str, str | None] = {"Software": None}
