"""The medians the time base and the summaries take over long arrays are np.median's, to the bit:
the same element (or the same mean of the two middle ones), NaN wherever np.median gives NaN, and
the input left as it was unless it may be reordered."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.io.medians import median, percentile, row_medians


def _bits(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64).view(np.int64)


def _samples(rng: np.random.Generator, n: int, kind: str) -> np.ndarray:
    if kind == "normal":
        return rng.standard_normal(n)
    if kind == "repeats":  # few distinct values, signed zeros among them: ties at the middle
        return rng.choice(np.array([-0.0, 0.0, 1.5, -2.25, 1e300, -1e300]), n)
    if kind == "nan":
        x = rng.standard_normal(n)
        x[rng.integers(0, n, size=max(1, n // 7))] = np.nan
        return x
    if kind == "mostly_nan":
        x = np.full(n, np.nan)
        x[: n // 3] = rng.standard_normal(n // 3)
        return rng.permutation(x)
    x = rng.standard_normal(n)  # "inf": infinities on both sides of the middle
    x[rng.integers(0, n, size=max(1, n // 5))] = np.inf
    x[rng.integers(0, n, size=max(1, n // 9))] = -np.inf
    return x


KINDS = ["normal", "repeats", "nan", "mostly_nan", "inf"]


@pytest.mark.parametrize("vectorised", [False, True])
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", [1, 2, 3, 4, 7, 10, 101, 1000, 4097])
def test_median_is_np_median_to_the_bit(kind, n, vectorised):
    rng = np.random.default_rng([n, KINDS.index(kind)])
    for _ in range(20):
        x = _samples(rng, n, kind)
        before = x.copy()
        expected = np.median(x)
        got = median(x, vectorised=vectorised)
        assert isinstance(got, float)
        assert np.isnan(got) == np.isnan(expected)
        if not np.isnan(expected):
            assert _bits(got) == _bits(expected), (got, expected)
        assert np.array_equal(_bits(x), _bits(before))  # not reordered


@pytest.mark.parametrize("vectorised", [False, True])
@pytest.mark.parametrize("n", [2, 5, 1000, 1001])
def test_median_may_reorder_its_input_when_told(n, vectorised):
    rng = np.random.default_rng(n)
    x = rng.standard_normal(n)
    before, expected = x.copy(), np.median(x)
    assert _bits(median(x, overwrite_input=True, vectorised=vectorised)) == _bits(expected)
    assert np.array_equal(np.sort(x), np.sort(before))  # the same values, perhaps reordered


def test_median_of_nothing_is_nan_as_np_median():
    with pytest.warns(RuntimeWarning):
        expected = np.median(np.empty(0))
    assert np.isnan(expected) and np.isnan(median(np.empty(0)))


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("width", [1, 2, 3, 8, 41, 42])
def test_row_medians_are_np_median_along_rows_to_the_bit(kind, width):
    rng = np.random.default_rng([width, KINDS.index(kind), 1])
    rows = _samples(rng, 300 * width, kind).reshape(300, width)
    before = rows.copy()
    expected = np.median(rows, axis=1)
    got = row_medians(rows)
    assert got.shape == (300,)
    assert np.array_equal(np.isnan(got), np.isnan(expected))
    keep = ~np.isnan(expected)
    assert np.array_equal(_bits(got[keep]), _bits(expected[keep]))
    assert np.array_equal(_bits(rows), _bits(before))


@pytest.mark.parametrize("dtype", [np.float32, np.int64])
def test_other_types_are_np_medians_own(dtype):
    """np.median averages a float32 array's middle values in float32: that value, not float64's."""
    x = (np.random.default_rng(5).standard_normal(1000) * 1000).astype(dtype)
    assert median(x) == float(np.median(x))
    rows = x.reshape(100, 10)
    np.testing.assert_array_equal(row_medians(rows), np.median(rows, axis=1))


@pytest.mark.parametrize("q", [10, 10.0, 25, 50, 90, 95, 0, 100, 33.3])
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", [1, 2, 3, 10, 11, 101, 4096])
def test_percentile_is_np_percentile_to_the_bit(q, kind, n):
    """np.percentile's default (linear) method: the same two order statistics, the same weight
    and the same interpolation, so the same bits; NaN wherever it gives NaN."""
    rng = np.random.default_rng([n, KINDS.index(kind), 2])
    for _ in range(10):
        x = _samples(rng, n, kind)
        before = x.copy()
        with np.errstate(invalid="ignore"):
            expected = np.percentile(x, q)
            got = percentile(x, q)
        assert isinstance(got, float)
        assert np.isnan(got) == np.isnan(expected)
        if not np.isnan(expected):
            assert _bits(got) == _bits(expected), (got, expected)
        assert np.array_equal(_bits(x), _bits(before))


def test_percentile_does_not_load_numpy_ma():
    """np.percentile's interpolating path imports numpy.ma (np.unique asks whether its input is
    masked), 15-40 ms on the first call of a run; this one does not."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np; from stiffcli.io.medians import percentile, median, row_medians; "
        "x = np.random.default_rng(0).standard_normal(1001); percentile(x, 10); median(x); median(x[1:]); "
        "row_medians(x[1:].reshape(100, 10)); print('numpy.ma' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
