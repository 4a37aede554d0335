"""The one percentage format of the terminal and the reports."""

from __future__ import annotations

import math

import pytest

from stiffcli.analysis.percent import format_pct, pct


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (5.4, "5.4 %"),
        (-5.4, "\u22125.4 %"),
        (5.44, "5.4 %"),
        (5.46, "5.5 %"),
        (0.0, "0.0 %"),
        (-0.04, "0.0 %"),  # rounds to zero: no minus sign
        (1234.56, "1234.6 %"),
        (None, "–"),
        (math.nan, "–"),
        (math.inf, "–"),
    ],
)
def test_format_pct(value, text):
    assert format_pct(value) == text


def test_signed():
    assert format_pct(2.0, signed=True) == "+2.0 %"
    assert format_pct(-2.0, signed=True) == "\u22122.0 %"
    assert format_pct(0.01, signed=True) == "0.0 %"


def test_pct():
    assert pct(0.054) == pytest.approx(5.4)
    assert pct(None) is None and pct(math.nan) is None and pct(-math.inf) is None
