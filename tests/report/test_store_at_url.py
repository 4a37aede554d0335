"""The results store at a URL: ``compare`` reads logs from the local S3 server (moto's, on the
loopback address) by URL, writes each part as one object (never a part under its final name),
``--resume`` after a run stopped by a log estimates only the logs not yet in the store, and the
store reads with pyarrow and pandas from the URL.

The logs are presses of a spring surface (tests/press_logs.py, seeded) estimated with rls.
"""

from __future__ import annotations

import hashlib
import json
import socket
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from stiffcli.app import compare as compare_app
from stiffcli.errors import LogFormatError
from tests.cli_helpers import error_after_progress, invoke, ok, one_line_error
from tests.press_logs import press_log
from tests.s3_server import s3_bucket, s3_server  # noqa: F401  (fixtures)

pytest.importorskip("s3fs")

N_LOGS = 4


@pytest.fixture
def runs(tmp_path: Path, s3) -> Path:  # type: ignore[no-untyped-def]
    """Four seeded press logs in a local folder ``runs/`` and under ``runs/`` in the bucket."""
    local = tmp_path / "runs"
    local.mkdir()
    for i in range(N_LOGS):
        press_log(local / f"press{i}.csv", seed=i, k=400.0 + 100 * i, duration=4.0)
        s3.put(local / f"press{i}.csv", f"runs/press{i}.csv")
    return local


def _count_estimates(monkeypatch: pytest.MonkeyPatch, *, fail_after: int | None = None) -> list[str]:
    """Record every log compare estimates; with ``fail_after``, the log after that many cannot be read."""
    seen: list[str] = []
    real = compare_app.estimate_log

    def counting(path: Path, **kwargs):  # type: ignore[no-untyped-def]
        if fail_after is not None and len(seen) >= fail_after:
            raise LogFormatError(f"{path}: cannot be read (a stand-in for a damaged log)")
        seen.append(str(path))
        return real(path, **kwargs)

    monkeypatch.setattr(compare_app, "estimate_log", counting)
    return seen


def _count_downloads(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    """How often each log (by name) is copied from the bucket."""
    from stiffcli.io import remote

    copies: dict[str, int] = {}
    real = remote._download

    def counting(fs, inner, local):  # type: ignore[no-untyped-def]
        name = inner.rsplit("/", 1)[-1]
        copies[name] = copies.get(name, 0) + 1
        return real(fs, inner, local)

    monkeypatch.setattr(remote, "_download", counting)
    return copies


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_compare_from_urls_into_a_store_at_a_url_resumes_after_a_stop(runs, s3, tmp_path, monkeypatch) -> None:
    logs, out = s3.url("runs/*.csv"), s3.url("cmp")
    ok(invoke("compare", logs, "-e", "rls", "-o", s3.url("whole")))  # the same run, not stopped
    with monkeypatch.context() as mp:
        seen = _count_estimates(mp, fail_after=2)
        stopped = invoke("compare", logs, "-e", "rls", "-o", out)
    error_after_progress(stopped, "press2.csv", "2 log(s) done are kept", s3.url("cmp/results"), "--resume")
    parts = [k for k in s3.keys("cmp/results") if k.endswith(".parquet")]
    assert len(parts) == 2 and all(k.startswith("part-") for k in parts)  # no temporary object
    assert "summary.json" not in s3.keys("cmp")  # no report of a part of the logs
    # the store of the stopped run reads from the URL with pyarrow (through s3fs) and pandas
    table = pq.read_table(f"{s3.name}/cmp/results", filesystem=s3.fs)
    assert sorted(table.column("path").to_pylist()) == [s3.url(f"runs/press{i}.csv") for i in range(2)]
    options = {"client_kwargs": {"endpoint_url": s3.endpoint}}
    rows = pd.read_parquet(s3.url("cmp/results"), storage_options=options)
    assert set(rows["content_hash"]) == {_sha256(runs / f"press{i}.csv") for i in range(2)}  # the logs' bytes
    # without --resume the folder is refused, and the message says how to go on
    one_line_error(invoke("compare", logs, "-e", "rls", "-o", out), "--resume")
    with monkeypatch.context() as mp:
        seen, copies = _count_estimates(mp), _count_downloads(mp)
        ok(invoke("compare", logs, "-e", "rls", "--resume", "-o", out))
    assert seen == [s3.url("runs/press2.csv"), s3.url("runs/press3.csv")]  # only those not in the store
    # a log is copied once for its hashes, once more to be estimated
    assert copies == {f"press{i}.csv": 1 + (i >= 2) for i in range(N_LOGS)}
    assert len([k for k in s3.keys("cmp/results") if k.endswith(".parquet")]) == N_LOGS
    # the report is the whole one, the same as the run without the stop
    for name in ("metrics.csv", "aggregate.csv", "report.md", *(f"press{i}.png" for i in range(N_LOGS))):
        assert s3.read(f"cmp/{name}") == s3.read(f"whole/{name}"), name
    assert json.loads(s3.read("cmp/summary.json")) == json.loads(s3.read("whole/summary.json"))
    # once more: every log is in the store, none is estimated
    with monkeypatch.context() as mp:
        seen = _count_estimates(mp)
        ok(invoke("compare", logs, "-e", "rls", "--resume", "-o", out))
    assert seen == []


def test_a_store_at_a_url_with_a_local_report(runs, s3, tmp_path) -> None:
    store = s3.url("fleet")
    ok(invoke("compare", runs, "-e", "rls", "--store", store, "-o", tmp_path / "out"))
    ok(invoke("compare", runs, "-e", "rls", "-o", tmp_path / "local"))
    assert not (tmp_path / "out" / "results").exists()
    for name in ("metrics.csv", *(f"press{i}.png" for i in range(N_LOGS))):  # pictures from the store
        assert (tmp_path / "out" / name).read_bytes() == (tmp_path / "local" / name).read_bytes(), name
    remote = pq.read_table(f"{s3.name}/fleet", filesystem=s3.fs).to_pandas()
    local = pd.read_parquet(tmp_path / "local" / "results")
    cols = ["path", "estimator", "content_hash", "config_hash", "rmse", "final"]
    pd.testing.assert_frame_equal(
        remote[cols].sort_values("path").reset_index(drop=True), local[cols].sort_values("path").reset_index(drop=True)
    )
    pictures = [k for k in s3.keys("fleet") if k.startswith("_pictures/")]
    assert len(pictures) == N_LOGS and all(k.endswith(".png") and "/." not in k for k in pictures)


def test_each_part_is_uploaded_whole_under_its_name(runs, s3, tmp_path, monkeypatch) -> None:
    from stiffcli.io import remote

    uploads: list[tuple[str, int]] = []
    real = remote._upload_file

    def spy(fs, local, target):  # type: ignore[no-untyped-def]
        if target.endswith(".parquet"):
            uploads.append((target.rsplit("/", 1)[-1], pq.read_metadata(local).num_rows))  # a whole file
        return real(fs, local, target)

    monkeypatch.setattr(remote, "_upload_file", spy)
    logs = s3.url("runs/*.csv")
    ok(invoke("compare", logs, "-e", "rls", "--no-plots", "--store", s3.url("st"), "-o", tmp_path / "o"))
    names = [name for name, _ in uploads]
    assert len(names) == N_LOGS == len(set(names)) and all(n.startswith("part-") for n in names)
    assert all(rows == 1 for _, rows in uploads)  # one row per log (rls, one axis)
    assert sorted(names) == sorted(k for k in s3.keys("st"))


def test_estimate_appends_to_a_store_at_a_url(runs, s3, tmp_path) -> None:
    paths = sorted(runs.glob("*.csv"))
    ok(invoke("estimate", *paths, "-e", "rls", "--no-plots", "--store", s3.url("est"), "-o", tmp_path / "est"))
    table = pq.read_table(f"{s3.name}/est", filesystem=s3.fs)
    assert sorted(table.column("content_hash").to_pylist()) == sorted(_sha256(p) for p in paths)


def test_a_store_at_a_url_that_cannot_be_written_is_one_line(runs, s3, tmp_path, monkeypatch) -> None:
    log = runs / "press0.csv"
    one_line_error(
        invoke("compare", log, "-e", "rls", "--no-plots", "--store", "s3://no-such-bucket/st", "-o", tmp_path / "a"),
        "no-such-bucket",
        "does not exist",
    )
    assert not (tmp_path / "a").exists()
    one_line_error(
        invoke("compare", log, "-e", "rls", "--resume", "--store", s3.url("none-yet"), "-o", tmp_path / "b"),
        "no results store at",
        s3.url("none-yet"),
    )
    with socket.socket() as sock:  # a free port: nothing listens there
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    monkeypatch.setenv("AWS_ENDPOINT_URL", f"http://127.0.0.1:{port}")
    one_line_error(
        invoke("compare", log, "-e", "rls", "--no-plots", "--store", s3.url("st"), "-o", tmp_path / "c"),
        "cannot reach",
        s3.url("st"),
    )


def test_resume_reestimates_a_log_whose_sidecar_at_the_url_changed(runs, s3, tmp_path, monkeypatch) -> None:
    s3.fs.pipe_file(f"{s3.name}/runs/press0.toml", b"# first\n")
    out = tmp_path / "out"
    ok(invoke("compare", s3.url("runs/*.csv"), "-e", "rls", "--no-plots", "-o", out))
    s3.fs.pipe_file(f"{s3.name}/runs/press0.toml", b"# second\n")  # the sidecar is part of the configuration
    seen = _count_estimates(monkeypatch)
    ok(invoke("compare", s3.url("runs/*.csv"), "-e", "rls", "--no-plots", "--resume", "-o", out))
    assert seen == [s3.url("runs/press0.csv")]
