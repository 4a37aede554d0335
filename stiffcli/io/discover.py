"""Finding the logs that paths and URLs name: files with a log suffix and ROS 2 bag folders."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from stiffcli.errors import LogNotFoundError, StiffcliError
from stiffcli.io.streams import is_stream
from stiffcli.io.urls import RemotePath

__all__ = ["LOG_SUFFIXES", "find_logs", "log_arguments"]

LOG_SUFFIXES = (".csv", ".mcap", ".bag", ".db3")


def find_logs(paths: Sequence[Path]) -> list[Path]:
    """Logs named on the command line; a folder stands for the logs directly inside it (files with a
    log suffix and ROS 2 bag folders); a stream (FIFO, pipe, ``-``) for itself; a URL (a
    ``RemotePath``) as a path does, and a URL glob for the logs it matches (``find_remote_logs``).

    Raises:
        LogNotFoundError: a path that does not exist, or a folder without logs; a URL glob that
            matches no log.
        RemoteError: a URL that cannot be reached (see ``stiffcli.io.remote``).
    """
    out: list[Path] = []
    for path in paths:
        if isinstance(path, RemotePath):
            from stiffcli.io.remote import find_remote_logs  # the machinery of URLs: loaded for URLs only

            out.extend(find_remote_logs(path, folders=True))
            continue
        if is_stream(path):  # a FIFO, a pipe, '-' for standard input: read once by the readers
            out.append(path)
        elif not path.exists():
            raise LogNotFoundError(f"log not found: {path} (check the path)")
        if path.is_dir() and not (path / "metadata.yaml").is_file():
            found = sorted(
                p
                for p in path.iterdir()
                if (p.is_file() and p.suffix.lower() in LOG_SUFFIXES and not p.name.startswith("."))
                or (p.is_dir() and (p / "metadata.yaml").is_file())
            )
            if not found:
                raise LogNotFoundError(
                    f"no logs in {path} (looked for {', '.join(LOG_SUFFIXES)} and ROS 2 bag folders)"
                )
            out.extend(found)
        else:
            out.append(path)
    return list(dict.fromkeys(out))


def log_arguments(paths: Sequence[Path], *, most: int | None = None) -> list[Path]:
    """The logs of a command that takes logs, not folders of logs: a URL glob stands for the logs it
    matches, a URL is checked to be there, a local path stays as it is (its reader checks it).
    With ``most``, at most that many logs (``inspect`` takes one).

    Raises:
        LogNotFoundError: a URL that names nothing, a URL glob that matches no log.
        RemoteError: a URL that cannot be reached.
        StiffcliError: more logs than ``most``.
    """
    out: list[Path] = []
    for path in paths:
        found: Sequence[Path] = [path]
        if isinstance(path, RemotePath):
            from stiffcli.io.remote import find_remote_logs  # the machinery of URLs: loaded for URLs only

            found = find_remote_logs(path, folders=False)
        if most is not None and len(found) > most:
            raise StiffcliError(f"{path} matches {len(found)} logs, and this command reads {most}; name one")
        out.extend(found)
    return out
