"""One colour per estimator, the same in every picture stiffcli draws."""

from __future__ import annotations

__all__ = ["ESTIMATOR_COLOURS"]

ESTIMATOR_COLOURS = {
    "coba": "#1f77b4",
    "coba-window": "#17becf",
    "asba": "#d62728",
    "anne": "#2ca02c",
    "rls": "#9467bd",
    "rls-joint": "#8c564b",
}
