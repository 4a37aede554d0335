"""What the pictures show, read back from the files: the ±5 % band, the marks of values beyond a
panel, one colour (colour-blind safe) and one name per estimator, K_sn, the estimated-against-true,
tracking and consistency pictures, and every format --plot-format/--dpi/[plots] ask for.

PNGs are read pixel by pixel (matplotlib.image), SVGs as XML through the ids (``gid``) the
artists carry, PDFs by their header and page count. The figures are built from seeded synthetic
logs on the Agg backend; the command-line tests run the real command on the sample logs.
"""

from __future__ import annotations

import itertools
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.image as mpimg  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.colors import to_rgb  # noqa: E402

from stiffcli.analysis.contact import Episode  # noqa: E402
from stiffcli.analysis.metrics import estimator_metrics  # noqa: E402
from stiffcli.app.compare import Comparison, LogComparison  # noqa: E402
from stiffcli.estimators.registry import ESTIMATORS  # noqa: E402
from stiffcli.report import compare_figures  # noqa: E402
from stiffcli.report.colours import BAND_COLOUR, ESTIMATOR_COLOURS, FORCE_COLOUR, NOMINAL_STYLE  # noqa: E402
from stiffcli.report.plot import AxisPanel, prepare_figure, render_figure, save_figure  # noqa: E402
from tests.cli_helpers import invoke, ok, one_line_error  # noqa: E402

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
SVG = "{http://www.w3.org/2000/svg}"

# Machado, Oliveira & Fernandes (2009), severity 1, on linear RGB
CVD = {
    "normal vision": np.eye(3),
    "protanopia": np.array(
        [[0.152286, 1.052583, -0.204868], [0.114503, 0.786281, 0.099216], [-0.003882, -0.048116, 1.051998]]
    ),
    "deuteranopia": np.array(
        [[0.367322, 0.860646, -0.227968], [0.280085, 0.672501, 0.047413], [-0.011820, 0.042940, 0.968881]]
    ),
    "tritanopia": np.array(
        [[1.255528, -0.076749, -0.178779], [-0.078411, 0.930809, 0.147602], [0.004733, 0.691367, 0.303900]]
    ),
}


def _lab(colour: str, vision: np.ndarray) -> np.ndarray:
    """CIELAB (D65) of ``colour`` as seen with ``vision``."""
    c = np.array(to_rgb(colour))
    linear = vision @ np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    xyz = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]]) @ np.clip(
        linear, 0, 1
    )
    xyz /= np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


@pytest.mark.parametrize("vision", list(CVD))
def test_no_two_estimators_look_alike_even_colour_blind(vision):
    """CIE76 distance of at least 15 between any two estimators' colours, and between each and
    the black of force and truth, the grey of K_sn and the band's blue (the old tab10 colours of
    coba and rls were 5.7 apart under protanopia)."""
    colours = {name: spec.colour for name, spec in ESTIMATORS.items()}
    assert len(set(map(str.lower, colours.values()))) == len(colours)
    neutral = {"force": FORCE_COLOUR, "K_sn": str(NOMINAL_STYLE["color"]), "band": BAND_COLOUR}
    for (a, ca), (b, cb) in itertools.chain(
        itertools.combinations(colours.items(), 2), itertools.product(colours.items(), neutral.items())
    ):
        distance = float(np.linalg.norm(_lab(ca, CVD[vision]) - _lab(cb, CVD[vision])))
        assert distance >= 15.0, (vision, a, b, round(distance, 1))


# ---- the stiffness figure of estimate, on a synthetic log ---------------------------------------


def _panel(*, spike: float | None = None, nominal: float = 1000.0) -> tuple[np.ndarray, AxisPanel]:
    """2 s at 1 kHz: free space, then contact with K = 1000 N/m from 0.5 s; coba settles onto
    it at 0.8 s, with an optional one-sample spike at 1.5 s."""
    rng = np.random.default_rng(7)
    t = np.arange(2000) * 1e-3
    truth = np.where(t >= 0.5, 1000.0, 0.0)
    coba = np.where(t >= 0.8, 1000.0, 600.0) + rng.normal(0, 3.0, t.size)
    if spike is not None:
        coba[1500] = spike
    signals = {
        "force": np.where(t >= 0.5, -5.0, 0.0),
        "stiffness": truth,
        "nominal_stiffness": np.full(t.size, nominal),
    }
    return t, AxisPanel("z", signals, {"coba": coba}, [Episode(500, 2000)], "rule", settled={"coba": 0.8})


def _drawn(t: np.ndarray, panel: AxisPanel, path: Path):  # type: ignore[no-untyped-def]
    fig = render_figure(prepare_figure(title="synthetic", t=t, panels=[panel]))
    fig.savefig(path, dpi=fig.dpi)
    return fig, mpimg.imread(path)[..., :3]


def _pixel(fig, ax, x: float, y: float) -> tuple[int, int]:  # type: ignore[no-untyped-def]
    """(row, column) of the image at data point (x, y) of ``ax``."""
    px, py = ax.transData.transform((x, y))
    return int(round(fig.bbox.height - py)), int(round(px))


def _is(image: np.ndarray, colour: str) -> np.ndarray:
    return np.all(np.abs(image - np.array(to_rgb(colour))) < 2.5 / 255, axis=-1)


def test_the_stiffness_panel_shows_the_5_percent_band_around_the_truth(tmp_path):
    t, panel = _panel()
    fig, image = _drawn(t, panel, tmp_path / "f.png")
    ax_k = fig.axes[1]
    band = _is(image, BAND_COLOUR)
    # at 1.2 s, between 1.01 and 1.045 times the truth: band; at 1.07 times and in free space: not
    r_lo, c = _pixel(fig, ax_k, 1.2, 1010.0)
    r_hi, _ = _pixel(fig, ax_k, 1.2, 1045.0)
    assert band[r_hi : r_lo + 1, c].all()
    assert not band[_pixel(fig, ax_k, 1.2, 1070.0)]
    assert not band[_pixel(fig, ax_k, 0.3, 0.0)] and not band[_pixel(fig, ax_k, 0.3, 30.0)]
    plt.close(fig)


def test_a_spike_beyond_the_panel_is_marked_at_its_edge(tmp_path):
    t, panel = _panel(spike=1e6)
    fig, image = _drawn(t, panel, tmp_path / "f.png")
    ax_k = fig.axes[1]
    lo, hi = ax_k.get_ylim()
    assert hi < 2e3  # the spike does not squash the panel
    coba = _is(image, ESTIMATOR_COLOURS["coba"])
    # a filled triangle (at least 5 pixels wide) just below the top edge at 1.5 s; the cut line
    # alone is 1-2 pixels wide there
    top, c = _pixel(fig, ax_k, 1.5, hi)
    widths = [coba[row, c - 10 : c + 11].sum() for row in range(top + 2, top + 12)]
    assert max(widths) >= 5, widths
    # nowhere else at that edge
    assert not coba[top + 2 : top + 12, : c - 12].any()
    plt.close(fig)


def _svg(fig, path: Path) -> ET.Element:  # type: ignore[no-untyped-def]
    save_figure(fig, path, formats=("svg",))
    return ET.parse(path).getroot()


def _group(root: ET.Element, gid: str) -> ET.Element | None:
    return next((g for g in root.iter(f"{SVG}g") if g.get("id") == gid), None)


def _stroke(group: ET.Element) -> str:
    style = next(p.get("style", "") for p in group.iter(f"{SVG}path") if "stroke" in p.get("style", ""))
    return re.search(r"stroke: (#[0-9a-f]{6})", style).group(1)  # type: ignore[union-attr]


def test_the_svg_has_the_band_the_marks_and_the_registry_colours(tmp_path):
    t, panel = _panel(spike=1e6)
    fig = render_figure(prepare_figure(title="synthetic", t=t, panels=[panel]))
    legend = [text.get_text() for text in fig.axes[1].get_legend().get_texts()]
    root = _svg(fig, tmp_path / "f.svg")
    assert _group(root, "band-5pct") is not None
    assert _stroke(_group(root, "line-coba")) == ESTIMATOR_COLOURS["coba"].lower()
    marks = _group(root, "clipped-coba-above")
    assert marks is not None and len(list(marks.iter(f"{SVG}use"))) == 1
    assert _group(root, "clipped-coba-below") is None
    assert _group(root, "time-to-band-coba") is not None
    # the registry's name, not an upper-case variant; the marks are explained
    assert "coba (±5 % from 0.8 s)" in legend and not any("COBA" in text for text in legend)
    assert any("beyond the panel" in text for text in legend)


def test_k_sn_is_inside_the_stiffness_panel(tmp_path):
    """A controller designed for 4000 N/m against a 1000 N/m object: K_sn is drawn and within
    the panel's limits."""
    t, panel = _panel(nominal=4000.0)
    fig = render_figure(prepare_figure(title="synthetic", t=t, panels=[panel]))
    ax_k = fig.axes[1]
    assert ax_k.get_ylim()[1] > 4000.0
    assert any(line.get_label() == "nominal $K_{sn}$" for line in ax_k.get_lines())
    plt.close(fig)


# ---- the pictures of compare --------------------------------------------------------------------


def _log(label: str, *, truths: tuple[float, ...], seed: int, spike: bool = False, bias: float = 1.0) -> LogComparison:
    """Presses of 0.5 s, one per value of ``truths``, with rls and rls-joint estimates (rls-joint
    ``bias`` times the truth), force, input force, K_sn and their metrics."""
    rng = np.random.default_rng(seed)
    n_press = len(truths)
    t = np.arange(n_press * 1000) * 1e-3
    phase = np.arange(t.size) % 1000
    inside = (phase >= 250) & (phase < 750)
    truth = np.where(inside, np.repeat(truths, 1000), 0.0)
    force = np.where(inside, -5.0, 0.0) + rng.normal(0, 0.02, t.size)
    lc = LogComparison(path=Path(f"{label}.csv"), label=label, force=force, force_t=t, truth=truth)
    lc.reference, lc.nominal, lc.designed = np.where(inside, -5.0, 0.0), np.full(t.size, 800.0), force * 0.9
    lc.tracking = {"adapted_by": "no", "rms_error_N": 0.1, "max_error_N": 0.3}
    edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(np.int8), [0]])))
    episodes = [Episode(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]
    lc.episodes = [(float(t[e.start]), float(t[e.stop - 1])) for e in episodes]
    for name, factor in (("rls", 1.0), ("rls-joint", bias)):
        k = truth * factor + rng.normal(0, 0.01 * max(truths), t.size)
        if spike and name == "rls":
            k[1300] = 1e7
        lc.t[name], lc.estimates[name] = t, k
        lc.metrics[name] = estimator_metrics(t, k, force=force, truth=truth, episodes=episodes)
    return lc


def _comparison(*logs: LogComparison) -> Comparison:
    return Comparison(logs=list(logs), estimators=["rls", "rls-joint"], baseline=None)


def test_the_log_picture_marks_spikes_in_both_panels_and_draws_k_sn(tmp_path):
    lc = _log("a", truths=(500.0, 500.0), seed=1, spike=True)
    fig = compare_figures.log_figure(lc)
    ax_k = fig.axes[1]
    assert ax_k.get_ylim()[1] < 1e4
    assert any(line.get_label() == "nominal $K_{sn}$" for line in ax_k.get_lines())
    root = _svg(fig, tmp_path / "a.svg")
    for gid in ("band-5pct", "band-5pct-error", "clipped-rls-above", "clipped-error-rls-above", "time-to-band-rls"):
        assert _group(root, gid) is not None, gid
    assert _group(root, "clipped-rls-joint-above") is None  # no spike of its own
    for name in ("rls", "rls-joint"):
        assert _stroke(_group(root, f"line-{name}")) == ESTIMATOR_COLOURS[name].lower()


def test_estimated_against_true_labels_logs_shows_spreads_and_goes_logarithmic(tmp_path):
    wide = _comparison(_log("soft", truths=(300.0, 400.0), seed=2), _log("hard", truths=(6000.0,), seed=3, bias=1.2))
    fig = compare_figures.scatter_figure(wide)
    assert fig is not None
    (ax,) = fig.axes
    assert ax.get_xscale() == ax.get_yscale() == "log"
    labels = [text.get_text() for text in ax.get_legend().get_texts()]
    assert {"rls", "rls-joint", "soft", "hard"} <= set(labels)
    # a marker per log: the two logs' point collections have different marker paths
    markers = {}
    for coll in ax.collections:
        if coll.get_offsets().shape[0] and coll.get_gid() is None and coll.get_paths():
            x = coll.get_offsets()[0][0]
            markers.setdefault("hard" if x > 1000 else "soft", set()).add(coll.get_paths()[0].vertices.tobytes())
    assert markers["soft"].isdisjoint(markers["hard"])
    # the bars: one per episode, as long as the metrics' episode_spread
    bars = next(c for c in ax.collections if c.get_gid() == "spread-rls")
    lengths = sorted(float(abs(seg[1, 1] - seg[0, 1])) for seg in bars.get_segments())
    spreads = sorted(s for lc in wide.logs for s in lc.metrics["rls"]["episode_spread"])
    np.testing.assert_allclose(lengths, spreads, rtol=1e-9)
    plt.close(fig)
    narrow = compare_figures.scatter_figure(_comparison(_log("n", truths=(900.0, 1100.0), seed=4)))
    assert narrow is not None and narrow.axes[0].get_xscale() == "linear"
    plt.close(narrow)


def test_tracking_panels_have_their_own_time_range_and_one_legend():
    short, long = _log("short", truths=(500.0,), seed=5), _log("long", truths=(500.0,) * 3, seed=6)
    fig = compare_figures.tracking_figure([short, long])
    ax_short, ax_long = fig.axes
    assert ax_short.get_xlim() == pytest.approx((0.0, 0.999))
    assert ax_long.get_xlim() == pytest.approx((0.0, 2.999))
    assert ax_short.get_legend() is None and ax_long.get_legend() is None and len(fig.legends) == 1
    plt.close(fig)


def test_consistency_has_a_legend_and_the_truth_of_each_episode():
    lc = _log("steps", truths=(300.0, 600.0, 900.0), seed=8)
    fig = compare_figures.consistency_figure(_comparison(lc))
    assert fig is not None
    (ax,) = fig.axes
    labels = [text.get_text() for text in ax.get_legend().get_texts()]
    assert {"rls", "rls-joint", "the episode's true stiffness"} <= set(labels)
    truths = [c for c in ax.collections if c.get_gid() == "truth-episodes"]
    assert len(truths) == 2  # one per box
    np.testing.assert_allclose(truths[0].get_offsets()[:, 1], [300.0, 600.0, 900.0])
    plt.close(fig)


# ---- formats, dpi and [plots] on the command line ------------------------------------------------

MATCHED = SAMPLES / "matched_ks1000.csv"


def _pdf_pages(path: Path) -> int:
    return len(re.findall(rb"/Type\s*/Page[^s]", path.read_bytes()))


def test_estimate_writes_each_format_and_the_dpi(tmp_path):
    out = tmp_path / "out"
    ok(invoke("estimate", MATCHED, "-e", "rls", "-o", out, "--plot-format", "png,pdf,svg", "--dpi", "200"))
    assert (out / "stiffness.pdf").read_bytes().startswith(b"%PDF") and _pdf_pages(out / "stiffness.pdf") == 1
    assert ET.parse(out / "stiffness.svg").getroot().tag == f"{SVG}svg"
    assert mpimg.imread(out / "stiffness.png").shape[1] == 9 * 200
    # a forced rerun in PNG only leaves no stale PDF or SVG
    ok(invoke("estimate", MATCHED, "-e", "rls", "-o", out, "--force"))
    assert sorted(p.name for p in out.iterdir()) == ["estimates.csv", "stiffness.png", "summary.json"]
    assert mpimg.imread(out / "stiffness.png").shape[1] == 9 * 130


def test_plots_table_of_the_config_and_the_command_line_over_it(tmp_path):
    config = tmp_path / "c.toml"
    config.write_text('[plots]\nformat = ["svg", "pdf"]\ndpi = 60\n')
    ok(invoke("estimate", MATCHED, "-e", "rls", "-c", config, "-o", tmp_path / "a"))
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == [
        "estimates.csv",
        "stiffness.pdf",
        "stiffness.svg",
        "summary.json",
    ]
    ok(invoke("estimate", MATCHED, "-e", "rls", "-c", config, "--plot-format", "png", "-o", tmp_path / "b"))
    assert mpimg.imread(tmp_path / "b" / "stiffness.png").shape[1] == 9 * 60  # dpi from the config


@pytest.mark.parametrize(
    "table, message",
    [
        ('format = ["gif"]', "[plots] format: unknown picture format 'gif'; use png, pdf or svg"),
        ('format = ["png", "png"]', "[plots] format must name each format once"),
        ("dpi = 5", "[plots] dpi must be within [20, 1200] dots per inch, got 5"),
        ("dpi = 100.5", "[plots] dpi must be a whole number, got 100.5"),
        ("colour = 1", "unknown key 'colour' in [plots]"),
    ],
)
def test_a_bad_plots_table_is_one_error_line(tmp_path, table, message):
    config = tmp_path / "c.toml"
    config.write_text(f"[plots]\n{table}\n")
    one_line_error(invoke("estimate", MATCHED, "-e", "rls", "-c", config, "-o", tmp_path / "o"), message)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", ["estimate", "compare"])
@pytest.mark.parametrize(
    "option, message",
    [
        (("--plot-format", "png,gif"), "Invalid value for --plot-format: unknown picture format 'gif'"),
        (("--plot-format", "svg,svg"), "Invalid value for --plot-format: must name each format once"),
        (("--dpi", "5"), "Invalid value for '--dpi': 5 is not in the range 20<=x<=1200"),
    ],
)
def test_a_bad_plot_option_is_a_usage_error(tmp_path, command, option, message):
    result = invoke(command, MATCHED, *option, "-o", tmp_path / "o")
    assert result.exit_code == 2 and "Traceback" not in result.output
    errors = [line for line in result.stderr.splitlines() if line.startswith("Error:")]
    assert len(errors) == 1 and message in errors[0], result.stderr
    assert not (tmp_path / "o").exists()


def test_compare_writes_each_format_and_the_report_shows_the_svg(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    out = tmp_path / "cmp"
    result = ok(invoke("compare", MATCHED, "-e", "rls", "-o", out, "--plot-format", "svg,pdf"))
    names = sorted(p.name for p in out.iterdir())
    assert "matched_ks1000.svg" in names and "matched_ks1000.pdf" in names
    assert not any(n.endswith(".png") for n in names)
    assert "and 3 picture(s)" in result.stdout  # each picture counted once, in any formats
    html = (out / "report.html").read_text()
    assert html.count('src="data:image/svg+xml;base64,') == 3
    assert "![matched_ks1000](matched_ks1000.svg)" in (out / "report.md").read_text()
    ok(invoke("compare", MATCHED, "-e", "rls", "-o", out, "--force"))
    assert not any(p.suffix in (".svg", ".pdf") for p in out.iterdir())
