"""How every picture stiffcli draws looks: one colour per estimator (from the registry, the
Okabe–Ito palette, colour-blind safe), the neutral colours of the force, the truth and K_sn, the
±5 % band, and the metadata each format gets."""

from __future__ import annotations

from stiffcli.estimators.registry import ESTIMATORS

__all__ = [
    "BAND_COLOUR",
    "ESTIMATOR_COLOURS",
    "FORCE_COLOUR",
    "METADATA",
    "NOMINAL_STYLE",
    "PNG_METADATA",
    "TRUTH_STYLE",
]

ESTIMATOR_COLOURS = {name: spec.colour for name, spec in ESTIMATORS.items()}

# the lines that are not estimates are black and greys: no estimator's colour means anything else
FORCE_COLOUR = "#000000"
TRUTH_STYLE: dict[str, object] = {"color": "#000000", "ls": "--", "lw": 1.2}
NOMINAL_STYLE: dict[str, object] = {"color": "0.4", "ls": "-.", "lw": 1.1}
# the ±5 % band around the truth: a pale blue, a little darker than the contact grey, none of the lines'
BAND_COLOUR = "#CFE3F0"

# No "Software"/"Creator"/date in the files: the same input gives the same bytes, whatever
# matplotlib is installed and whenever it runs. (matplotlib writes no date into a PNG.)
PNG_METADATA: dict[str, str | None] = {"Software": None}
METADATA: dict[str, dict[str, str | None]] = {
    "png": PNG_METADATA,
    "pdf": {"Creator": None, "Producer": None, "CreationDate": None},
    "svg": {"Creator": None, "Date": None},
}
