"""A local S3-compatible server for the tests (moto's server mode on the loopback address, a free
port), and a bucket on it per test: the tests never reach the network.

``s3`` (the fixture ``s3_bucket``) sets the endpoint and dummy credentials in the environment for
the test only and gives an ``S3Bucket``: ``put`` a local file or folder under a key, ``url`` of a
key, ``keys`` under a prefix.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

__all__ = ["S3Bucket", "s3_bucket", "s3_server"]

_names = itertools.count()


@dataclass
class S3Bucket:
    fs: Any
    name: str
    endpoint: str

    def url(self, key: str = "") -> str:
        return f"s3://{self.name}/{key}"

    def put(self, local: Path, key: str) -> str:
        """Upload the file or folder ``local`` as ``key`` (a folder's files under ``key/``); its URL."""
        if local.is_dir():
            for p in sorted(local.rglob("*")):
                if p.is_file():
                    self.fs.put_file(str(p), f"{self.name}/{key}/{p.relative_to(local).as_posix()}")
        else:
            self.fs.put_file(str(local), f"{self.name}/{key}")
        return self.url(key)

    def keys(self, prefix: str = "") -> list[str]:
        """The keys under ``prefix``, relative to it, sorted."""
        root = f"{self.name}/{prefix}".rstrip("/")
        self.fs.invalidate_cache()  # the commands write with clients of their own
        return sorted(p[len(root) + 1 :] for p in self.fs.find(root))

    def read(self, key: str) -> bytes:
        self.fs.invalidate_cache()
        return bytes(self.fs.cat_file(f"{self.name}/{key}"))


@pytest.fixture(scope="session")
def s3_server() -> Iterator[str]:
    """The endpoint of a moto S3 server on 127.0.0.1 (a free port), for the whole session."""
    moto_server = pytest.importorskip("moto.server")
    logging.getLogger("werkzeug").setLevel(logging.ERROR)  # no request lines on the commands' stderr
    server = moto_server.ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    yield f"http://{host}:{port}"
    server.stop()


@pytest.fixture(name="s3")
def s3_bucket(s3_server, monkeypatch) -> S3Bucket:
    """A new bucket on the test server, with the endpoint and dummy credentials set for this test."""
    import fsspec

    monkeypatch.setenv("AWS_ENDPOINT_URL", s3_server)
    monkeypatch.setenv("AWS_ACCESS_KEY_ID", "testing")
    monkeypatch.setenv("AWS_SECRET_ACCESS_KEY", "testing")
    monkeypatch.setenv("AWS_DEFAULT_REGION", "us-east-1")
    for name in ("AWS_PROFILE", "AWS_SESSION_TOKEN", "AWS_ENDPOINT_URL_S3"):
        monkeypatch.delenv(name, raising=False)
    fs = fsspec.filesystem("s3", skip_instance_cache=True)
    name = f"bucket{next(_names)}"
    fs.mkdir(name)
    return S3Bucket(fs=fs, name=name, endpoint=s3_server)
