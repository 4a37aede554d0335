"""``stiffcli report``: compare's report built again from saved results stores, several runs merged."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from tests.cli_helpers import invoke, ok, one_line_error

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"
A, B, C, D = (
    SAMPLES / f"{n}.csv"
    for n in ("matched_ks1000", "under_ks2000_ksn1000", "over_ks500_ksn2000", "sponge_contact_ks500")
)
FAST = ("-e", "coba-window", "--baseline", "rls", "-q")


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """compare on A,B (run-ab) and on C,D (run-cd), and once on A,B,C,D (all), without pictures."""
    root = tmp_path_factory.mktemp("runs")
    ok(invoke("compare", A, B, *FAST, "--no-plots", "-o", root / "run-ab"))
    ok(invoke("compare", C, D, *FAST, "--no-plots", "-o", root / "run-cd"))
    ok(invoke("compare", A, B, C, D, *FAST, "--no-plots", "-o", root / "all"))
    return root


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _by(rows: list[dict[str, str]], *keys: str) -> dict[tuple[str, ...], dict[str, str]]:
    return {tuple(r[k] for k in keys): r for r in rows}


def test_two_compare_outputs_give_the_aggregates_of_one_compare(runs: Path, tmp_path: Path) -> None:
    merged = tmp_path / "merged"
    result = ok(invoke("report", runs / "run-ab", runs / "run-cd", "-o", merged, "--no-plots"))
    assert f"wrote {merged}/" in result.stdout
    # aggregate.csv: the same rows, values and order (floats written exactly) as the single compare's
    assert (merged / "aggregate.csv").read_text() == (runs / "all" / "aggregate.csv").read_text()
    whole = _csv(runs / "all" / "metrics.csv")
    rebuilt = _csv(merged / "metrics.csv")
    assert len(rebuilt) == len(whole) == 4 * 2
    assert _by(rebuilt, "log", "estimator") == _by(whole, "log", "estimator")
    summary = json.loads((merged / "summary.json").read_text())
    assert [e["log"] for e in summary["logs"]] == ["matched_ks1000", "under_ks2000_ksn1000", "over_ks500_ksn2000",
                                                   "sponge_contact_ks500"]  # fmt: skip
    assert summary["aggregate"] == json.loads((runs / "all" / "summary.json").read_text())["aggregate"]
    assert "rank" in (merged / "report.md").read_text()


def test_a_store_folder_and_a_compare_output_merge_alike(runs: Path, tmp_path: Path) -> None:
    ok(invoke("report", runs / "run-ab" / "results", runs / "run-cd", "-o", tmp_path / "m", "--no-plots"))
    assert (tmp_path / "m" / "aggregate.csv").read_text() == (runs / "all" / "aggregate.csv").read_text()


def test_the_report_of_one_output_is_its_own(runs: Path, tmp_path: Path) -> None:
    ok(invoke("report", runs / "all", "-o", tmp_path / "again", "--no-plots"))
    for name in ("aggregate.csv", "metrics.csv"):
        assert (tmp_path / "again" / name).read_text() == (runs / "all" / name).read_text()


def test_a_stale_part_of_an_earlier_run_is_not_reported(runs: Path, tmp_path: Path) -> None:
    """A forced rerun with other estimators leaves the old parts in results/: the report of the
    folder is that of its last run, as its summary.json lists it."""
    out = tmp_path / "out"
    shutil.copytree(runs / "run-ab", out)
    ok(invoke("compare", A, "-e", "rls", "-q", "--no-plots", "--force", "-o", out))
    assert len(list((out / "results").glob("part-*.parquet"))) == 3
    ok(invoke("report", out, "-o", tmp_path / "r", "--no-plots"))
    rows = _csv(tmp_path / "r" / "metrics.csv")
    assert [(r["log"], r["estimator"]) for r in rows] == [("matched_ks1000", "rls")]


def test_one_log_under_two_settings_gives_two_labelled_estimators(tmp_path: Path) -> None:
    config = tmp_path / "wide.toml"
    config.write_text("[coba-window]\nwindow = 0.3\n")
    ok(invoke("compare", A, B, "-e", "coba-window", "-q", "--no-plots", "-o", tmp_path / "narrow"))
    ok(invoke("compare", A, "-e", "coba-window", "-c", config, "-q", "--no-plots", "-o", tmp_path / "w"))
    ok(invoke("report", tmp_path / "narrow", "--label", f"wide={tmp_path / 'w'}", "-o", tmp_path / "r", "--no-plots"))
    aggregate = _by(_csv(tmp_path / "r" / "aggregate.csv"), "estimator")
    assert set(aggregate) == {("coba-window [narrow]",), ("coba-window [wide]",)}
    assert aggregate[("coba-window [narrow]",)]["n_logs"] == "2"
    assert aggregate[("coba-window [wide]",)]["n_logs"] == "1"
    rows = [r for r in _csv(tmp_path / "r" / "metrics.csv") if r["available"] == "True"]
    ran = {(r["log"], r["estimator"]): r["median_relative_error_pct"] for r in rows}
    assert set(ran) == {
        ("matched_ks1000-narrow", "coba-window [narrow]"),
        ("under_ks2000_ksn1000", "coba-window [narrow]"),
        ("matched_ks1000-wide", "coba-window [wide]"),
    }
    # the two settings' errors on the one log are their own runs' errors
    narrow = _by(_csv(tmp_path / "narrow" / "metrics.csv"), "log")[("matched_ks1000",)]
    wide = _by(_csv(tmp_path / "w" / "metrics.csv"), "log")[("matched_ks1000",)]
    assert ran[("matched_ks1000-narrow", "coba-window [narrow]")] == narrow["median_relative_error_pct"]
    assert ran[("matched_ks1000-wide", "coba-window [wide]")] == wide["median_relative_error_pct"]
    assert narrow["median_relative_error_pct"] != wide["median_relative_error_pct"]
    assert "[coba-window]" in (tmp_path / "r" / "report.md").read_text()  # the config section names the table


def test_the_same_log_and_settings_in_two_runs_count_once(runs: Path, tmp_path: Path) -> None:
    ok(invoke("report", runs / "run-ab", runs / "all", "-o", tmp_path / "r", "--no-plots"))
    assert (tmp_path / "r" / "aggregate.csv").read_text() == (runs / "all" / "aggregate.csv").read_text()


def test_pictures_come_from_the_stores_and_across_logs_are_redrawn(tmp_path: Path) -> None:
    ok(invoke("compare", A, "-e", "coba-window", "-q", "-o", tmp_path / "one"))
    ok(invoke("compare", B, "-e", "coba-window", "-q", "-o", tmp_path / "two"))
    ok(invoke("compare", A, B, "-e", "coba-window", "-q", "-o", tmp_path / "both"))
    merged = tmp_path / "merged"
    ok(invoke("report", tmp_path / "one", tmp_path / "two", "-o", merged))
    for name in ("matched_ks1000.png", "under_ks2000_ksn1000.png", "estimated_vs_true.png", "tracking.png"):
        assert (merged / name).read_bytes() == (tmp_path / "both" / name).read_bytes(), name
    html = (merged / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(list(merged.glob("*.png")))


def test_an_estimate_store_gives_a_report_without_per_log_pictures(tmp_path: Path) -> None:
    ok(
        invoke(
            "estimate", A, B, "-e", "coba-window", "-q", "--no-plots", "--store", tmp_path / "st", "-o", tmp_path / "e"
        )
    )
    ok(invoke("report", tmp_path / "st", "-o", tmp_path / "r"))
    rows = _csv(tmp_path / "r" / "metrics.csv")
    assert sorted(r["log"] for r in rows) == ["matched_ks1000", "under_ks2000_ksn1000"]
    assert not (tmp_path / "r" / "matched_ks1000.png").exists()
    assert (tmp_path / "r" / "report.html").is_file()


# --- refused inputs: one Error: line each, nothing written


def test_a_folder_without_a_store_is_refused(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    one_line_error(invoke("report", tmp_path / "empty", "-o", tmp_path / "r"), "is neither", "results store")
    assert not (tmp_path / "r").exists()


def test_a_plain_estimate_output_is_refused_with_what_to_do(tmp_path: Path) -> None:
    ok(invoke("estimate", A, "-e", "coba-window", "-q", "--no-plots", "-o", tmp_path / "e"))
    one_line_error(invoke("report", tmp_path / "e", "-o", tmp_path / "r"), "estimate", "--store")
    assert not (tmp_path / "r").exists()


def test_a_missing_input_is_refused(tmp_path: Path) -> None:
    one_line_error(invoke("report", tmp_path / "nope", "-o", tmp_path / "r"), "nope")


def test_an_unreadable_part_is_refused(runs: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    shutil.copytree(runs / "run-ab", out)
    part = sorted((out / "results").glob("part-*.parquet"))[0]
    part.write_bytes(b"not parquet")
    one_line_error(invoke("report", out, "-o", tmp_path / "r"), "cannot read", part.name)
    assert not (tmp_path / "r").exists()


def test_a_store_that_lacks_a_log_of_its_summary_is_refused(runs: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    shutil.copytree(runs / "run-ab", out)
    sorted((out / "results").glob("part-*.parquet"))[0].unlink()
    one_line_error(invoke("report", out, "-o", tmp_path / "r"), "has no results for", "--resume")


def test_a_report_folder_that_is_an_input_is_refused(runs: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    shutil.copytree(runs / "run-ab", out)
    before = sorted(p.name for p in out.iterdir())
    for target in (out, out / "results", tmp_path):
        one_line_error(invoke("report", out, "-o", target, "--force"), "is an input")
    assert sorted(p.name for p in out.iterdir()) == before


def test_a_non_empty_report_folder_needs_force(runs: Path, tmp_path: Path) -> None:
    target = tmp_path / "r"
    target.mkdir()
    (target / "mine.txt").write_text("keep")
    one_line_error(invoke("report", runs / "run-ab", "-o", target), "not empty", "--force")
    assert sorted(p.name for p in target.iterdir()) == ["mine.txt"]
    ok(invoke("report", runs / "run-ab", "-o", target, "--force", "--no-plots"))
    assert (target / "mine.txt").read_text() == "keep" and (target / "aggregate.csv").is_file()


def test_two_inputs_of_one_name_need_labels(runs: Path, tmp_path: Path) -> None:
    other = tmp_path / "x" / "run-ab"
    shutil.copytree(runs / "run-cd", other)
    one_line_error(invoke("report", runs / "run-ab", other, "-o", tmp_path / "r"), "run-ab", "--label")
    ok(invoke("report", runs / "run-ab", "--label", f"cd={other}", "-o", tmp_path / "r", "--no-plots"))


def test_a_bad_label_is_a_usage_error(runs: Path, tmp_path: Path) -> None:
    result = invoke("report", runs / "run-ab", "--label", "nolabel", "-o", tmp_path / "r")
    assert result.exit_code == 2 and "NAME=OUT_DIR" in result.stderr
    result = invoke("report", "-o", tmp_path / "r")
    assert result.exit_code == 2
