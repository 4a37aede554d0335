"""Logs and outputs at URLs: ``s3://``, ``gs://``, ``https://`` and every other fsspec protocol;
``file://`` URLs are local paths.

The readers need local files (memory maps, sqlite3), so a log at a URL is copied, when its turn
comes, into a new temporary folder under its own name (a ROS 2 bag folder whole, with its sidecar
``NAME.toml`` if there is one), read there and deleted (``fetched``, ``on_local_copy``): one log at
a time, so disk and memory stay bounded. The results and errors name the URL, never the copy.

An output folder at a URL is made locally and then uploaded file by file (object stores have no
rename), ``summary.json`` last, so that its presence marks a whole output (``put_folder``).

The file system of a protocol is fsspec's (``s3fs`` for ``s3://``, ``gcsfs`` for ``gs://``,
``aiohttp`` for ``https://``), configured as fsspec and the cloud's own tools are: for S3 the
``AWS_*`` variables (``AWS_ENDPOINT_URL`` for an S3-compatible server), ``~/.aws``, or fsspec's
configuration (``FSSPEC_S3_*``, ``~/.config/fsspec/``). A missing package, a missing bucket or key
and an endpoint that does not answer are one-line errors.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import glob as globbing
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, Concatenate, ParamSpec, TypeVar

from stiffcli.errors import LogFormatError, LogNotFoundError, OutputError, StiffcliError
from stiffcli.io.urls import URL, RemotePath, as_path, is_remote

__all__ = [
    "CONNECT_TIMEOUT_S",
    "LAST_FILES",
    "RemoteError",
    "RemotePath",
    "as_path",
    "check_remote_file",
    "check_remote_output",
    "exists",
    "fetched",
    "find_remote_logs",
    "is_remote",
    "list_under",
    "on_local_copy",
    "put_entry",
    "put_file",
    "put_folder",
    "read_bytes",
]

CONNECT_TIMEOUT_S = 10.0  # how long a connection to an endpoint may take (S3), before its retries
_ATTEMPTS = 2  # S3 requests tried this often on a connection error or a throttle
LAST_FILES = ("summary.json",)  # uploaded last: their presence marks a whole output

# the package each protocol's file system needs (fsspec's own message otherwise)
_PACKAGES = {"s3": "s3fs", "s3a": "s3fs", "gs": "gcsfs", "gcs": "gcsfs", "http": "aiohttp", "https": "aiohttp"}
_PACKAGES |= {"az": "adlfs", "abfs": "adlfs", "abfss": "adlfs"}
_LOG_SUFFIXES = (".csv", ".mcap", ".bag", ".db3")  # as io.discover's LOG_SUFFIXES
_SIDECAR_SUFFIXES = (*_LOG_SUFFIXES, ".txt", ".tsv")  # as io.sidecar_path


class RemoteError(StiffcliError, OSError):
    """A URL cannot be used: no package for its protocol, an endpoint that does not answer, access
    refused."""


_R = TypeVar("_R")
_P = ParamSpec("_P")


def _filesystem(path: RemotePath) -> tuple[Any, str]:
    """The fsspec file system of ``path`` and the path within it.

    Raises:
        RemoteError: the protocol is unknown, or its package is not installed.
    """
    protocol = path.protocol
    try:
        import fsspec
        from fsspec.registry import known_implementations
    except ImportError as err:
        raise RemoteError(f"{path}: URLs need the package fsspec; install it with pip install fsspec") from err
    if protocol not in known_implementations and protocol not in fsspec.available_protocols():
        raise RemoteError(
            f"{path}: unknown URL protocol {protocol}://; give a path, or a URL such as s3://bucket/run.mcap"
        )
    try:
        return fsspec.core.url_to_fs(str(path), skip_instance_cache=True, **_options(protocol))
    except ImportError as err:
        package = _PACKAGES.get(protocol)
        if package is None:
            raise RemoteError(f"{path}: {protocol}:// URLs need a package that is not installed ({err})") from err
        raise RemoteError(
            f"{path}: {protocol}:// URLs need the package {package}; install it with pip install {package}"
        ) from err


def _options(protocol: str) -> dict[str, Any]:
    """stiffcli's defaults for a protocol, under the user's fsspec configuration: short connection
    timeouts and few retries, so that an endpoint that does not answer is said at once."""
    if protocol not in ("s3", "s3a"):
        return {}
    from fsspec.config import conf

    own = dict(conf.get("s3", {}).get("config_kwargs", {}))
    defaults = {"connect_timeout": CONNECT_TIMEOUT_S, "retries": {"max_attempts": _ATTEMPTS, "mode": "standard"}}
    return {"config_kwargs": {**defaults, **own}}


def _remote_errors() -> tuple[type[BaseException], ...]:
    """The exceptions a file system raises for the network: OSError, and the cloud libraries' own."""
    errors: list[type[BaseException]] = [OSError, TimeoutError]
    with contextlib.suppress(ImportError):
        import botocore.exceptions

        errors += [botocore.exceptions.BotoCoreError, botocore.exceptions.ClientError]
    with contextlib.suppress(ImportError):
        import aiohttp

        errors.append(aiohttp.ClientError)
    return tuple(errors)


@contextlib.contextmanager
def _said(path: RemotePath, what: str, *, output: bool = False) -> Iterator[None]:
    """Turn a file system's errors within into one StiffcliError about ``path``: ``what`` is being
    done (``read``, ``write into``); an OutputError for an ``output``."""
    try:
        yield
    except StiffcliError:
        raise
    except _remote_errors() as err:
        raise _error(path, what, err, output=output) from err


def _error(path: RemotePath, what: str, err: BaseException, *, output: bool) -> StiffcliError:
    text = str(err) or type(err).__name__
    bucket = str(path).partition("://")[2].partition("/")[0]
    if "bucket does not exist" in text.lower():
        msg = f"cannot {what} {path}: the bucket {bucket} does not exist (check the URL)"
        return OutputError(msg) if output else LogNotFoundError(msg)
    if isinstance(err, FileNotFoundError) and not output:
        return LogNotFoundError(f"log not found: {path} (check the URL)")
    if isinstance(err, PermissionError):
        msg = f"cannot {what} {path}: access denied ({text}); check the credentials (docs/logs.md)"
        return OutputError(msg) if output else RemoteError(msg)
    if "connect" in text.lower() or isinstance(err, TimeoutError | ConnectionError):
        return RemoteError(f"cannot reach {path}: {text}; check the endpoint and the network (docs/logs.md)")
    msg = f"cannot {what} {path}: {text}"
    return OutputError(msg) if output else RemoteError(msg)


def _url(fs: Any, inner: str) -> RemotePath:
    return RemotePath(inner if URL.match(inner) else fs.unstrip_protocol(inner))


def find_remote_logs(path: RemotePath, *, folders: bool) -> list[RemotePath]:
    """The logs a URL names: every match of a glob (``*``, ``?``, ``[...]``) that is a file with a
    log suffix or a ROS 2 bag folder (a prefix with ``metadata.yaml``); a file or a bag folder named
    directly; with ``folders``, the logs directly inside a folder named directly.

    Raises:
        LogNotFoundError: nothing there, a bucket that does not exist, a glob without a log, a
            folder without logs.
        LogFormatError: a folder that is not a ROS 2 bag, without ``folders``.
        RemoteError: see ``_filesystem``; the endpoint does not answer.
    """
    fs, inner = _filesystem(path)
    with _said(path, "read"):
        if globbing.has_magic(inner):
            found = _logs_among(fs, fs.glob(inner, detail=True))
            if not found:
                raise LogNotFoundError(
                    f"no logs match {path} (looked for {', '.join(_LOG_SUFFIXES)} and ROS 2 bag folders)"
                )
            return found
        info = fs.info(inner)
        if info["type"] != "directory" or fs.exists(f"{inner.rstrip('/')}/metadata.yaml"):
            return [path]
        if not folders:  # refused before a whole prefix is copied
            raise LogFormatError(f"{path} is a folder without metadata.yaml, not a ROS 2 bag")
        found = _logs_among(fs, fs.ls(inner, detail=True))
        if not found:
            raise LogNotFoundError(f"no logs in {path} (looked for {', '.join(_LOG_SUFFIXES)} and ROS 2 bag folders)")
        return found


def _logs_among(fs: Any, entries: Any) -> list[RemotePath]:
    """The logs among a listing (a dict or a list of fsspec infos), sorted."""
    infos = list(entries.values()) if isinstance(entries, dict) else list(entries)
    out = []
    for info in sorted(infos, key=lambda i: str(i["name"])):
        name = str(info["name"]).rstrip("/")
        base = name.rsplit("/", 1)[-1]
        if base.startswith("."):
            continue
        if info["type"] == "directory":
            if fs.exists(f"{name}/metadata.yaml"):
                out.append(_url(fs, name))
        elif os.path.splitext(base)[1].lower() in _LOG_SUFFIXES:
            out.append(_url(fs, name))
    return out


def _sidecar_name(name: str) -> str:
    stem, suffix = os.path.splitext(name)
    return stem + ".toml" if suffix.lower() in _SIDECAR_SUFFIXES else name + ".toml"


def _download(fs: Any, inner: str, local: Path) -> None:
    """Copy the file or folder ``inner`` to ``local`` (a folder whole)."""
    if fs.info(inner)["type"] == "directory":
        local.mkdir()
        for name in sorted(fs.find(inner)):
            rel = name[len(inner.rstrip("/")) + 1 :]
            (local / rel).parent.mkdir(parents=True, exist_ok=True)
            fs.get_file(name, str(local / rel))
    else:
        fs.get_file(inner, str(local))


@contextlib.contextmanager
def fetched(path: Path) -> Iterator[Path]:
    """The local path to read the log ``path`` from: itself, or for a URL a copy under its name in a
    new temporary folder (a bag folder whole), with its sidecar beside it if the URL has one;
    removed on the way out, however the block ends.

    Raises:
        LogNotFoundError, RemoteError: see ``find_remote_logs``.
    """
    if not isinstance(path, RemotePath):
        yield path
        return
    fs, inner = _filesystem(path)
    folder = Path(tempfile.mkdtemp(prefix="stiffcli-remote-")).resolve()
    try:
        local = folder / path.name
        with _said(path, "read"):
            _download(fs, inner, local)
            side = f"{inner.rstrip('/').rpartition('/')[0]}/{_sidecar_name(path.name)}"
            if fs.isfile(side):
                fs.get_file(side, str(folder / _sidecar_name(path.name)))
        yield local
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def on_local_copy(read: Callable[Concatenate[Path, _P], _R]) -> Callable[Concatenate[Path, _P], _R]:
    """``read(path, ...)`` that also takes a log at a URL: it reads the log's local copy
    (``fetched``), and its result and errors name the URL where they would name the copy."""

    @functools.wraps(read)
    def reading(path: Path, *args: _P.args, **kwargs: _P.kwargs) -> _R:
        if not isinstance(path, RemotePath):
            return read(path, *args, **kwargs)
        with fetched(path) as local:
            old, new = str(local.parent), path.parent
            try:
                return _renamed(read(local, *args, **kwargs), old, new)
            except StiffcliError as err:
                if old not in str(err):
                    raise
                raise type(err)(str(err).replace(old, str(new))) from err

    return reading


def _renamed(value: Any, old: str, new: RemotePath) -> Any:
    """``value`` with every path and text under the folder ``old`` under the URL ``new`` instead,
    through dataclasses, dicts, lists and tuples (numpy arrays and other objects are kept)."""
    if isinstance(value, str):
        return value.replace(old, str(new)) if old in value else value
    if isinstance(value, Path):
        text = str(value)
        return RemotePath(str(new) + text[len(old) :]) if text == old or text.startswith(old + "/") else value
    if isinstance(value, dict):
        entries = {k: _renamed(v, old, new) for k, v in value.items()}
        return value if all(entries[k] is value[k] for k in value) else type(value)(entries)
    if isinstance(value, list | tuple):
        items = [_renamed(v, old, new) for v in value]
        if all(a is b for a, b in zip(items, value, strict=True)):
            return value
        return type(value)(*items) if hasattr(value, "_fields") else type(value)(items)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        changed = {}
        for f in dataclasses.fields(value):
            v = getattr(value, f.name)
            w = _renamed(v, old, new)
            if w is not v:
                changed[f.name] = w
        if not changed:
            return value
        out = copy.copy(value)
        for name, v in changed.items():
            object.__setattr__(out, name, v)
        return out
    return value


def read_bytes(path: Path) -> bytes:
    """The content of the file ``path`` (local or at a URL).

    Raises:
        OSError: for a local file that cannot be read; LogNotFoundError, RemoteError for a URL.
    """
    if not isinstance(path, RemotePath):
        return path.read_bytes()
    fs, inner = _filesystem(path)
    with _said(path, "read"):
        return bytes(fs.cat_file(inner))


def list_under(path: RemotePath) -> list[RemotePath]:
    """Every file under the URL ``path`` (all depths), sorted; none if nothing is there.

    Raises:
        RemoteError: see ``_filesystem``; the endpoint does not answer.
    """
    fs, inner = _filesystem(path)
    with _said(path, "read"):
        if not fs.exists(inner):
            return []
        return [_url(fs, p) for p in sorted(fs.find(inner))]


def _upload_file(fs: Any, local: str, target: str) -> None:
    fs.put_file(local, target)


def put_file(local: Path, url: RemotePath) -> None:
    """Upload the file ``local`` as ``url``: an object appears whole (a single PUT), replacing one
    of its name.

    Raises:
        OutputError: it cannot be written (a missing bucket, access denied); RemoteError.
    """
    fs, inner = _filesystem(url)
    with _said(url, "write", output=True):
        _upload_file(fs, str(local), inner)


def exists(url: RemotePath) -> bool:
    """Whether there is an object at ``url``, or objects under it (a folder).

    Raises:
        RemoteError: see ``_filesystem``; the endpoint does not answer.
    """
    fs, inner = _filesystem(url)
    with _said(url, "read"):
        return bool(fs.exists(inner))


def check_remote_output(
    outdir: RemotePath, *, force: bool, ours: Sequence[str] = (), option: str = "-o", what: str = "output"
) -> None:
    """Raise OutputError if ``outdir`` is a file, or a non-empty folder and ``force`` is False, or
    in a bucket that does not exist. Entries named in ``ours`` (this run's own, such as compare's
    results store) do not make the folder non-empty; ``option`` and ``what`` name the folder in
    the messages."""
    fs, inner = _filesystem(outdir)
    with _said(outdir, "write into", output=True):
        bucket = inner.partition("/")[0]
        if _no_bucket(fs, outdir, bucket):
            raise OutputError(
                f"cannot write into {outdir}: the bucket {bucket} does not exist; "
                f"create it or choose another with {option}"
            )
        if fs.isfile(inner):
            raise OutputError(f"{what} path {outdir} is a file, not a folder; choose another with {option}")
        if not force and fs.exists(inner) and _holds_more(fs, inner.rstrip("/"), ours):
            raise OutputError(
                f"output folder {outdir} is not empty; pass --force to overwrite or choose another with -o"
            )


def _no_bucket(fs: Any, path: RemotePath, bucket: str) -> bool:
    """Whether the bucket of ``path`` (s3://, gs://) does not exist. fsspec's ``exists`` of a bucket
    is False for an endpoint that does not answer too: that is told apart by listing the bucket,
    which raises for the network (said by ``_said``)."""
    if path.protocol not in ("s3", "s3a", "gs", "gcs") or fs.exists(bucket):
        return False
    try:
        fs.ls(bucket)
    except FileNotFoundError:
        return True
    return False


def _holds_more(fs: Any, inner: str, ours: Sequence[str]) -> bool:
    """Whether the folder ``inner`` holds an object outside the entries named in ``ours``."""
    return any(name[len(inner) + 1 :].partition("/")[0] not in ours for name in fs.find(inner))


def check_remote_file(path: RemotePath, *, force: bool, folder: bool | None = False) -> None:
    """Raise OutputError unless ``path`` may be written as a new file (a folder with ``folder``,
    either with None): a folder where a file goes (or a file where a folder goes) even with
    ``force``, an existing output without ``force``, a bucket that does not exist."""
    fs, inner = _filesystem(path)
    with _said(path, "write", output=True):
        bucket = inner.partition("/")[0]
        if _no_bucket(fs, path, bucket):
            raise OutputError(f"cannot write {path}: the bucket {bucket} does not exist; create it or choose another")
        if not fs.exists(inner):
            return
        is_dir = fs.isdir(inner)
        if is_dir and folder is False:
            raise OutputError(f"{path} is a folder; name the file to write")
        if not is_dir and folder is True:
            raise OutputError(f"{path} is a file, and this output is a folder; choose another path")
        if not force:
            raise OutputError(f"{path} exists; pass --force to overwrite it")


def put_entry(local: Path, url: RemotePath) -> None:
    """Upload the file or folder ``local`` as ``url``, replacing what is there (a folder whole: the
    old one is removed first, then the new one uploaded file by file).

    Raises:
        OutputError: it cannot be written; RemoteError.
    """
    fs, inner = _filesystem(url)
    with _said(url, "write", output=True):
        if local.is_dir():
            _remove(fs, inner)
        _put_entry(fs, local, inner)


def put_folder(
    local: Path, outdir: RemotePath, *, force: bool, owned: Sequence[str] = (), ours: Sequence[str] = ()
) -> None:
    """Upload the entries of the folder ``local`` into ``outdir``, file by file: ``LAST_FILES``
    (``summary.json``) last, so that their presence marks a whole output; with ``force`` an old
    ``summary.json`` is removed first, a folder entry replaces the old one of its name whole, and
    the entries named in ``owned`` that this run did not write are removed before the last files.
    Without ``force`` the folder is checked again to be empty (object stores have no lock: two
    runs at once into one new folder may still mix); the entries named in ``ours`` do not count.

    Raises:
        OutputError: ``outdir`` is not empty (without ``force``), or cannot be written.
    """
    check_remote_output(outdir, force=force, ours=ours)
    fs, inner = _filesystem(outdir)
    inner = inner.rstrip("/")
    entries = sorted(p.name for p in local.iterdir())
    last = [n for n in entries if n in LAST_FILES]
    with _said(outdir, "write into", output=True):
        for name in last if force else ():
            _remove(fs, f"{inner}/{name}")
        for name in entries:
            if (local / name).is_dir() and force:
                _remove(fs, f"{inner}/{name}")
        for name in (n for n in entries if n not in last):
            _put_entry(fs, local / name, f"{inner}/{name}")
        for name in sorted(set(owned) - set(entries)):
            _remove(fs, f"{inner}/{name}")
        for name in last:
            _upload_file(fs, str(local / name), f"{inner}/{name}")


def _put_entry(fs: Any, local: Path, target: str) -> None:
    if not local.is_dir():
        _upload_file(fs, str(local), target)
        return
    for p in sorted(local.rglob("*")):
        if p.is_file():
            _upload_file(fs, str(p), f"{target}/{p.relative_to(local).as_posix()}")


def _remove(fs: Any, target: str) -> None:
    if fs.exists(target):
        fs.rm(target, recursive=True)
