"""URLs as paths, and the pieces that move logs and outputs between a URL and local files
(``stiffcli.io.remote``), against a local S3-compatible server."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest

from stiffcli.errors import LogNotFoundError, OutputError
from stiffcli.io.remote import (
    RemotePath,
    as_path,
    fetched,
    find_remote_logs,
    list_under,
    put_file,
    put_folder,
    read_bytes,
)
from tests.s3_server import s3_bucket, s3_server  # noqa: F401  (fixtures)

pytest.importorskip("s3fs")


@pytest.mark.parametrize(
    "url", ["s3://bucket/runs/run1.mcap", "https://host:8080/logs/run1.csv", "gs://b/deep/er/bag1"]
)
def test_a_url_is_a_path_that_keeps_its_url(url):
    path = as_path(url)
    assert isinstance(path, RemotePath) and str(path) == url
    assert path.name == url.rsplit("/", 1)[1]
    assert str(path.parent) == url.rsplit("/", 1)[0]
    assert str(path.with_suffix(".toml")).endswith(path.stem + ".toml")
    assert str(path.parent / "x.csv") == url.rsplit("/", 1)[0] + "/x.csv"
    assert pickle.loads(pickle.dumps(path)) == path and str(pickle.loads(pickle.dumps(path))) == url
    assert path.resolve() is path and not path.exists()


def test_file_urls_and_paths_are_local():
    assert as_path("file:///data/run%201.csv") == Path("/data/run 1.csv")
    assert type(as_path("runs/a.csv")) is type(Path("runs/a.csv"))
    assert not isinstance(as_path("file:///x"), RemotePath)


def test_fetched_copies_a_log_with_its_sidecar_and_removes_it(s3, tmp_path):
    (tmp_path / "run.mcap").write_bytes(b"log")
    (tmp_path / "run.toml").write_text("[model]\n")
    s3.put(tmp_path / "run.mcap", "r/run.mcap")
    s3.put(tmp_path / "run.toml", "r/run.toml")
    with pytest.raises(RuntimeError), fetched(as_path(s3.url("r/run.mcap"))) as local:
        assert local.name == "run.mcap" and local.read_bytes() == b"log"
        assert (local.parent / "run.toml").read_text() == "[model]\n"
        raise RuntimeError  # the copy goes however the block ends
    assert not local.parent.exists()


def test_fetched_copies_a_bag_folder_whole(s3, tmp_path):
    bag = tmp_path / "bag1"
    (bag / "sub").mkdir(parents=True)
    (bag / "metadata.yaml").write_text("m")
    (bag / "bag1_0.db3").write_bytes(b"db")
    (bag / "sub" / "x").write_bytes(b"x")
    s3.put(bag, "r/bag1")
    assert find_remote_logs(as_path(s3.url("r/*")), folders=True) == [as_path(s3.url("r/bag1"))]
    with fetched(as_path(s3.url("r/bag1"))) as local:
        assert sorted(str(p.relative_to(local)) for p in local.rglob("*")) == [
            "bag1_0.db3",
            "metadata.yaml",
            "sub",
            "sub/x",
        ]
    assert not local.exists()


def test_put_list_and_read_under_a_url(s3, tmp_path):
    (tmp_path / "part-0.parquet").write_bytes(b"0")
    base = as_path(s3.url("store"))
    assert list_under(base) == []
    put_file(tmp_path / "part-0.parquet", base / "part-0.parquet")
    assert list_under(base) == [base / "part-0.parquet"]
    assert read_bytes(base / "part-0.parquet") == b"0"
    with pytest.raises(LogNotFoundError):
        read_bytes(base / "missing")


def test_put_folder_refuses_a_non_empty_folder_and_forced_keeps_foreign_files(s3, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.csv").write_text("a")
    (out / "summary.json").write_text("{}")
    url = as_path(s3.url("o"))
    put_folder(out, url, force=False, owned=("a.csv", "b.png", "summary.json"))
    s3.fs.pipe_file(f"{s3.name}/o/b.png", b"stale")
    s3.fs.pipe_file(f"{s3.name}/o/mine.txt", b"mine")
    with pytest.raises(OutputError, match="is not empty"):
        put_folder(out, url, force=False)
    put_folder(out, url, force=True, owned=("a.csv", "b.png", "summary.json"))
    assert s3.keys("o") == ["a.csv", "mine.txt", "summary.json"]


def test_a_folder_url_is_not_a_log_and_is_not_copied(s3, tmp_path, monkeypatch):
    from stiffcli.errors import LogFormatError
    from stiffcli.io import log_arguments, remote

    (tmp_path / "a.csv").write_text("t,force\n")
    s3.put(tmp_path / "a.csv", "runs/a.csv")
    monkeypatch.setattr(remote, "_download", lambda *a: pytest.fail("a folder of logs was copied"))
    with pytest.raises(LogFormatError, match="is a folder without metadata.yaml, not a ROS 2 bag"):
        log_arguments([as_path(s3.url("runs"))])
