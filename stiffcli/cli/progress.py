"""Progress of a command that works through many items (logs, runs): a bar on standard error when
it is a terminal, one line per finished item when it is not (a log file, a pipe, CI), nothing with
-q. Results printed meanwhile (``echo``) do not garble the bar; ``say`` prints them so that a
reader that stops reading (``| head``) does not stop the work."""

from __future__ import annotations

import io
import os
import sys
from types import TracebackType
from typing import Any, TextIO

import click

__all__ = ["Progress", "say"]


def say(line: str, *, err: bool = False) -> None:
    """``click.echo(line)``, except that a reader that has closed the pipe (``stiffcli compare ... |
    head -1``) ends the printing, not the command: the lines after it are dropped, and the outputs
    are still written (each log's lines come before the report is written)."""
    try:
        click.echo(line, err=err)
    except BrokenPipeError:
        _to_devnull(sys.stderr if err else sys.stdout)


def _to_devnull(stream: TextIO) -> None:
    """Point ``stream``'s file descriptor at /dev/null: what is still buffered, and every later
    line, goes nowhere (also at exit, where Python flushes it)."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, stream.fileno())
    except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
        pass  # not a file (a test runner's stream): nothing to redirect
    finally:
        os.close(devnull)


class Progress:
    """``with Progress("comparing", "compared", "logs", quiet=quiet) as p: ... p.done(name, total)``.

    Not on a terminal, each ``done`` prints ``<verb> <n>/<total> <noun>: <name>`` on standard error.
    On a terminal a ``click.progressbar`` labelled ``label`` counts to ``total`` (known from the
    start or from the first ``done``).
    """

    def __init__(self, label: str, verb: str, noun: str, *, quiet: bool, total: int | None = None) -> None:
        self.label, self.verb, self.noun = label, verb, noun
        self.quiet = quiet
        self.on_terminal = not quiet and sys.stderr.isatty()
        self.total = total
        self.count = 0
        self._bar: Any = None
        self._closed = False

    def __enter__(self) -> Progress:
        if self.total is not None:
            self._start(self.total)
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        """End the bar (if any) on its own line; later ``done`` calls print nothing on a terminal."""
        if self._bar is not None:
            self._bar.render_finish()
            self._bar = None
        self._closed = True

    def _start(self, total: int) -> None:
        self.total = total
        if self.on_terminal and self._bar is None and not self._closed:
            self._bar = click.progressbar(length=total, label=self.label, file=sys.stderr).__enter__()

    def done(self, what: str, total: int | None = None) -> None:
        """One more item finished: ``what`` names it."""
        if total is not None and self.total is None:
            self._start(total)
        self.count += 1
        if self.quiet or self._closed:
            return
        if self._bar is not None:
            self._bar.update(1)
        else:
            say(f"{self.verb} {self.count}/{self.total} {self.noun}: {what}", err=True)

    def echo(self, line: str, *, err: bool = False) -> None:
        """Print a result line (standard output, or error with ``err``) above the bar."""
        if self._bar is not None:
            click.echo("\r\033[K", nl=False, err=True)  # clear the bar's line, then draw it again below
        say(line, err=err)
        if self._bar is not None:
            self._bar.render_progress()
