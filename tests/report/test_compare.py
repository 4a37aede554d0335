"""``stiffcli compare`` as a library: compare_logs and write_comparison (find_logs: tests/io/test_discover.py).

Every log is simulated in ``tmp_path`` with the thesis loop; ASBA's curve bank is cached under a
temporary XDG_CACHE_HOME, never in the user's home.
"""

from __future__ import annotations

import base64
import csv
import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from stiffcli.analysis.metrics import estimator_metrics
from stiffcli.analysis.summary import contact_episodes
from stiffcli.app.compare import Comparison, compare_logs
from stiffcli.app.estimate import estimate_log
from stiffcli.config import dump_toml
from stiffcli.errors import ConfigError, OutputError, StiffcliError
from stiffcli.estimators.registry import ESTIMATORS
from stiffcli.io import csv_text
from stiffcli.report import compare_files as compare_module
from stiffcli.report.compare_files import write_comparison
from stiffcli.sim import ScenarioOptions, build_scenario, simulate_to_file

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SCALAR_METRICS = (
    "time_to_band_from_contact_s",
    "steady_state_error_pct",
    "rmse",
    "median_relative_error_pct",
    "consistency_ratio",
    "free_space_false_pct",
    "episodes",
    "samples",
)
LIST_METRICS = ("episode_medians", "episode_spread")


@pytest.fixture(scope="module", autouse=True)
def xdg_cache(tmp_path_factory):
    """ASBA's bank cache goes to a temporary folder for the whole module."""
    cache = tmp_path_factory.mktemp("xdg-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CACHE_HOME", str(cache))
        yield cache


def _simulate(path: Path, scenario: str, *, fmt: str = "csv", **options) -> Path:
    config = build_scenario(scenario, ScenarioOptions(**options))
    simulate_to_file(config, path, scenario=scenario, fmt=fmt)
    return path


def _step(path: Path, **options) -> Path:
    """K_s = 2000 N/m under K_sn = 1000 N/m, a -5 N step at 0.2 s: COBA must move from 1000 to 2000."""
    defaults = dict(ks=2000.0, ksn=1000.0, duration=1.0, steps=((0.2, -5.0),), noise_std=0.04, seed=1)
    return _simulate(path, "step", **(defaults | options))


CONTACT = dict(ks=500.0, ksn=800.0, duration=1.2, steps=((0.1, -5.0),), noise_std=0.04, seed=2)


def _drop_columns(src: Path, dst: Path, *columns: str) -> Path:
    """A copy of a simulated CSV log (and its sidecar) without some columns; without the
    ``stiffness`` column the sidecar loses its [simulate] table too, whose schedule is the truth."""
    frame = pd.read_csv(src)
    t = frame.pop("t").to_numpy()
    kept = {name: frame[name].to_numpy() for name in frame.columns if name not in columns}
    dst.write_text(csv_text(t, kept))
    sidecar = tomllib.loads(src.with_suffix(".toml").read_text())
    if "stiffness" in columns:
        sidecar.pop("simulate", None)
    dst.with_suffix(".toml").write_text(dump_toml(sidecar))
    return dst


@pytest.fixture(scope="module")
def three_logs(tmp_path_factory, xdg_cache) -> Path:
    """A step log, a contact log with position, and the same contact run as MCAP (same stem)."""
    root = tmp_path_factory.mktemp("three-logs")
    _step(root / "step.csv")
    _simulate(root / "contact.csv", "contact", **CONTACT)
    _simulate(root / "contact.mcap", "contact", fmt="mcap", **CONTACT)
    return root


@pytest.fixture(scope="module")
def comparison(three_logs) -> Comparison:
    return compare_logs([three_logs], estimators=["coba", "asba"], baseline="rls")


@pytest.fixture(scope="module")
def report(comparison, tmp_path_factory) -> tuple[Path, list[str]]:
    out = tmp_path_factory.mktemp("report") / "out"
    written = write_comparison(comparison, out)
    return out, written


def tree(root: Path):
    if not root.exists():
        return None
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None) for p in sorted(root.rglob("*"))}


def _strict_json(text: str):
    def no_constant(name):
        raise AssertionError(f"summary.json holds {name}, which is not JSON")

    return json.loads(text, parse_constant=no_constant)


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _csv_number(text: str) -> float | None:
    return None if text == "" else float(text)


# --- compare_logs --------------------------------------------------------------------------------


def test_every_log_and_estimator_has_metrics(comparison, three_logs):
    assert comparison.estimators == ["coba", "asba", "rls"] and comparison.baseline == "rls"
    assert [lc.path for lc in comparison.logs] == [
        three_logs / "contact.csv",
        three_logs / "contact.mcap",
        three_logs / "step.csv",
    ]
    # the two "contact" logs get unique labels by their format; the step log keeps its stem
    assert [lc.label for lc in comparison.logs] == ["contact-csv", "contact-mcap", "step"]
    assert comparison.skipped == {}
    for lc in comparison.logs:
        assert lc.unavailable == {}
        assert set(lc.metrics) == {"coba", "asba", "rls"}
        assert lc.truth is not None and len(lc.episodes) == 1
        for name in ("coba", "asba", "rls"):
            assert lc.metrics[name]["episodes"] == 1
        for name in ("coba", "rls"):
            assert lc.metrics[name]["rmse"] is not None  # the truth reached the metrics
        # asba after free space has no estimate (NaN: docs/asba.md), so no error to measure
        if lc.metrics["asba"]["rmse"] is None:
            assert np.isnan(lc.estimates["asba"][-100:]).all()


def test_metrics_are_those_of_each_estimate(comparison):
    """compare's numbers are estimator_metrics of estimate_log's trace, log by log."""
    for lc in comparison.logs:
        for name in comparison.estimators:
            (result,) = estimate_log(lc.path, estimators=(name,)).axes
            force = result.log.signals["force"]
            expected = estimator_metrics(
                result.log.t,
                result.traces[0].estimate,
                force=force,
                truth=result.log.signals["stiffness"],
                episodes=contact_episodes(result.log.t, force),
            )
            assert lc.metrics[name] == expected, (lc.label, name)
            np.testing.assert_array_equal(lc.estimates[name], result.traces[0].estimate)


def test_mcap_copy_gives_the_csv_numbers(comparison):
    by_label = {lc.label: lc for lc in comparison.logs}
    csv_log, mcap_log = by_label["contact-csv"], by_label["contact-mcap"]
    for name in comparison.estimators:
        a, b = csv_log.metrics[name], mcap_log.metrics[name]
        assert a["samples"] == b["samples"] and a["episodes"] == b["episodes"]
        assert (a["rmse"] is None) == (b["rmse"] is None), name
        if a["rmse"] is not None:
            assert b["rmse"] == pytest.approx(a["rmse"], rel=1e-6), name
        assert [m is None for m in b["episode_medians"]] == [m is None for m in a["episode_medians"]], name
        known = [(x, y) for x, y in zip(a["episode_medians"], b["episode_medians"], strict=True) if x is not None]
        assert [y for _, y in known] == pytest.approx([x for x, _ in known], rel=1e-6), name


def test_coba_finds_the_step_stiffness(comparison):
    """K_s = 2000 N/m under K_sn = 1000 N/m: within 5 % after the step, and stays there."""
    step = next(lc for lc in comparison.logs if lc.label == "step")
    coba = step.metrics["coba"]
    assert coba["time_to_band_from_contact_s"] is not None and 0.0 < coba["time_to_band_from_contact_s"] < 0.7
    assert coba["episode_medians"][0] == pytest.approx(2000.0, rel=0.05)
    assert coba["steady_state_error_pct"] < 5.0


def test_asba_bank_cache_stays_in_the_temporary_cache(comparison, xdg_cache):
    assert list((xdg_cache / "stiffcli").glob("asba-bank-*.npz"))


def test_baseline_without_position_is_unavailable(tmp_path):
    full = _simulate(tmp_path / "full.csv", "contact", **CONTACT)
    nopos = _drop_columns(full, tmp_path / "nopos.csv", "position")
    comp = compare_logs([nopos], estimators=["coba", "asba"], baseline="rls")
    (lc,) = comp.logs
    assert set(lc.unavailable) == {"rls"}
    assert "position" in lc.unavailable["rls"]
    assert set(lc.metrics) == {"coba", "asba"}
    assert "rls" not in lc.estimates
    assert lc.metrics["coba"]["rmse"] is not None and lc.metrics["asba"]["episodes"] == 1
    written = write_comparison(comp, tmp_path / "out", plots=False)
    rows = {r["estimator"]: r for r in _csv_rows(tmp_path / "out" / "metrics.csv")}
    assert rows["rls"]["available"] == "False" and "position" in rows["rls"]["reason"]
    assert rows["rls"]["role"] == "baseline" and rows["rls"]["rmse"] == ""
    assert rows["coba"]["available"] == "True" and float(rows["coba"]["rmse"]) == lc.metrics["coba"]["rmse"]
    summary = _strict_json((tmp_path / "out" / "summary.json").read_text())
    assert "position" in summary["logs"][0]["unavailable"]["rls"]
    assert not any(w.endswith(".png") for w in written)


@pytest.mark.parametrize("bad", [{"estimators": ["coba", "kalman"]}, {"estimators": ["coba"], "baseline": "kalman"}])
def test_unknown_estimator_lists_the_available_ones(three_logs, bad):
    with pytest.raises(ConfigError) as info:
        compare_logs([three_logs], **({"baseline": None} | bad))
    message = str(info.value)
    assert "unknown estimator" in message
    assert all(name in message for name in ESTIMATORS)


def test_jobs_must_be_positive(three_logs):
    with pytest.raises(ConfigError, match="jobs"):
        compare_logs([three_logs], estimators=["coba"], baseline=None, jobs=0)


def test_parallel_gives_the_same_outputs(comparison, report, three_logs, tmp_path):
    progress: list[str] = []
    parallel = compare_logs([three_logs], estimators=["coba", "asba"], baseline="rls", jobs=2, progress=progress.append)
    assert sorted(progress) == ["contact-csv", "contact-mcap", "step"]
    write_comparison(parallel, tmp_path / "par", plots=False)
    out, _ = report
    assert (tmp_path / "par" / "summary.json").read_text() == (out / "summary.json").read_text()
    assert (tmp_path / "par" / "metrics.csv").read_text() == (out / "metrics.csv").read_text()


@pytest.fixture
def folder_with_corrupt_log(tmp_path) -> tuple[Path, Path]:
    d = tmp_path / "logs"
    d.mkdir()
    _step(d / "good.csv", duration=0.5)
    bad = d / "garbage.csv"
    bad.write_bytes(np.random.default_rng(3).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    return d, bad


def test_corrupt_log_stops_the_comparison(folder_with_corrupt_log):
    d, bad = folder_with_corrupt_log
    with pytest.raises(StiffcliError, match="garbage.csv"):
        compare_logs([d], estimators=["coba"], baseline="rls")


@pytest.mark.parametrize("jobs", [1, 2])
def test_skip_bad_leaves_out_the_corrupt_log(folder_with_corrupt_log, tmp_path, jobs):
    d, bad = folder_with_corrupt_log
    comp = compare_logs([d], estimators=["coba"], baseline="rls", skip_bad=True, jobs=jobs)
    assert [lc.path for lc in comp.logs] == [d / "good.csv"]
    assert list(comp.skipped) == [str(bad)]
    assert "garbage.csv" in comp.skipped[str(bad)]
    write_comparison(comp, tmp_path / "out", plots=False)
    summary = _strict_json((tmp_path / "out" / "summary.json").read_text())
    assert summary["skipped"] == comp.skipped
    assert [r["log"] for r in _csv_rows(tmp_path / "out" / "metrics.csv")] == ["good", "good"]
    assert str(bad) in (tmp_path / "out" / "report.md").read_text()


def test_skip_bad_with_only_bad_logs_is_an_error(folder_with_corrupt_log):
    _, bad = folder_with_corrupt_log
    with pytest.raises(StiffcliError, match="no log could be compared"):
        compare_logs([bad], estimators=["coba"], baseline=None, skip_bad=True)


def test_csv_that_is_no_log_stops_the_comparison(tmp_path):
    d = tmp_path / "logs"
    d.mkdir()
    _step(d / "good.csv", duration=0.5)
    (d / "table.csv").write_text("a,b\n1,2\n3,4\n")
    with pytest.raises(StiffcliError, match="table.csv"):
        compare_logs([d], estimators=["coba"], baseline=None)


def test_labels_unique_across_folders(tmp_path):
    for day in ("day1", "day2"):
        (tmp_path / day).mkdir()
        _step(tmp_path / day / "run.csv", duration=0.4, seed=len(day))
    comp = compare_logs([tmp_path / "day1", tmp_path / "day2"], estimators=["coba"], baseline=None)
    labels = [lc.label for lc in comp.logs]
    assert len(set(labels)) == 2, labels


def test_log_named_like_a_summary_picture(tmp_path):
    log = _step(tmp_path / "estimated_vs_true.csv", duration=0.4)
    comp = compare_logs([log], estimators=["coba"], baseline=None)
    write_comparison(comp, tmp_path / "out")
    refs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", (tmp_path / "out" / "report.md").read_text())
    assert len(refs) == len(set(refs)) == 3, refs  # estimated_vs_true, tracking and the log's own picture


# --- write_comparison ----------------------------------------------------------------------------


def test_report_files(report, comparison):
    out, written = report
    assert written == sorted(p.name for p in out.iterdir())
    labels = [lc.label for lc in comparison.logs]
    expected = {"metrics.csv", "aggregate.csv", "summary.json", "report.html", "report.md", "estimated_vs_true.png"}
    expected |= {f"{label}.png" for label in labels}
    expected |= {"tracking.csv", "tracking.png"}  # the simulated logs have the input force
    # one contact episode per log: no consistency picture
    assert set(written) == expected
    for name in written:
        if name.endswith(".png"):
            assert (out / name).read_bytes().startswith(PNG_MAGIC), name
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no staging folder left


def test_tracking_csv_has_one_row_per_log_with_the_input_force(report, comparison):
    out, _ = report
    rows = _csv_rows(out / "tracking.csv")
    assert [r["log"] for r in rows] == [lc.label for lc in comparison.logs]
    for r, lc in zip(rows, comparison.logs, strict=True):
        assert r["adapted_by"] == "no" and r["n_retunes"] == "0"
        assert float(r["rms_error_N"]) <= float(r["max_error_N"])
        assert lc.tracking is not None and lc.tracking["rms_error_N"] == pytest.approx(float(r["rms_error_N"]))
    summary = json.loads((out / "summary.json").read_text())
    assert all(entry["tracking"]["rms_error_N"] >= 0 for entry in summary["logs"])


def test_metrics_csv_rows_and_columns(report, comparison):
    out, _ = report
    rows = _csv_rows(out / "metrics.csv")
    for column in (
        "log",
        "estimator",
        "role",
        "available",
        "time_to_band_from_contact_s",
        "rmse",
        "consistency_ratio",
        "free_space_false_pct",
        "episode_medians",
    ):
        assert column in rows[0], column
    pairs = [(r["log"], r["estimator"]) for r in rows]
    assert sorted(pairs) == sorted((lc.label, e) for lc in comparison.logs for e in ("coba", "asba", "rls"))
    assert len(set(pairs)) == len(pairs) == 9
    for r in rows:
        assert r["role"] == ("baseline" if r["estimator"] == "rls" else "estimator")
        assert r["available"] == "True"


def test_metrics_csv_equals_summary_json(report):
    out, _ = report
    summary = _strict_json((out / "summary.json").read_text())
    assert summary["estimators"] == ["coba", "asba", "rls"] and summary["baseline"] == "rls"
    metrics = {(entry["log"], name): m for entry in summary["logs"] for name, m in entry["metrics"].items()}
    rows = _csv_rows(out / "metrics.csv")
    assert {(r["log"], r["estimator"]) for r in rows} == set(metrics)
    checked = 0
    for r in rows:
        m = metrics[(r["log"], r["estimator"])]
        for key in SCALAR_METRICS:
            assert _csv_number(r[key]) == m[key], (r["log"], r["estimator"], key)
            checked += m[key] is not None
        for key in LIST_METRICS:
            values = [None if v == "" else float(v) for v in r[key].split(";")]
            assert len(values) == len(m[key])
            for got, want in zip(values, m[key], strict=True):
                # lists are written with 6 significant digits
                assert (got is None and want is None) or got == pytest.approx(want, rel=5e-6, abs=0.0)
    assert checked > 40  # most numbers are defined on these logs


def test_html_is_self_contained(report):
    out, written = report
    html = (out / "report.html").read_text()
    pngs = [w for w in written if w.endswith(".png")]
    for name in pngs:
        data = base64.b64encode((out / name).read_bytes()).decode()
        assert f'src="data:image/png;base64,{data}"' in html, name
    sources = re.findall(r"""\bsrc\s*=\s*["']([^"']*)""", html, flags=re.IGNORECASE)
    assert len(sources) == len(pngs)
    assert all(s.startswith("data:image/png;base64,") for s in sources)
    # the links: within the page, to the full table written beside it and to the metric definitions
    # in the docs (the page shows without them)
    links = re.findall(r"""\bhref\s*=\s*["']([^"']*)""", html, flags=re.IGNORECASE)
    outside = {h for h in links if not h.startswith("#")}
    assert outside == {"metrics.csv", "docs/baselines.md"} | {h for h in outside if h.startswith("docs/baselines.md#")}
    assert len(re.findall(r"<img\b", html)) == len(pngs)
    assert "<link" not in html and "<script" not in html and "url(" not in html
    for lc_label in ("contact-csv", "contact-mcap", "step"):
        assert lc_label in html


def test_markdown_refers_to_the_pictures_beside_it(report):
    out, written = report
    md = (out / "report.md").read_text()
    refs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert sorted(refs) == sorted(w for w in written if w.endswith(".png"))
    for ref in refs:
        assert (out / ref).is_file(), ref


def test_no_truth_no_scatter_picture(tmp_path):
    full = _step(tmp_path / "full.csv", duration=0.5)
    bare = _drop_columns(full, tmp_path / "bare.csv", "stiffness")
    comp = compare_logs([bare], estimators=["coba"], baseline="rls")
    assert comp.logs[0].truth is None and comp.logs[0].metrics["coba"]["rmse"] is None
    written = write_comparison(comp, tmp_path / "out")
    assert "estimated_vs_true.png" not in written and "bare.png" in written


def test_refuses_a_non_empty_folder_without_force(comparison, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    before = tree(tmp_path)
    with pytest.raises(OutputError, match="not empty"):
        write_comparison(comparison, out, plots=False)
    assert tree(tmp_path) == before
    written = write_comparison(comparison, out, plots=False, force=True)
    assert (out / "keep.txt").read_text() == "mine"
    assert "summary.json" in written and not any(w.endswith(".png") for w in written)
    assert "<img" not in (out / "report.html").read_text()


@pytest.mark.parametrize("existing", [False, True])
def test_a_failing_plot_leaves_no_partial_output(comparison, tmp_path, monkeypatch, existing):
    def broken(*args, **kwargs):
        raise RuntimeError("plot failed")

    monkeypatch.setattr(compare_module, "plot_log", broken)
    out = tmp_path / "new" / "out"
    if existing:
        out.mkdir(parents=True)
        (out / "summary.json").write_text("{}\n")
    before = tree(tmp_path)
    with pytest.raises(RuntimeError, match="plot failed"):
        write_comparison(comparison, out, force=True)
    if existing:
        assert tree(tmp_path) == before
    else:
        assert not (tmp_path / "new").exists()
        assert list(tmp_path.iterdir()) == []


# --- thesis sec. 7.3.4: consistency over two contacts with the same object ------------------------


TWO_CONTACTS = dict(
    ks=500.0,
    ksn=800.0,
    duration=2.5,
    steps=((0.1, -5.0), (1.0, 1.0), (1.5, -5.0)),  # press, lift off, press again
    noise_std=0.04,
    bias=0.05,
    bias_after_contact=0.12,
    seed=4,
)


def test_consistency_over_two_contacts(tmp_path):
    """Thesis sec. 7.3.4 / Fig. 7.10: position-based RLS gave different stiffnesses for two contacts
    with the same object (its X_0 moves with the bias), COBA did not.

    In this simulator, with the default RLS threshold (0.5 N) and the faithful COBA defaults, it is the
    other way round: the bias moves RLS's detected onset by only (0.12 - 0.05) N / 500 N/m = 0.14 mm,
    so its two episode medians agree within a few per cent (measured 559 and 537 N/m, ratio 1.04),
    while COBA remembers the travel in free space before each contact (theory.md, history bias) and
    gives 350 and 244 N/m (ratio 1.43). The test asserts what holds.
    """
    log = _simulate(tmp_path / "two_contacts.csv", "contact", **TWO_CONTACTS)
    truth = pd.read_csv(log)["stiffness"].to_numpy()
    touching = np.flatnonzero(np.diff((truth > 0).astype(int)) == 1)
    assert len(touching) == 2  # the simulated object is really touched twice
    comp = compare_logs([log], estimators=["coba"], baseline="rls")
    (lc,) = comp.logs
    assert len(lc.episodes) == 2
    coba, rls = lc.metrics["coba"], lc.metrics["rls"]
    for m in (coba, rls):
        assert m["episodes"] == 2
        medians = m["episode_medians"]
        assert m["consistency_ratio"] == pytest.approx(max(medians) / min(medians), rel=1e-12)
    assert abs(rls["consistency_ratio"] - 1) < 0.1
    assert abs(coba["consistency_ratio"] - 1) > 2 * abs(rls["consistency_ratio"] - 1)
    written = write_comparison(comp, tmp_path / "out")
    assert "consistency.png" in written
    rows = {r["estimator"]: r for r in _csv_rows(tmp_path / "out" / "metrics.csv")}
    assert float(rows["rls"]["consistency_ratio"]) == rls["consistency_ratio"]
    assert float(rows["coba"]["consistency_ratio"]) == coba["consistency_ratio"]


def test_consistency_ratio_is_not_defined_for_one_episode(comparison):
    for lc in comparison.logs:
        for m in lc.metrics.values():
            assert len(m["episode_medians"]) == 1  # None for asba's no estimate
            assert m["episode_medians"][0] is None or m["episode_medians"][0] > 0
            assert m["consistency_ratio"] is None


def test_a_forced_rerun_removes_the_previous_per_log_pictures(tmp_path, xdg_cache):
    first, second = _step(tmp_path / "first.csv"), _step(tmp_path / "second.csv", ks=1500.0)
    out = tmp_path / "out"
    write_comparison(compare_logs([first], estimators=["coba"], baseline=None), out)
    assert (out / "first.png").is_file()
    (out / "notes.txt").write_text("the user's")
    write_comparison(compare_logs([second], estimators=["coba"], baseline=None), out, force=True)
    assert (out / "second.png").is_file() and not (out / "first.png").exists()
    assert (out / "notes.txt").read_text() == "the user's"
