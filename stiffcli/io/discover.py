"""Finding the logs that paths name: files with a log suffix and ROS 2 bag folders."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from stiffcli.errors import LogNotFoundError
from stiffcli.io.streams import is_stream

__all__ = ["LOG_SUFFIXES", "find_logs"]

LOG_SUFFIXES = (".csv", ".mcap", ".bag", ".db3")


def find_logs(paths: Sequence[Path]) -> list[Path]:
    """Logs named on the command line; a folder stands for the logs directly inside it (files with a
    log suffix and ROS 2 bag folders); a stream (FIFO, pipe, ``-``) for itself.

    Raises:
        LogNotFoundError: a path that does not exist, or a folder without logs.
    """
    out: list[Path] = []
    for path in paths:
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
