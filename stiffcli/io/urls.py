"""Which paths are URLs: a command-line argument as a ``Path``, a ``RemotePath`` for a URL.

The machinery that reads and writes at URLs (fsspec) is ``stiffcli.io.remote``'s; this module is
apart from it so that a run on local files, which only asks whether a path is a URL, never loads it.
"""

from __future__ import annotations

import re
from pathlib import Path, PosixPath
from urllib.parse import unquote, urlparse

__all__ = ["URL", "RemotePath", "as_path", "is_remote"]

URL = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*)://")


class RemotePath(PosixPath):
    """A log or an output folder at a URL, as a Path: its name, suffix, parent and children are the
    URL's, and ``str()`` gives the URL. Nothing is there locally: read it through
    ``stiffcli.io.remote.fetched``."""

    def __str__(self) -> str:
        scheme, _, rest = super().__str__().partition(":/")
        return f"{scheme}://{rest}"

    def resolve(self, strict: bool = False) -> RemotePath:
        return self  # already absolute

    def absolute(self) -> RemotePath:
        return self

    @property
    def protocol(self) -> str:
        return str(self).partition("://")[0].lower()


def is_remote(path: Path) -> bool:
    """True for a log or an output at a URL (not ``file://``)."""
    return isinstance(path, RemotePath)


def as_path(text: str) -> Path:
    """The Path of a command-line argument: a ``RemotePath`` for a URL, the local path of a
    ``file://`` URL, else the path itself."""
    match = URL.match(text)
    if match is None:
        return Path(text)
    if match.group(1).lower() == "file":
        return Path(unquote(urlparse(text).path))
    return RemotePath(text)
