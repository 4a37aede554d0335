"""The results store of ``compare`` (and ``estimate --store``): a folder of Parquet parts, one per
log and configuration, each written whole, read the same by pyarrow, pandas and DuckDB, and what
``--resume`` skips by.

The logs are presses of a spring surface (tests/press_logs.py, seeded) estimated with rls, the
fastest estimator that runs on force and position.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import duckdb
import pandas as pd
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

from stiffcli.app import compare as compare_app
from stiffcli.report import store as store_module
from tests.cli_helpers import invoke, ok, one_line_error
from tests.press_logs import press_log


def _logs(folder: Path, n: int = 4, *, first_seed: int = 0) -> Path:
    folder.mkdir()
    for i in range(n):
        press_log(folder / f"press{i}.csv", seed=first_seed + i, k=400.0 + 100 * i, duration=4.0)
    return folder


def _parts(store: Path) -> list[Path]:
    return sorted(store.glob("*.parquet"))


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture()
def logs(tmp_path: Path) -> Path:
    return _logs(tmp_path / "logs")


def test_compare_writes_one_part_per_log_into_out_results(logs: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    ok(invoke("compare", logs, "-e", "rls", "-e", "rls-joint", "--no-plots", "-o", out))
    parts = _parts(out / "results")
    assert len(parts) == 4
    table = ds.dataset(out / "results", format="parquet").to_table().to_pandas()
    assert len(table) == 4 * 2  # one row per log x estimator x axis
    for log in sorted(logs.glob("*.csv")):
        rows = table[table["path"] == str(log)]
        assert set(rows["estimator"]) == {"rls", "rls-joint"}
        assert set(rows["content_hash"]) == {_sha256(log)}
        assert set(rows["axis"]) == {"z"}
        (config_hash,) = set(rows["config_hash"])
        assert (out / "results" / f"part-{_sha256(log)}-{config_hash}.parquet").is_file()
        assert json.loads(rows["config_json"].iloc[0])["model"]  # the resolved configuration
    # the metrics in the store are those of metrics.csv
    csv = pd.read_csv(out / "metrics.csv")
    merged = csv.merge(table, left_on=["path", "estimator"], right_on=["path", "estimator"])
    assert len(merged) == 8
    assert (merged["rmse_x"].isna() | (merged["rmse_x"] - merged["rmse_y"]).abs().lt(1e-9)).all()
    assert merged["samples_x"].tolist() == merged["samples_y"].tolist()
    assert table["run_id"].nunique() == 1


def test_the_store_reads_the_same_with_pyarrow_pandas_and_duckdb(logs: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    ok(invoke("compare", logs, "-e", "rls", "--no-plots", "-o", out))
    store = out / "results"
    (store / ".part-unfinished.parquet.tmp").write_bytes(b"PAR1 half a file")  # what a crash leaves
    cols = ["path", "estimator", "axis", "episodes", "rmse", "final"]
    by_arrow = ds.dataset(store, format="parquet").to_table().to_pandas()[cols]
    by_pandas = pd.read_parquet(store)[cols]
    by_duckdb = duckdb.sql(f"select * from read_parquet('{store}/*.parquet')").df()[cols]
    key = ["path", "estimator"]
    for frame in (by_pandas, by_duckdb):
        pd.testing.assert_frame_equal(
            by_arrow.sort_values(key).reset_index(drop=True),
            frame.sort_values(key).reset_index(drop=True),
            check_dtype=False,
        )
    assert len(by_arrow) == 4
    # the schema is the same in every part, nulls and all
    schemas = {pq.read_schema(p) for p in _parts(store)}
    assert len(schemas) == 1


def test_an_unavailable_estimator_has_a_row_with_its_reason_and_the_same_schema(logs: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    ok(invoke("compare", logs, "-e", "rls", "-e", "coba", "--no-plots", "-o", out))  # coba needs the command
    table = pd.read_parquet(out / "results")
    coba = table[table["estimator"] == "coba"]
    assert len(coba) == 4 and not coba["available"].any()
    assert coba["reason"].str.contains("command").all()
    assert coba["rmse"].isna().all()
    assert len({pq.read_schema(p) for p in _parts(out / "results")}) == 1


class CrashError(Exception):
    """A bug that stops the run after some logs."""


def _count_estimates(monkeypatch: pytest.MonkeyPatch, *, crash_after: int | None = None) -> list[Path]:
    """Record every log compare estimates; with ``crash_after``, raise on the log after that many."""
    seen: list[Path] = []
    real = compare_app.estimate_log

    def counting(path: Path, **kwargs):  # type: ignore[no-untyped-def]
        if crash_after is not None and len(seen) >= crash_after:
            raise CrashError(path)
        seen.append(path)
        return real(path, **kwargs)

    monkeypatch.setattr(compare_app, "estimate_log", counting)
    return seen


def test_an_interrupted_compare_leaves_a_readable_store_and_resume_does_the_rest(
    logs: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    with monkeypatch.context() as mp:
        _count_estimates(mp, crash_after=2)
        crashed = invoke("compare", logs, "-e", "rls", "-o", out)
    assert isinstance(crashed.exception, CrashError)
    assert len(_parts(out / "results")) == 2  # the two logs done
    assert len(pd.read_parquet(out / "results")) == 2
    assert not (out / "metrics.csv").exists()  # no report of a part of the logs
    # without --resume the folder is refused, and the message says how to go on
    one_line_error(invoke("compare", logs, "-e", "rls", "-o", out), "--resume")
    with monkeypatch.context() as mp:
        seen = _count_estimates(mp)
        ok(invoke("compare", logs, "-e", "rls", "--resume", "-o", out))
    assert [p.name for p in seen] == ["press2.csv", "press3.csv"]
    assert len(_parts(out / "results")) == 4
    # the report is the whole one, the same as a run without the crash
    ok(invoke("compare", logs, "-e", "rls", "-o", tmp_path / "whole"))
    for name in ("metrics.csv", "report.md"):
        assert (out / name).read_text() == (tmp_path / "whole" / name).read_text(), name
    for i in range(4):
        assert (out / f"press{i}.png").read_bytes() == (tmp_path / "whole" / f"press{i}.png").read_bytes()
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads((tmp_path / "whole" / "summary.json").read_text())


def test_resume_skips_nothing_when_the_configuration_changed(
    logs: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    ok(invoke("compare", logs, "-e", "rls", "--no-plots", "-o", out))
    seen = _count_estimates(monkeypatch)
    ok(invoke("compare", logs, "-e", "rls", "--no-plots", "--resume", "-o", out))
    assert seen == []  # every log is in the store with this configuration
    ok(invoke("compare", logs, "-e", "rls", "-e", "rls-joint", "--no-plots", "--resume", "-o", out))
    assert len(seen) == 4  # another estimator set: another configuration hash
    assert len(_parts(out / "results")) == 8
    assert set(pd.read_csv(out / "metrics.csv")["estimator"]) == {"rls", "rls-joint"}


def test_resume_reestimates_a_log_whose_bytes_changed(logs: Path, tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "out"
    ok(invoke("compare", logs, "-e", "rls", "--no-plots", "-o", out))
    press_log(logs / "press1.csv", seed=99, k=900.0, duration=4.0)
    seen = _count_estimates(monkeypatch)
    ok(invoke("compare", logs, "-e", "rls", "--no-plots", "--resume", "-o", out))
    assert [p.name for p in seen] == ["press1.csv"]


def test_resume_without_a_store_is_one_error_line(logs: Path, tmp_path: Path) -> None:
    one_line_error(invoke("compare", logs, "-e", "rls", "--resume", "-o", tmp_path / "new"), "--resume")
    assert not (tmp_path / "new").exists()


def test_a_part_is_written_whole_or_not_at_all(logs: Path, tmp_path: Path, monkeypatch) -> None:
    real = store_module.pq.write_table
    calls = []

    def half_then_crash(table, where, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(where)
        if len(calls) == 3:
            Path(where).write_bytes(b"PAR1 half")
            raise CrashError("disk gone")
        return real(table, where, **kwargs)

    monkeypatch.setattr(store_module.pq, "write_table", half_then_crash)
    crashed = invoke("compare", logs, "-e", "rls", "--no-plots", "-o", tmp_path / "out")
    assert isinstance(crashed.exception, CrashError)
    store = tmp_path / "out" / "results"
    assert len(_parts(store)) == 2
    assert sorted(p.name for p in store.iterdir() if p.name.startswith(".")) == []  # the temp file is gone
    assert len(pd.read_parquet(store)) == 2
    assert duckdb.sql(f"select count(*) from read_parquet('{store}/*.parquet')").fetchall() == [(2,)]


def test_a_shared_store_elsewhere_gathers_several_runs(tmp_path: Path) -> None:
    first, second = _logs(tmp_path / "day1", 2), _logs(tmp_path / "day2", 3, first_seed=10)
    shared = tmp_path / "fleet-store"
    ok(invoke("compare", first, "-e", "rls", "--no-plots", "--store", shared, "-o", tmp_path / "out1"))
    ok(invoke("compare", second, "-e", "rls", "--no-plots", "--store", shared, "-o", tmp_path / "out2"))
    assert not (tmp_path / "out1" / "results").exists()
    table = pd.read_parquet(shared)
    assert len(table) == 5 and table["run_id"].nunique() == 2
    # each run's report covers its own logs
    assert len(pd.read_csv(tmp_path / "out2" / "metrics.csv")) == 3


def test_estimate_over_several_logs_appends_to_a_store(logs: Path, tmp_path: Path) -> None:
    store = tmp_path / "est-store"
    paths = sorted(logs.glob("*.csv"))
    ok(invoke("estimate", *paths, "-e", "rls", "--no-plots", "--store", store, "-o", tmp_path / "est"))
    table = pd.read_parquet(store)
    assert sorted(table["path"]) == sorted(str(p) for p in paths)
    assert set(table["content_hash"]) == {_sha256(p) for p in paths}
    summary = json.loads((tmp_path / "est" / "press0" / "summary.json").read_text())
    row = table[table["path"] == str(paths[0])].iloc[0]
    assert row["final"] == pytest.approx(summary["estimators"]["rls"]["final"])


def test_a_ros2_bag_folder_hashes_its_files_in_order(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("a")
    (bag / "bag_0.db3").write_bytes(b"b")
    first = store_module.content_hash(bag)
    (bag / "bag_0.db3").write_bytes(b"c")
    assert store_module.content_hash(bag) != first
    assert store_module.content_hash(tmp_path / "bag") == store_module.content_hash(bag)


def test_the_pictures_across_logs_drawn_from_the_store_are_those_of_the_whole_logs(tmp_path: Path) -> None:
    """The store keeps of each log only what the cross-log pictures draw (the stretch points, the
    tracking lines' envelopes): drawn from those, the pictures are byte for byte the same."""
    from stiffcli.app.compare import Comparison, compare_logs
    from stiffcli.report.compare_figures import plot_scatter, plot_tracking
    from stiffcli.report.store import RunInfo, log_rows, stored_logs

    samples = Path(__file__).resolve().parents[2] / "sample_logs"
    logs = [samples / "hetero_ks3000_to_300.csv", samples / "under_ks2000_ksn1000.csv"]
    whole = compare_logs(logs, estimators=["coba", "asba"], baseline="rls")
    run = RunInfo(tuple(whole.estimators), whole.baseline)
    stored = [s for lc in whole.logs for s in stored_logs(log_rows([lc], content="c", config="k", run=run))]
    assert plot_scatter(tmp_path / "whole.png", whole)
    light = Comparison([s.scatter for s in stored], whole.estimators, whole.baseline)
    assert plot_scatter(tmp_path / "stored.png", light)
    assert (tmp_path / "whole.png").read_bytes() == (tmp_path / "stored.png").read_bytes()
    tracked = [lc for lc in whole.logs if lc.tracking is not None]
    assert tracked and all(s.tracking is not None for s in stored)
    plot_tracking(tmp_path / "track-whole.png", tracked)
    plot_tracking(tmp_path / "track-stored.png", [s.tracking for s in stored if s.tracking is not None])
    assert (tmp_path / "track-whole.png").read_bytes() == (tmp_path / "track-stored.png").read_bytes()
    # and the stand-ins are small: no log's samples
    assert all(s.scatter.force_t is None or s.scatter.force_t.size < 2000 for s in stored)


def test_a_picture_stopped_before_it_is_in_leaves_no_folder_in_the_store(tmp_path: Path) -> None:
    """A stop (here an exception) while a log's picture is drawn leaves the store as it was: the
    folders made for the picture go again; a picture that is in keeps its folder."""
    store = store_module.ResultsStore(tmp_path / "results")
    with pytest.raises(KeyboardInterrupt):
        with store.new_pictures("c0ffee", "f00d", "run1", ("png",)) as path:
            path.write_bytes(b"half a picture")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []  # not even the store's own folder, which it made
    (tmp_path / "results").mkdir()
    with pytest.raises(KeyboardInterrupt):
        with store.new_pictures("c0ffee", "f00d", "run1", ("png",)) as path:
            raise KeyboardInterrupt
    assert [p.name for p in (tmp_path / "results").iterdir()] == []
    with store.new_pictures("c0ffee", "f00d", "run1", ("png",)) as path:
        path.write_bytes(b"a picture")
    assert store.picture("c0ffee", "f00d", "run1").read_bytes() == b"a picture"
    assert [p.name for p in store.pictures("c0ffee", "f00d").iterdir()] == ["run1.png"]
