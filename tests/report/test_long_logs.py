"""``compare`` on long logs with many contact episodes: drawing, terminal and report follow pixels,
logs and estimators, not episodes or samples (docs/baselines.md, "Long logs").

The comparisons are built in memory (numpy, seeded) the way ``compare_logs`` builds them, so a
log of a million samples and a thousand episodes costs no estimator run; the figures are built on
the Agg backend and inspected without being saved.
"""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.collections import Collection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from stiffcli.analysis.contact import Episode  # noqa: E402
from stiffcli.analysis.metrics import estimator_metrics  # noqa: E402
from stiffcli.app.compare import Comparison, LogComparison  # noqa: E402
from stiffcli.report import compare_figures  # noqa: E402
from stiffcli.report.compare_files import REPORT_BUDGET_BYTES, write_comparison  # noqa: E402
from stiffcli.report.plot import AxisPanel, envelope, merge_spans, prepare_figure  # noqa: E402
from stiffcli.report.text import comparison_lines  # noqa: E402

ESTIMATORS = ("rls", "rls-joint")


def long_log(
    label: str, *, samples: int, episodes: int, seed: int = 0, estimators: tuple[str, ...] = ESTIMATORS
) -> LogComparison:
    """A log of ``samples`` irregular stamps with ``episodes`` evenly spread presses (K = 480 N/m
    in contact, 0 outside), force, truth and a noisy estimate per estimator, with their metrics."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.014, 0.020, samples))
    phase = (np.arange(samples) * episodes / samples) % 1.0
    inside = (phase > 0.2) & (phase < 0.8)
    force = np.where(inside, 5.0, 0.0) + rng.normal(0, 0.05, samples)
    truth = np.where(inside, 480.0, 0.0)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(np.int8), [0]])))
    eps = [Episode(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]
    lc = LogComparison(path=Path(f"{label}.csv"), label=label, force=force, force_t=t, truth=truth)
    lc.episodes = [(float(t[e.start]), float(t[e.stop - 1])) for e in eps]
    for i, name in enumerate(estimators):
        k = np.where(inside, 480.0 + 10 * i, 0.0) + rng.normal(0, 5.0, samples)
        lc.t[name], lc.estimates[name] = t, k
        lc.metrics[name] = estimator_metrics(t, k, force=force, truth=truth, episodes=eps)
    return lc


def comparison(*logs: LogComparison) -> Comparison:
    return Comparison(logs=list(logs), estimators=list(logs[0].estimates), baseline=None)


def figure_load(fig: Figure) -> tuple[int, int]:
    """(number of artists, number of path vertices and collection offsets) drawn in ``fig``."""
    artists = vertices = 0
    for ax in fig.axes:
        for artist in ax.get_children():
            if isinstance(artist, Line2D):
                artists += 1
                vertices += len(artist.get_xydata())
            elif isinstance(artist, Collection):
                artists += 1
                vertices += sum(len(p.vertices) for p in artist.get_paths()) + len(artist.get_offsets())
            elif isinstance(artist, Patch):
                artists += 1
                vertices += len(artist.get_path().vertices)
    return artists, vertices


def compare_loads(lc: LogComparison) -> dict[str, tuple[int, int]]:
    comp = comparison(lc)
    figures = {
        "log": compare_figures.log_figure(lc),
        "tracking": compare_figures.tracking_figure([lc]),
        "scatter": compare_figures.scatter_figure(comp),
        "consistency": compare_figures.consistency_figure(comp),
    }
    loads = {}
    for name, fig in figures.items():
        assert fig is not None, name
        loads[name] = figure_load(fig)
        plt.close(fig)
    return loads


def pixel_width(fig_name: str, lc: LogComparison) -> int:
    fig = getattr(compare_figures, f"{fig_name}_figure")(lc if fig_name == "log" else comparison(lc))
    width = int(np.ceil(fig.get_figwidth() * fig.dpi))
    plt.close(fig)
    return width


def test_every_compare_figure_has_the_same_artists_for_10_and_1000_episodes():
    few = compare_loads(long_log("few", samples=20_000, episodes=10))
    many = compare_loads(long_log("many", samples=20_000, episodes=1000))
    for name in few:
        assert few[name][0] == many[name][0], (name, few[name], many[name])


@pytest.mark.parametrize("episodes", [10, 1000])
def test_compare_figures_vertices_are_bounded_by_the_pixel_width(episodes):
    """From 2e4 to 1e6 samples, each figure draws no more points than a small multiple of its
    width in pixels (per line: two per pixel column; per shading: four per merged span)."""
    small = compare_loads(long_log("small", samples=20_000, episodes=episodes))
    big_log = long_log("big", samples=1_000_000, episodes=episodes, seed=1)
    big = compare_loads(big_log)
    width = pixel_width("log", big_log)
    for name in small:
        assert small[name][0] == big[name][0], name
        assert big[name][1] < 40 * width, (name, big[name], width)
    # the per-log figure: 3 panels, force (1 line), stiffness (2 estimates + truth), error (2 lines)
    assert big["log"][1] < (6 * 2 + 3 * 5) * width


def test_the_estimate_figure_is_bounded_too():
    def load(samples: int, episodes: int) -> tuple[int, int]:
        lc = long_log("x", samples=samples, episodes=episodes)
        eps = [
            Episode(int(np.searchsorted(lc.force_t, a)), int(np.searchsorted(lc.force_t, b)) + 1)
            for a, b in lc.episodes
        ]
        panel = AxisPanel("z", {"force": lc.force, "stiffness": lc.truth}, dict(lc.estimates), eps, "rule")
        spec = prepare_figure(title="x", t=lc.force_t, panels=[panel])
        (column,) = spec.columns
        return len(column.spans), sum(len(ln.t) for ln in column.force + column.stiffness)

    spans, points = load(1_000_000, 5000)
    assert spans <= 1200 and points <= 4 * 2 * 1200
    assert load(10_000, 10)[0] == 10  # spans a pixel or more apart are kept apart


def test_envelope_keeps_every_columns_min_and_max_and_a_one_sample_spike():
    rng = np.random.default_rng(3)
    n, columns = 100_003, 997
    t = np.cumsum(rng.uniform(0.014, 0.020, n))
    y = rng.normal(0, 1, n)
    y[54_321] = 40.0  # one sample
    y[77_777] = -40.0
    tt, yy = envelope(t, y, columns)
    assert tt.shape == yy.shape == (2 * columns,)
    assert np.all(np.diff(tt) >= 0)
    edges = np.linspace(0, n, columns + 1).astype(np.int64)
    for i in range(columns):
        part = y[edges[i] : edges[i + 1]]
        assert yy[2 * i] == part.min() and yy[2 * i + 1] == part.max()
        assert tt[2 * i] == t[edges[i]] and tt[2 * i + 1] == t[edges[i + 1] - 1]
    assert yy.max() == 40.0 and yy.min() == -40.0


def test_merge_spans_leaves_no_gap_below_the_resolution_and_covers_every_span():
    rng = np.random.default_rng(4)
    starts = np.sort(rng.uniform(0, 100, 3000))
    spans = [(float(a), float(a + w)) for a, w in zip(starts, rng.uniform(0.001, 0.05, 3000), strict=True)]
    merged = merge_spans(spans, 0.1)
    assert len(merged) <= 100 / 0.1 + 1
    assert all(b[0] - a[1] >= 0.1 for a, b in zip(merged, merged[1:], strict=False))
    for a, b in spans:  # every span is inside a merged one
        assert any(m0 <= a and b <= m1 for m0, m1 in merged)


def test_terminal_has_one_line_per_log_and_estimator_whatever_the_episodes():
    logs = [long_log("one", samples=5_000, episodes=1), long_log("many", samples=50_000, episodes=400, seed=2)]
    lines = list(comparison_lines(comparison(*logs), Path("out"), ["metrics.csv", "a.png"]))
    assert len(lines) == len(logs) * len(ESTIMATORS) + 1
    assert all(len(line) < 120 for line in lines), lines
    many = [line for line in lines if line.startswith("many:")]
    assert len(many) == len(ESTIMATORS)
    medians = logs[1].metrics["rls"]["episode_medians"]
    assert f"{np.median(medians):.0f} N/m" in many[0] and "400 episodes" in many[0]
    assert len(re.findall(r"\d+", many[0])) < 12  # a summary, not the list of 400 medians


def _report_sizes(tmp_path: Path, name: str, *logs: LogComparison, plots: bool) -> tuple[int, int]:
    out = tmp_path / name
    write_comparison(comparison(*logs), out, plots=plots)
    return (out / "report.html").stat().st_size, (out / "report.md").stat().st_size


def test_report_size_does_not_grow_with_episodes(tmp_path):
    few = _report_sizes(tmp_path, "few", long_log("log", samples=20_000, episodes=10), plots=False)
    many = _report_sizes(tmp_path, "many", long_log("log", samples=20_000, episodes=1000), plots=False)
    assert abs(many[0] - few[0]) < 300 and abs(many[1] - few[1]) < 300, (few, many)


def test_report_with_pictures_does_not_grow_with_episodes(tmp_path):
    """The pictures have a fixed size in pixels: the self-contained report.html of a log with a
    thousand episodes is about that of the same log with ten (measured 261 and 314 kB, the
    difference the consistency picture's dots; five logs of 360 episodes took 2.1 MB before the
    pictures followed pixels)."""
    few, _ = _report_sizes(tmp_path, "few", long_log("log", samples=20_000, episodes=10), plots=True)
    many, _ = _report_sizes(tmp_path, "many", long_log("log", samples=20_000, episodes=1000), plots=True)
    assert abs(many - few) < 0.3 * few, (few, many)
    # no larger: a thousand presses blur into solid blocks, which compress better than ten do
    assert (tmp_path / "many" / "log.png").stat().st_size <= 1.1 * (tmp_path / "few" / "log.png").stat().st_size


def test_five_long_logs_with_four_estimators_stay_within_the_report_budget(tmp_path):
    four = ("rls", "rls-joint", "coba", "asba")
    logs = [long_log(f"log{i}", samples=25_000, episodes=360, seed=i, estimators=four) for i in range(5)]
    html, md = _report_sizes(tmp_path, "five", *logs, plots=False)
    assert html < REPORT_BUDGET_BYTES and md < REPORT_BUDGET_BYTES
    # and far from it: 20 rows of well under 1 kB each
    assert html < 40_000 and md < 40_000, (html, md)
