"""The stiffness figure's decimation: what a long log's lines are drawn through."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.report.plot import AxisPanel, FigureSpec, draw_figure, envelope, panel_pixels, prepare_figure


def _slices(n: int, columns: int) -> list[np.ndarray]:
    # slice j holds samples floor(j n / columns) .. floor((j + 1) n / columns) - 1
    return [np.arange(j * n // columns, (j + 1) * n // columns) for j in range(columns)]


@pytest.mark.parametrize("n, columns", [(10_000, 1047), (5_000, 7), (2_095, 1047)])
def test_envelope_is_the_min_and_max_of_each_slice_in_time_order(n, columns):
    rng = np.random.default_rng(n)
    t = np.cumsum(rng.uniform(0.5, 1.5, n))
    y = rng.normal(size=n)
    tt, yy = envelope(t, y, columns)
    assert tt.shape == yy.shape == (2 * columns,)
    assert np.all(np.diff(tt) >= 0)
    for j, idx in enumerate(_slices(n, columns)):
        # the slices cover the samples once each, in order, of nearly equal length
        assert abs(idx.size - n / columns) <= 1
        assert (yy[2 * j], yy[2 * j + 1]) == (y[idx].min(), y[idx].max())
        assert (tt[2 * j], tt[2 * j + 1]) == (t[idx[0]], t[idx[-1]])


def test_a_one_sample_spike_survives_and_nan_is_skipped_or_a_gap():
    n, columns = 100_000, 500
    t = np.arange(n) * 1e-3
    y = np.zeros(n)
    y[31_337] = 5.0  # one sample
    y[50_000:50_100] = np.nan  # inside a slice of 200 samples
    y[80_000:80_200] = np.nan  # exactly one slice
    tt, yy = envelope(t, y, columns)
    # drawn within its slice of 200 samples (one pixel column)
    assert np.nanmax(yy) == 5.0 and t[31_200] <= tt[np.nanargmax(yy)] <= t[31_399]
    assert np.all(yy[500:502] == 0.0)
    assert np.isnan(yy[800:802]).all() and np.isnan(yy).sum() == 2


def test_a_short_signal_is_drawn_as_it_is():
    t, y = np.arange(10.0), np.arange(10.0) ** 2
    tt, yy = envelope(t, y, 5)
    assert tt is t and yy is y


@pytest.mark.parametrize("axes", [1, 2, 3])
def test_the_envelope_has_a_bucket_for_every_pixel_column_of_a_panel(axes, tmp_path):
    """The decimation's resolution comes from the figure's own layout: measured on the drawn figure,
    each panel is at most one pixel wider than its number of buckets."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = 50_000
    t = np.arange(n) * 1.2e-3
    panels = [AxisPanel(a, {"force": np.sin(t)}, {"coba": np.full(n, 800.0)}) for a in "xyz"[:axes]]
    spec = prepare_figure(title="layout", t=t, panels=panels)
    assert isinstance(spec, FigureSpec)
    buckets = {line.t.shape[0] // 2 for column in spec.columns for line in column.force + column.stiffness}
    assert buckets == {panel_pixels(axes)}
    opened = set(plt.get_fignums())
    draw_figure(spec, tmp_path / "f.png")
    assert set(plt.get_fignums()) == opened  # the figure is closed
    # redraw the same layout and measure its panels in pixels
    from stiffcli.report import plot

    width = plot._figure_width(axes)
    fig, ax = plt.subplots(2, axes, squeeze=False, figsize=(width, 6.2), dpi=plot._DPI)
    fig.subplots_adjust(left=plot._LEFT_IN / width, right=1 - plot._RIGHT_IN / width, wspace=plot._WSPACE)
    fig.canvas.draw()
    measured = ax[0, 0].get_window_extent().width
    plt.close(fig)
    assert measured <= panel_pixels(axes) <= measured + 1
