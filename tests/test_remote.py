"""Logs and outputs at URLs: ``estimate``, ``compare`` and ``inspect`` read logs of every format
from an S3-compatible server (moto's, on the loopback address) by URL and glob, give the same
numbers as on local copies, write outputs to a URL, and say in one line what is wrong with a URL."""

from __future__ import annotations

import functools
import json
import shutil
import socket
import sys
import threading
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from tests.cli_helpers import invoke, ok, one_line_error
from tests.golden.commands import SAMPLES
from tests.s3_server import s3_bucket, s3_server  # noqa: F401  (fixtures)

pytest.importorskip("s3fs")

# every format, each with its sidecar: (file or folder, sidecar)
LOGS = {
    "sponge_contact_ks500.mcap": "sponge_contact_ks500.toml",
    "sponge_contact_ks500.bag": "sponge_contact_ks500.toml",
    "matched_ks1000.csv": "matched_ks1000.toml",
    "sponge_contact_ks500_ros2": "sponge_contact_ks500_ros2.toml",
}


@pytest.fixture
def runs(tmp_path, s3):
    """The sample logs (CSV, MCAP, ROS 1 bag, a ROS 2 bag folder, with their sidecars) in a local
    folder ``runs/`` and under ``runs/`` in the bucket."""
    local = tmp_path / "runs"
    local.mkdir()
    for name, side in LOGS.items():
        src = SAMPLES / name
        if src.is_dir():
            shutil.copytree(src, local / name)
        else:
            shutil.copy(src, local / name)
        shutil.copy(SAMPLES / side, local / side)
    for p in sorted(local.iterdir()):
        s3.put(p, f"runs/{p.name}")
    return local


def _same_but_paths(remote_text: str, local_text: str, local_prefix: Path, url_prefix: str) -> None:
    """Equal, once the local folder's path is written as the URL's (the report names the URL)."""
    assert json.loads(remote_text) == json.loads(local_text.replace(str(local_prefix), url_prefix))


@pytest.mark.parametrize("name", list(LOGS))
def test_estimate_by_url_equals_the_local_run(runs, s3, tmp_path, name):
    ok(invoke("estimate", runs / name, "-o", tmp_path / "local", "--no-plots"))
    url = s3.url(f"runs/{name}")
    out = ok(invoke("estimate", url, "-o", tmp_path / "remote", "--no-plots")).output
    assert url in out or name in out
    local, remote = tmp_path / "local", tmp_path / "remote"
    assert (remote / "estimates.csv").read_bytes() == (local / "estimates.csv").read_bytes()
    summary = json.loads((remote / "summary.json").read_text())
    assert summary["log"] == url  # the report names the URL, not a temporary copy
    assert any(s.endswith(".toml") and s.startswith("s3://") for s in summary["config_sources"])  # its sidecar
    _same_but_paths((remote / "summary.json").read_text(), (local / "summary.json").read_text(), runs, s3.url("runs"))


def test_estimate_a_glob_one_log_at_a_time(runs, s3, tmp_path, monkeypatch):
    staging = tmp_path / "tmp"
    staging.mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(staging))
    seen = []
    from stiffcli.io import remote

    real_get = remote._download

    def spy(*args, **kwargs):
        seen.append(sorted(p.name for p in staging.iterdir()))  # copies there when the next one comes
        return real_get(*args, **kwargs)

    monkeypatch.setattr(remote, "_download", spy)
    ok(invoke("estimate", s3.url("runs/*.mcap"), s3.url("runs/*.csv"), "-o", tmp_path / "out", "--no-plots"))
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["matched_ks1000", "sponge_contact_ks500"]
    assert len(seen) >= 2 and all(len(names) <= 1 for names in seen)  # never two logs' copies at once
    assert list(staging.iterdir()) == []  # every copy removed


def test_compare_by_url_equals_the_local_run(runs, s3, tmp_path):
    ok(invoke("compare", runs, "-o", tmp_path / "local", "--no-plots"))
    ok(invoke("compare", s3.url("runs/"), "-o", tmp_path / "remote", "--no-plots"))
    local, remote = tmp_path / "local", tmp_path / "remote"
    # the same numbers; the table names each log by its URL
    expected = (local / "metrics.csv").read_text().replace(str(runs), s3.url("runs"))
    assert (remote / "metrics.csv").read_text() == expected
    summary = json.loads((remote / "summary.json").read_text())
    assert {e["path"] for e in summary["logs"]} == {s3.url(f"runs/{n}") for n in LOGS}


def test_compare_a_glob_with_jobs(runs, s3, tmp_path):
    ok(invoke("compare", runs / "matched_ks1000.csv", runs / "sponge_contact_ks500.mcap", "-o", tmp_path / "local"))
    ok(invoke("compare", s3.url("runs/*.[mc][cs]*"), "--jobs", "2", "-o", tmp_path / "remote"))
    local = (tmp_path / "local" / "metrics.csv").read_text()
    assert (tmp_path / "remote" / "metrics.csv").read_text() == local.replace(str(runs), s3.url("runs"))


def test_inspect_by_url(runs, s3):
    url = s3.url("runs/sponge_contact_ks500_ros2")
    info = json.loads(ok(invoke("inspect", url, "--json")).output)
    assert info["log"] == url
    local = json.loads(ok(invoke("inspect", runs / "sponge_contact_ks500_ros2", "--json")).output)
    assert {k: v for k, v in info.items() if k not in ("log", "sidecar")} == {
        k: v for k, v in local.items() if k not in ("log", "sidecar")
    }


def test_file_urls_are_local_paths(runs, tmp_path):
    ok(invoke("estimate", runs / "matched_ks1000.csv", "-o", tmp_path / "a", "--no-plots"))
    ok(invoke("estimate", (runs / "matched_ks1000.csv").as_uri(), "-o", (tmp_path / "b").as_uri(), "--no-plots"))
    assert (tmp_path / "a" / "summary.json").read_bytes() == (tmp_path / "b" / "summary.json").read_bytes()


@pytest.fixture
def http_folder(runs):
    """An HTTP server on the loopback address that serves ``runs/``; its base URL."""
    handler = functools.partial(QuietHandler, directory=str(runs))
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


class QuietHandler(SimpleHTTPRequestHandler):
    def log_message(self, format, *args):  # noqa: A002  (the base class's name)
        pass


def test_http_url_of_one_file(runs, http_folder, tmp_path):
    pytest.importorskip("aiohttp")
    url = f"{http_folder}/matched_ks1000.csv"
    summary = ok(invoke("estimate", url, "-o", tmp_path / "out", "--no-plots"))
    assert "matched_ks1000" in summary.output
    ok(invoke("estimate", runs / "matched_ks1000.csv", "-o", tmp_path / "local", "--no-plots"))
    assert (tmp_path / "out" / "estimates.csv").read_bytes() == (tmp_path / "local" / "estimates.csv").read_bytes()
    _same_but_paths(
        (tmp_path / "out" / "summary.json").read_text(),
        (tmp_path / "local" / "summary.json").read_text(),
        runs,
        http_folder,
    )
    one_line_error(invoke("estimate", f"{http_folder}/nope.csv"), "log not found", f"{http_folder}/nope.csv")


def test_output_to_a_url(runs, s3, tmp_path):
    log = runs / "sponge_contact_ks500.mcap"
    ok(invoke("estimate", log, "-o", tmp_path / "local"))
    out = s3.url("out/run1")
    ok(invoke("estimate", log, "-o", out))
    assert s3.keys("out/run1") == ["estimates.csv", "stiffness.png", "summary.json"]
    for name in ("estimates.csv", "summary.json"):
        assert s3.read(f"out/run1/{name}") == (tmp_path / "local" / name).read_bytes()
    # a second run refuses the non-empty folder, as locally, and leaves it as it was
    one_line_error(invoke("estimate", log, "-o", out), f"output folder {out} is not empty", "--force")
    # with --force only stiffcli's files are replaced: a stale one goes, a foreign one stays
    s3.fs.pipe_file(f"{s3.name}/out/run1/notes.txt", b"mine")
    ok(invoke("estimate", log, "-o", out, "--force", "--no-plots"))
    assert s3.keys("out/run1") == ["estimates.csv", "notes.txt", "summary.json"]


def test_output_to_a_url_summary_last(runs, s3, monkeypatch):
    from stiffcli.io import remote

    order = []
    real = remote._upload_file

    def spy(fs, local, target):
        order.append(target.partition("/cmp/")[2])
        return real(fs, local, target)

    monkeypatch.setattr(remote, "_upload_file", spy)
    ok(invoke("compare", runs / "matched_ks1000.csv", runs / "sponge_contact_ks500.mcap", "-o", s3.url("cmp")))
    assert order[-1] == "summary.json" and "summary.json" not in order[:-1]
    assert set(order) == set(s3.keys("cmp"))  # every object uploaded once, under its own name
    assert len(order) == len(set(order))
    # the results store inside, each part and picture uploaded as each log was done, before the report
    store = [i for i, key in enumerate(order) if key.startswith("results/")]
    assert len([order[i] for i in store if order[i].endswith(".parquet")]) == 2
    assert store == list(range(len(store)))


def test_compare_output_url_force_drops_old_pictures(runs, s3):
    out = s3.url("cmp")
    ok(invoke("compare", runs / "matched_ks1000.csv", runs / "sponge_contact_ks500.mcap", "-o", out))
    assert "sponge_contact_ks500.png" in s3.keys("cmp")
    ok(invoke("compare", runs / "matched_ks1000.csv", "-o", out, "--force"))
    assert "sponge_contact_ks500.png" not in s3.keys("cmp")  # a forced rerun leaves no stale picture


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def test_url_errors_are_one_line(runs, s3, monkeypatch):
    one_line_error(invoke("estimate", "s3://no-such-bucket/runs/a.mcap"), "no-such-bucket", "does not exist")
    one_line_error(invoke("estimate", s3.url("runs/nope.mcap")), "log not found", s3.url("runs/nope.mcap"))
    one_line_error(invoke("compare", s3.url("runs/*.db3")), "no logs match", s3.url("runs/*.db3"))
    one_line_error(invoke("compare", s3.url("empty/")), "log not found", s3.url("empty"))
    one_line_error(invoke("estimate", runs / "matched_ks1000.csv", "-o", "s3://no-such-bucket/out"), "no-such-bucket")
    one_line_error(invoke("inspect", "foo://x/y.mcap"), "foo://")
    monkeypatch.setitem(sys.modules, "gcsfs", None)  # as if it were not installed
    one_line_error(invoke("estimate", "gs://bucket/run.mcap"), "gs://", "gcsfs")
    monkeypatch.setenv("AWS_ENDPOINT_URL", f"http://127.0.0.1:{_free_port()}")  # nothing listens there
    one_line_error(invoke("estimate", s3.url("runs/matched_ks1000.csv")), "cannot reach", s3.url("runs"))
    # an output there too: not a bucket that does not exist
    one_line_error(invoke("estimate", runs / "matched_ks1000.csv", "-o", s3.url("out")), "cannot reach", s3.url("out"))


@pytest.mark.parametrize("name", ["sim.mcap", "sim_ros2"])
def test_simulate_to_a_url_then_estimate_it(s3, tmp_path, name):
    fmt = ["--format", "rosbag2"] if name == "sim_ros2" else ["--format", "mcap"]
    args = ["--scenario", "contact", "--ks", "500", "--duration", "0.5", "--seed", "3", *fmt]
    ok(invoke("simulate", tmp_path / "l" / name, *args))
    ok(invoke("simulate", s3.url(f"sim/{name}"), *args))
    # the same files (a bag folder's, its sidecar), with the same content
    written = sorted(p.relative_to(tmp_path / "l").as_posix() for p in (tmp_path / "l").rglob("*") if p.is_file())
    assert s3.keys("sim") == written
    for key in written:
        if key.endswith(".toml"):
            assert s3.read(f"sim/{key}") == (tmp_path / "l" / key).read_bytes()
    one_line_error(invoke("simulate", s3.url(f"sim/{name}"), *args), "exists", "--force")
    ok(invoke("estimate", tmp_path / "l" / name, "-o", tmp_path / "local", "--no-plots"))
    ok(invoke("estimate", s3.url(f"sim/{name}"), "-o", tmp_path / "remote", "--no-plots"))
    assert (tmp_path / "remote" / "estimates.csv").read_bytes() == (tmp_path / "local" / "estimates.csv").read_bytes()
