"""Aggregates per estimator across logs (stiffcli.analysis.aggregate), on hand-made metric rows
whose statistics are known, and on rows read back from saved metrics.csv files."""

from __future__ import annotations

import copy
import csv
import io
import math

import numpy as np
import pandas as pd
import pytest

from stiffcli.analysis.aggregate import AGGREGATE_COLUMNS, aggregate_rows


def row(
    log: str,
    estimator: str,
    error: float | None,
    *,
    time: float | None = 0.1,
    free: float | None = 0.0,
    role: str = "estimator",
    available: bool = True,
) -> dict:
    return {
        "log": log,
        "path": f"{log}.csv",
        "estimator": estimator,
        "role": role,
        "available": available,
        "reason": "" if available else "needs position",
        "median_relative_error_pct": None if error is None else 100.0 * error,
        "time_to_band_from_contact_s": time,
        "free_space_false_pct": None if free is None else 100.0 * free,
    }


def by_name(rows):
    return {r["estimator"]: r for r in aggregate_rows(rows)}


def test_evo_statistics_of_the_per_log_error():
    rng = np.random.default_rng(7)
    errors = rng.uniform(0.0, 0.2, 6)
    agg = by_name([row(f"log{i}", "coba", float(e)) for i, e in enumerate(errors)])["coba"]
    assert agg["rel_error_rmse_pct"] == pytest.approx(100 * math.sqrt(np.mean(errors**2)))
    assert agg["rel_error_mean_pct"] == pytest.approx(100 * errors.mean())
    assert agg["rel_error_median_pct"] == pytest.approx(100 * np.median(errors))
    assert agg["rel_error_std_pct"] == pytest.approx(100 * errors.std())  # population, as evo
    assert agg["rel_error_min_pct"] == pytest.approx(100 * errors.min())
    assert agg["rel_error_max_pct"] == pytest.approx(100 * errors.max())
    assert agg["within_5pct_logs_pct"] == pytest.approx(100 * np.mean(errors <= 0.05))
    assert agg["n_logs"] == agg["n_judged"] == 6 and agg["n_missed"] == 0
    assert list(agg) == list(AGGREGATE_COLUMNS)


def test_share_time_and_free_space():
    rows = [
        row("a", "coba", 0.01, time=0.2, free=0.5),
        row("b", "coba", 0.04, time=None, free=1.0),  # within 5 %, but never stays in the band
        row("c", "coba", 0.30, time=0.4, free=None),  # no free space on this log
        row("d", "coba", 0.02, time=0.3, free=0.0),
    ]
    agg = by_name(rows)["coba"]
    assert agg["within_5pct_logs_pct"] == 75.0
    assert agg["time_to_band_median_s"] == pytest.approx(0.35)  # median of 0.2, 0.3, 0.4, inf
    assert agg["free_space_false_pct"] == pytest.approx(50.0)  # mean over the logs that have it
    many_never = [row(x, "coba", 0.01, time=None) for x in "abc"] + [row("d", "coba", 0.01, time=0.1)]
    assert by_name(many_never)["coba"]["time_to_band_median_s"] is None


def test_a_miss_on_a_judged_log_counts_against_the_estimator():
    """ASBA without an estimate on a log where the truth is known: its error statistics are over
    the logs where it has one, but it misses there, and that ranks it below one that never misses."""
    rows = []
    for log in "abcd":
        rows.append(row(log, "asba", 0.0 if log in "ab" else None, time=None if log in "cd" else 0.1))
        rows.append(row(log, "coba-window", 0.01))
    agg = by_name(rows)
    assert agg["asba"]["rel_error_median_pct"] == 0.0 and agg["asba"]["n_missed"] == 2
    assert agg["asba"]["within_5pct_logs_pct"] == 50.0
    assert agg["coba-window"]["rank"] == 1 and agg["asba"]["rank"] == 2
    assert "rel_error_median_pct" in agg["asba"]["best"] and "within_5pct_logs_pct" in agg["coba-window"]["best"]


def test_logs_without_the_truth_are_not_judged():
    rows = [row("a", "coba", 0.02), row("b", "coba", None, time=None)]  # b has no truth: no estimator's error
    agg = by_name(rows)["coba"]
    assert agg["n_logs"] == 2 and agg["n_judged"] == 1 and agg["n_missed"] == 0
    assert agg["within_5pct_logs_pct"] == 100.0
    bare = by_name([row("b", "coba", None, time=None)])["coba"]
    assert bare["within_5pct_logs_pct"] is None and bare["rel_error_median_pct"] is None and bare["rank"] == 1


def test_rank_by_median_error_then_share_and_the_baseline_is_the_reference():
    rows = []
    for i, log in enumerate("abcde"):
        rows.append(row(log, "coba", [0.01, 0.02, 0.03, 0.5, 0.6][i]))  # median 0.03, share 0.6
        rows.append(row(log, "asba", [0.0, 0.03, 0.03, 0.04, 0.9][i]))  # median 0.03, share 0.8
        rows.append(row(log, "anne", 0.2))
        rows.append(row(log, "rls", 0.001, role="baseline"))
    out = aggregate_rows(rows)
    assert [r["estimator"] for r in out] == ["asba", "coba", "anne", "rls"]  # by rank, the reference last
    agg = {r["estimator"]: r for r in out}
    assert (agg["asba"]["rank"], agg["coba"]["rank"], agg["anne"]["rank"]) == (1, 2, 3)
    assert agg["rls"]["role"] == "reference" and agg["rls"]["rank"] is None
    # the reference is better everywhere but is not "best": best is among the ranked estimators
    assert agg["rls"]["best"] == []
    assert "rel_error_min_pct" in agg["asba"]["best"] and "rel_error_max_pct" in agg["anne"]["best"]
    assert "rel_error_std_pct" in agg["anne"]["best"]  # every log 0.2: no spread
    for column in ("rel_error_median_pct", "time_to_band_median_s", "free_space_false_pct"):
        # ties share the mark
        holders = sorted(name for name, r in agg.items() if column in r["best"])
        assert holders == (["anne", "asba", "coba"] if column != "rel_error_median_pct" else ["asba", "coba"]), column


def test_unavailable_rows_are_not_counted():
    rows = [row("a", "rls", 0.01, role="baseline"), row("b", "rls", None, available=False, role="baseline")]
    agg = by_name(rows)["rls"]
    assert agg["n_logs"] == 1 and agg["n_judged"] == 1


def test_rows_are_not_modified():
    rows = [row("a", "coba", 0.1), row("a", "rls", 0.01, role="baseline")]
    before = copy.deepcopy(rows)
    aggregate_rows(rows)
    assert rows == before


def test_a_fraction_column_of_an_older_output_is_read_as_a_fraction():
    renamed = [
        {
            **{k: v for k, v in row("a", "coba", None).items() if k != "median_relative_error_pct"},
            "median_relative_error": 0.04,
        }
    ]
    assert by_name(renamed)["coba"]["rel_error_median_pct"] == pytest.approx(4.0)


def _through_csv(rows: list[dict]) -> list[dict[str, str]]:
    text = pd.DataFrame(rows).to_csv(index=False, lineterminator="\n")
    return list(csv.DictReader(io.StringIO(text)))


def test_rows_read_back_from_two_saved_outputs_give_the_aggregates_of_one():
    """Two comparisons saved apart and read back from their metrics.csv: the aggregates of their
    rows together equal those of the rows of one comparison over all the logs."""
    rng = np.random.default_rng(11)
    rows = []
    for i in range(8):
        for name in ("coba", "asba"):
            error = None if rng.uniform() < 0.2 else float(rng.uniform(0, 0.1))
            time = None if rng.uniform() < 0.3 else float(rng.uniform(0, 1))
            rows.append(row(f"log{i}", name, error, time=time, free=float(rng.uniform())))
        rows.append(row(f"log{i}", "rls", float(rng.uniform(0, 0.02)), role="baseline", available=i % 3 != 0))
    first, second = rows[: 3 * 3], rows[3 * 3 :]
    merged = _through_csv(first) + _through_csv(second)
    assert aggregate_rows(merged) == aggregate_rows(rows)
