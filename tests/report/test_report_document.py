"""report.html and report.md of ``compare`` as documents to navigate: a table of contents, the
aggregate per estimator first, per-log configuration differences, wrapped blocks, links to the
metric definitions, captions that add to their titles, headings that do not repeat; and
aggregate.csv beside them (the browser's view: test_report_browser.py)."""

from __future__ import annotations

import csv
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

from stiffcli.analysis.aggregate import aggregate_rows
from stiffcli.app.compare import Comparison, compare_logs
from stiffcli.report.compare_files import write_comparison
from stiffcli.sim import ScenarioOptions, build_scenario, simulate_to_file
from tests.report.test_long_logs import comparison as in_memory_comparison
from tests.report.test_long_logs import long_log

CONTACT = dict(ks=500.0, duration=0.8, steps=((0.1, -5.0),), noise_std=0.04)


@pytest.fixture(scope="module")
def two_logs(tmp_path_factory) -> Path:
    """Two contact logs of one object, run with different K_sn (800 and 1000 N/m)."""
    root = tmp_path_factory.mktemp("two-logs")
    for name, ksn, seed in (("soft_ksn800", 800.0, 1), ("soft_ksn1000", 1000.0, 2)):
        config = build_scenario("contact", ScenarioOptions(ksn=ksn, seed=seed, **CONTACT))
        simulate_to_file(config, root / f"{name}.csv", scenario="contact", fmt="csv")
    return root


@pytest.fixture(scope="module")
def comp(two_logs) -> Comparison:
    return compare_logs([two_logs], estimators=["coba"], baseline="rls")


@pytest.fixture(scope="module")
def out(comp, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("report") / "out"
    write_comparison(comp, folder)
    return folder


class _Page(HTMLParser):
    """The parts of report.html these tests read: ids, links, headings, captions, the nav."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: list[str] = []
        self.hrefs: list[str] = []
        self.nav_hrefs: list[str] = []
        self.headings: list[tuple[str, str | None, str]] = []  # tag, id, text
        self.captions: list[str] = []
        self.alts: list[str] = []
        self._stack: list[tuple[str, str | None]] = []
        self._text: list[str] = []
        self._in_nav = 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if a.get("id"):
            self.ids.append(a["id"])
        if tag == "nav":
            self._in_nav += 1
        if tag == "a" and a.get("href"):
            self.hrefs.append(a["href"])
            if self._in_nav:
                self.nav_hrefs.append(a["href"])
        if tag == "img":
            self.alts.append(a.get("alt", ""))
        if tag in ("h1", "h2", "h3", "figcaption"):
            self._stack.append((tag, a.get("id")))
            self._text = []

    def handle_endtag(self, tag):
        if tag == "nav":
            self._in_nav -= 1
        if self._stack and tag == self._stack[-1][0]:
            name, ident = self._stack.pop()
            text = " ".join("".join(self._text).split())
            if name == "figcaption":
                self.captions.append(text)
            else:
                self.headings.append((name, ident, text))

    def handle_data(self, data):
        if self._stack:
            self._text.append(data)


def page(folder: Path) -> tuple[str, _Page]:
    text = (folder / "report.html").read_text()
    parsed = _Page()
    parsed.feed(text)
    return text, parsed


def md_headings(folder: Path) -> list[str]:
    return re.findall(r"^#+ (.+)$", (folder / "report.md").read_text(), flags=re.MULTILINE)


def test_html_has_a_table_of_contents_of_every_section(out):
    _, p = page(out)
    sections = [(ident, text) for tag, ident, text in p.headings if tag == "h2"]
    assert len(sections) >= 5
    assert all(ident for ident, _ in sections), sections  # every section can be linked to
    assert [f"#{ident}" for ident, _ in sections] == [h for h in p.nav_hrefs if h.lstrip("#") in dict(sections)]
    for href in p.hrefs:
        if href.startswith("#"):
            assert href[1:] in p.ids, href  # no dead link inside the page
    assert len(p.ids) == len(set(p.ids))


def test_the_aggregate_comes_first_ranked_with_the_baseline_as_reference(out, comp):
    text, p = page(out)
    sections = [t for tag, _, t in p.headings if tag == "h2"]
    assert sections[0].startswith("Aggregate"), sections
    aggregate = text[text.index("<h2") : text.index("<h2", text.index("<h2") + 1)]
    assert "rank" in aggregate and "reference" in aggregate
    assert 'class="best"' in aggregate  # the best value of each column is marked
    md = (out / "report.md").read_text()
    headings = md_headings(out)
    assert headings[1].startswith("Aggregate"), headings  # after the title
    assert md.index("reference") < md.index("## Metrics per log")


def test_metric_column_headers_link_to_their_definitions(out):
    """Every metric column header, per log and aggregated, links to its definition in the docs."""
    text, _ = page(out)
    heads = re.findall(r"<th>(.*?)</th>", text)
    linked = [re.fullmatch(r'<a href="docs/baselines.md#(metric-[a-z0-9-]+)">.*</a>', h) for h in heads]
    anchors = {m.group(1) for m in linked if m}
    per_log = {"metric-median-relative-error", "metric-time-to-band", "metric-free-space-false", "metric-rmse"}
    aggregated = {"metric-rel-error-median-pct", "metric-within-5pct-logs-pct", "metric-free-space-false-pct"}
    assert per_log | aggregated <= anchors, anchors
    plain = {re.sub("<[^>]+>", "", h) for h, m in zip(heads, linked, strict=True) if not m}
    assert plain <= {"rank", "estimator", "log", *TRACKING_HEADS, "differs from the shared configuration"}, plain
    md = (out / "report.md").read_text()
    assert "[median rel. error](docs/baselines.md#metric-median-relative-error)" in md
    docs = (Path(__file__).resolve().parents[2] / "docs" / "baselines.md").read_text()
    for anchor in aggregated:
        assert f'id="{anchor}"' in docs, anchor  # the aggregate columns are defined there


TRACKING_HEADS = ("K_sn adapted by", "retunes", "K_sn start → end [N/m]", "RMS error [N]", "max error [N]")


def test_configuration_is_shared_once_with_each_logs_differences(out, comp):
    text, p = page(out)
    md = (out / "report.md").read_text()
    for doc in (text, md):
        assert "Configuration (first log)" not in doc
        assert "nominal_stiffness = 800.0" in doc and "nominal_stiffness = 1000.0" in doc
        # the shared keys once, not once per log
        assert doc.count("kd = 10.0") == 1, doc.count("kd = 10.0")
        # tables of estimators that did not run are not shown
        for table in ("[asba]", "[anne]", "[coba-window]"):
            assert table not in doc, table
        assert "[coba]" in doc and "[rls]" in doc


def test_long_lines_wrap(out):
    text, _ = page(out)
    style = text[text.index("<style>") : text.index("</style>")]
    assert re.search(r"pre\s*{[^}]*white-space:\s*pre-wrap", style), style


def test_captions_do_not_repeat_the_titles(out):
    _, p = page(out)
    titles = {t for _, _, t in p.headings} | set(p.alts)
    assert p.alts  # there are pictures
    assert not [c for c in p.captions if c in titles], p.captions


def test_only_the_estimators_that_ran_have_rows(tmp_path, two_logs):
    comp = compare_logs([two_logs / "soft_ksn800.csv"], estimators=["coba"], baseline=None)
    write_comparison(comp, tmp_path / "out", plots=False)
    text, p = page(tmp_path / "out")
    assert "rls" not in text.split("<h2", 1)[1]  # no baseline, nowhere
    assert not re.search(r"\basba\b|\banne\b", text)


def test_markdown_has_no_repeated_heading_and_a_table_of_contents(out):
    headings = md_headings(out)
    assert len(headings) == len(set(headings)), headings
    md = (out / "report.md").read_text()
    for heading in headings[1:]:
        if not heading.startswith("Log "):
            assert f"]({_slug(heading)})" in md, heading  # in the contents


def _slug(heading: str) -> str:
    return "#" + re.sub(r"[^\w\- ]", "", heading.lower()).strip().replace(" ", "-")


def test_aggregate_csv_and_summary_json(out, comp):
    with (out / "metrics.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    expected = aggregate_rows(rows)
    with (out / "aggregate.csv").open(newline="") as fh:
        written = list(csv.DictReader(fh))
    assert [r["estimator"] for r in written] == [r["estimator"] for r in expected] == ["coba", "rls"]
    for got, want in zip(written, expected, strict=True):
        assert got["rank"] == ("" if want["rank"] is None else str(want["rank"]))
        assert got["best"] == ";".join(want["best"])
        assert got["role"] == want["role"]
        for key in ("rel_error_median_pct", "within_5pct_logs_pct", "time_to_band_median_s"):
            assert (got[key] == "") == (want[key] is None)
            if want[key] is not None:
                assert float(got[key]) == want[key]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["aggregate"] == expected


def test_report_size_follows_logs_not_samples(tmp_path):
    """Two logs of 10 s against two of 100 s (1.2 ms per sample): the self-contained report is
    about the same size (measured 374 and 363 kB before this document was reworked)."""
    sizes = {}
    for name, samples in (("short", 8_333), ("long", 83_333)):
        logs = [long_log(x, samples=samples, episodes=5, seed=i) for i, x in enumerate("ab")]
        write_comparison(in_memory_comparison(*logs), tmp_path / name)
        sizes[name] = (tmp_path / name / "report.html").stat().st_size
    assert sizes["long"] == pytest.approx(sizes["short"], rel=0.1), sizes
