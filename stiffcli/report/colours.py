"""One colour per estimator, the same in every picture stiffcli draws (from the registry), and the
PNG metadata."""

from __future__ import annotations

from stiffcli.estimators.registry import ESTIMATORS

__all__ = ["ESTIMATOR_COLOURS", "PNG_METADATA"]

ESTIMATOR_COLOURS = {name: spec.colour for name, spec in ESTIMATORS.items()}

# No "Software" (matplotlib's version) in the PNGs: the same input gives the same bytes, whatever
# matplotlib is installed. (matplotlib writes no date into a PNG.)
PNG_METADATA: dict[str, str | None] = {"Software": None}
